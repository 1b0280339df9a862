"""The node graph's speed: the closed loop, its latency and the recorder, each against a
ROS-free peer measured in the same run.

    python bench/graph.py                          # 5 rounds, ~3.5 min on the 2-core machine
    python bench/graph.py --rounds 1 --seconds 2   # quick look

Every graph is started as separate processes (``ros_nodes.launch.launcher.Graph``: one process
group per node) in its own ROS domain (``ros_nodes.runtime.domains.reserve_domain_id``,
discovery limited to this machine) and always stopped -- SIGINT, then SIGKILL of the
process group -- whatever happens. Rounds interleave every measurement with its peer, so
machine noise hits both; medians over rounds are reported (ratios are per round, then the
median).

What is measured:

1. **Closed-loop control steps/s in lockstep** -- the loop the project runs:
   sim_bridge (lockstep) -> ``/ee_pose``(t) -> skill_executor (``lockstep:=true``, waits for
   ``/sequencer/progress``(t) from the sequencer, which judges ``/scene/*``(t)) ->
   ``/skill/pose_target``(t) -> sim_bridge steps. Three processes. The task never ends in
   the window (``ABCDA'B'C'`` repeated, ``stop_on_failure:=false``, 128 steps per skill), so
   skills switch, succeed and time out as in a real run. Images off
   (``image_every:=0 static_every:=0``) for the control rate; a second graph with the
   gripper image every 16 steps (the macro-step). Steady state: after a warm-up, a passive
   probe (best-effort, depth-1 ``/ee_pose`` subscription, not spun during the window)
   samples the stamp twice, ``--seconds`` apart; rate = simulated steps between the two
   samples / the wall time between their DDS source timestamps (when the sim published
   them). Peer (measured with the graph paused by SIGSTOP, right before and after the window:
   the host's speed drifts over minutes): the same skills and task in one process without ROS -- the loop body of
   ``sim_bridge.tabletop.skill_rollout.run_skill`` (``skill.step`` + ``world.step`` + scene state +
   success detector), with ``gripper_image()`` every 16 steps for the second number.
   Optionally (``--two-node``) also the two-process loop sim_bridge <-> executor with
   ``lockstep:=false`` and a fixed active skill (published latched by the probe), against
   ``skill.step`` + ``world.step`` in one process.
2. **Latency pose target -> applied**, on the same lockstep graphs after the rate window:
   a probe subscribes (reliable, raw) to ``/skill/pose_target`` and ``/ee_pose``. For each
   step t: (a) ``pub->pub``: DDS source timestamp of ``/ee_pose``(t+1) minus that of
   ``/skill/pose_target``(t) -- from the executor publishing the target until the sim
   published the stepped state, independent of the probe's scheduling; (b) ``probe``:
   the same difference of the probe's arrival times (``time.monotonic_ns`` in the
   callbacks), which also holds the probe's own delays. Both include one control step
   of the sim (IK + 8 physics substeps) and the publication of the other state topics
   of step t+1 that go before it (``/scene/*``); the bare ``world.step`` and ``stepSimulation``
   times measured in-process are reported beside them so the reader can subtract. The
   other half of the loop (``/ee_pose``(t) -> target(t): sequencer + executor) is
   reported too.
3. **Recorder throughput**: (a) on the full lockstep graph with images (gripper image every
   step, static camera every ``--record-static-every`` steps, the recorder as a fourth
   process, uncompressed), messages/s and MB/s over the window from ``/recorder/stats``,
   drops per topic = the sim_bridge's and executor's logged publish counts - the
   recorder's ``stats.json`` received counts; peer: every message of that bag written
   again with ``skillgraph.bags.rosbag.BagWriter`` (same CDR bytes, in-process, as fast as
   possible). The recorder there is bound by the graph's rate, so (b) also against a
   synthetic fast publisher: this process publishes pre-serialised 64x64 rgb8 Images and
   PoseStamped (alternately, reliable keep-last 100 like the graph's) as fast as it can for
   ``--synthetic-seconds``; the recorder's rate is its received count over the span of
   its receive stamps (the bag's log times), peer: BagWriter writing the same bytes.
   Beside it: the recorder process's CPU time per recorded message (all its threads,
   DDS included, from /proc) and the DDS sequence-number gaps it saw -- messages lost
   before they reached its subscription queue.
   The publisher stays up until the recorder stops receiving, so what is missing was
   really dropped (reliable keep-last 100 under overload). A paced run
   (``--synthetic-paced-rate``, default 4000 msgs/s = 2000 images/s, ~25 MB/s) checks
   that below saturation nothing is dropped.

Goals (issue 4): graph >= 0.5x the in-process rate; 0 drops of reliable topics at the
design rate; recorder >= 0.8x direct write. Results go to ``bench/graph.json``.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import re
import shutil
import signal
import struct
import sys
import tempfile
import time
from argparse import BooleanOptionalAction
from contextlib import contextmanager
from pathlib import Path

import benchlib  # bench/benchlib.py, first: it puts this checkout on sys.path
import numpy as np

from sim_bridge.tabletop.skill_rollout import SKILL_STEP_LIMIT, reset_for
from sim_bridge.tabletop.skills import is_success
from sim_bridge.tabletop.world import TabletopWorld
from skillgraph.sacngmm.macro_step import MACRO_STEP  # the decision period (16 control steps)
from skillgraph.skill_ids import parse_task
from skillgraph_cli.evaluate import load_skills

REPO = benchlib.REPO

CONTROL_HZ = 30
TASK_UNIT = "ABCDA'B'C'"
SKILLS_DIR = REPO / "policies" / "skills"
GOAL_GRAPH_RATIO = 0.5


# --------------------------------------------------------------------------- small helpers


def _stamp_ns(cdr: bytes) -> int:
    """header.stamp of a CDR std_msgs/Header-first message (PoseStamped): ns."""
    sec, nsec = struct.unpack_from("<iI", cdr, 4)
    return sec * 1_000_000_000 + nsec


def _step_of(stamp_ns: int) -> int:
    return round(stamp_ns * CONTROL_HZ * 1e-9)


def _pct(values, q: float) -> float | None:
    return float(np.percentile(np.asarray(values, dtype=float), q)) if len(values) else None


def _proc_cpu_s(pid: int) -> float | None:
    """User + system CPU seconds of a process so far, all threads (Linux /proc); None elsewhere."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _published(log: Path) -> dict[str, int]:
    """The per-topic publish counts a node logs at shutdown ('published {...}')."""
    m = re.search(r"published (\{.*\})", log.read_text(errors="replace")) if log.is_file() else None
    return json.loads(m.group(1)) if m else {}


def _counters(log: Path, node: str) -> dict:
    """The counters a node logs at shutdown ('<node> stopping: {...}')."""
    if not log.is_file():
        return {}
    m = re.search(node + r" stopping: (\{.*\})", log.read_text(errors="replace"))
    if not m:
        return {}
    try:
        return json.loads(m.group(1).replace("'", '"'))
    except ValueError:
        return {"raw": m.group(1)}


def _warnings(log: Path, limit: int = 5) -> list[str]:
    """WARN/ERROR lines of a node log except the sim's expected workspace clamping."""
    if not log.is_file():
        return ["(no log)"]
    out = [ln for ln in log.read_text(errors="replace").splitlines()
           if ("WARN" in ln or "ERROR" in ln or "Traceback" in ln) and "outside the workspace box" not in ln]
    return out[:limit] + ([f"... {len(out) - limit} more"] if len(out) > limit else [])


# --------------------------------------------------------------------------- in-process peers


def inprocess_rate(world: TabletopWorld, skills: dict, task: str, seed: int, seconds: float,
                   image_every: int = 0, judge: bool = True) -> float:
    """Control steps/s of the lockstep loop without ROS, for at least ``seconds``.

    ``judge``: the full loop (skill_rollout's loop: skill.step, world.step, scene state,
    success detector, skill switch at success or SKILL_STEP_LIMIT); otherwise skill.step +
    world.step of one skill. ``image_every``: gripper_image() every N control steps.
    """
    ids = parse_task(task)
    reset_for(world, ids, seed)
    n, k = 0, 0
    sid = ids[0]
    skill, start, in_skill = skills[sid], world.scene_state(), 0
    t0 = time.perf_counter()
    while True:
        pos = world.ee_pose()[0]
        tp, tq = skill.step(pos)
        world.step(tp, tq, 0.0)
        n += 1
        if image_every and world.control_steps % image_every == 0:
            world.gripper_image()
        if judge:
            now = world.scene_state()
            in_skill += 1
            if is_success(sid, start, now) or in_skill >= SKILL_STEP_LIMIT:
                k = (k + 1) % len(ids)
                sid = ids[k]
                skill, start, in_skill = skills[sid], now, 0
        if n % 32 == 0 and time.perf_counter() - t0 >= seconds:
            return n / (time.perf_counter() - t0)


def physics_times(world: TabletopWorld, skills: dict, seed: int, n: int = 300) -> dict:
    """Median wall time of one control step (world.step: IK + 8 substeps) and of one stepSimulation."""
    reset_for(world, ["A"], seed)
    skill = skills["A"]
    ctl = []
    for _ in range(n):
        tp, tq = skill.step(world.ee_pose()[0])
        t0 = time.perf_counter_ns()
        world.step(tp, tq, 0.0)
        ctl.append(time.perf_counter_ns() - t0)
    p = world._p  # noqa: SLF001 - the raw physics step is what this line measures
    phys = []
    for _ in range(n):
        t0 = time.perf_counter_ns()
        p.stepSimulation()
        phys.append(time.perf_counter_ns() - t0)
    return {"control_step_us_p50": float(np.median(ctl)) / 1e3, "control_step_us_p99": _pct(ctl, 99) / 1e3,
            "physics_substep_us_p50": float(np.median(phys)) / 1e3}


def direct_write(messages: list[tuple[str, str, int, bytes]], out: Path) -> dict:
    """Write (topic, type, stamp, cdr) with BagWriter as fast as possible: msgs/s, MB/s (1e6 B)."""
    from msgs_py import qos
    from skillgraph.bags.rosbag import BagWriter

    topics = {}
    for topic, msgtype, _, _ in messages:
        topics.setdefault(topic, msgtype)
    nbytes = sum(len(m[3]) for m in messages)
    if out.exists():
        shutil.rmtree(out)
    t0 = time.perf_counter()
    with BagWriter(out) as bag:
        for topic, msgtype in topics.items():
            try:
                offered = qos.offered_qos(topic)
            except KeyError:
                offered = qos.offered_qos(qos_topic_like(topic))
            bag.add_topic(topic, msgtype, offered)
        w = bag.write
        for topic, _, stamp, data in messages:
            w(topic, stamp, data)
    dt = time.perf_counter() - t0
    size = sum(f.stat().st_size for f in out.rglob("*") if f.is_file())
    shutil.rmtree(out, ignore_errors=True)
    return {"messages": len(messages), "seconds": dt, "msgs_per_s": len(messages) / dt,
            "mb_per_s": nbytes / dt / 1e6, "payload_mb": nbytes / 1e6, "bag_mb": size / 1e6}


def qos_topic_like(topic: str) -> str:
    """The contract topic whose QoS a synthetic /bench/... topic copies."""
    from msgs_py import topics as T

    return T.GRIPPER_IMAGE if "image" in topic else T.EE_POSE


def read_bag_messages(bag: Path) -> list[tuple[str, str, int, bytes]]:
    """Every message of a bag's .mcap files as (topic, type, log_time, cdr), in file order."""
    from mcap.reader import make_reader

    out = []
    for f in sorted(bag.glob("*.mcap")):
        with f.open("rb") as fh:
            for schema, channel, msg in make_reader(fh).iter_messages(log_time_order=False):
                out.append((channel.topic, schema.name, msg.log_time, bytes(msg.data)))
    return out


# --------------------------------------------------------------------------- the graph harness


@contextmanager
def running_graph(nodes: dict[str, dict], run_dir: Path):
    """Start ``nodes`` as processes in a fresh isolated domain with a probe context; always stop them."""
    from ros_nodes.launch import launcher
    from ros_nodes.runtime.context import RclpyContext
    from ros_nodes.runtime.domains import reserve_domain_id

    with reserve_domain_id() as domain:
        graph = launcher.Graph(nodes, run_dir, domain)
        ctx = None
        info: dict = {"domain_id": domain}
        try:
            ctx = RclpyContext(domain)
            graph.start()
            yield graph, ctx, info
        finally:
            if ctx is not None:
                ctx.close()
            t0 = time.monotonic()
            info["exit_codes"] = graph.stop(grace_s=8.0)
            info["stop_s"] = round(time.monotonic() - t0, 2)
            for p in graph.procs.values():  # nothing of a node may outlive the graph
                if p.proc is not None:
                    with contextlib.suppress(ProcessLookupError, PermissionError):
                        os.killpg(p.proc.pid, signal.SIGKILL)
                    if p.proc.poll() is None:
                        p.proc.wait(timeout=5)


def _check_alive(graph) -> None:
    dead = {n: c for n, c in graph.exited().items()}
    if dead:
        tails = "\n".join(f"--- {n} (exit {c}):\n{graph.procs[n].tail(20)}" for n, c in dead.items())
        raise RuntimeError(f"node(s) died: {dead}\n{tails}")


def _spin_until(ctx, graph, pred, timeout: float, what: str):
    deadline = time.monotonic() + timeout
    while not (value := pred()):
        if time.monotonic() > deadline:
            raise TimeoutError(f"timed out after {timeout:g} s waiting for {what}")
        _check_alive(graph)
        ctx.spin_once(0.02)
    return value


def control_nodes(task: str, seed: int, image_every: int, static_every: int, two_node: bool) -> dict[str, dict]:
    nodes = {
        "sim_bridge": {"task": task, "seed": seed, "mode": "lockstep", "image_every": image_every,
                       "static_every": static_every},
        "skill_executor": {"skills_dir": str(SKILLS_DIR), "lockstep": not two_node},
    }
    if not two_node:
        nodes["sequencer"] = {"task": task, "stop_on_failure": False, "expected_subscribers": 1}
    return nodes


def _paused(graph, measure):
    """``measure()`` while every node of ``graph`` is stopped (SIGSTOP ... SIGCONT): the peer
    runs seconds from the graph's window on an otherwise idle machine. (The host's speed
    drifts by up to ~1.8x over minutes on these shared machines -- the same 300 physics
    steps took 1.6 ms and 2.9 ms a step -- so a peer measured before the graph's start-up
    is not the same machine as the window.)"""
    procs = [p.proc for p in graph.procs.values() if p.proc is not None]
    for proc in procs:
        _signal_group(proc, signal.SIGSTOP)
    try:
        return measure()
    finally:
        for proc in procs:
            _signal_group(proc, signal.SIGCONT)


def _signal_group(proc, sig: int) -> None:
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(proc.pid, sig)


def measure_control_graph(run_dir: Path, task: str, seed: int, image_every: int, seconds: float,
                          latency_s: float, warmup_steps: int, two_node: bool = False,
                          active_skill: str = "A", peer=None) -> dict:
    """Steady-state rate (passive probe), then latency (active probe) of one lockstep graph.

    ``peer``: the in-process rate (a callable), measured with the graph paused right before
    and right after the window; ``res["peer_steps_per_s"]`` is their mean."""
    from geometry_msgs.msg import PoseStamped
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String

    from msgs_py import qos
    from msgs_py import topics as T

    nodes = control_nodes(task, seed, image_every, 0, two_node)
    res: dict = {"nodes": sorted(nodes), "image_every": image_every}
    t_start = time.monotonic()
    with running_graph(nodes, run_dir) as (graph, ctx, info):
        probe = ctx.node("bench_probe")
        if two_node:
            pub_active = probe.create_publisher(String, T.SKILL_ACTIVE, qos.qos_for(T.SKILL_ACTIVE))
            pub_active.publish(String(data=active_skill))
        last: dict = {}

        def on_sample(data, minfo):
            last["stamp"] = _stamp_ns(data)
            last["src"] = minfo["source_timestamp"]
            last["n"] = last.get("n", 0) + 1

        passive = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
        probe.create_subscription(PoseStamped, T.EE_POSE, on_sample, passive, raw=True)
        _spin_until(ctx, graph, lambda: last.get("stamp", -1) >= warmup_steps * 1e9 / CONTROL_HZ, 60,
                    f"{warmup_steps} lockstep steps on /ee_pose")
        res["startup_s"] = round(time.monotonic() - t_start, 2)

        def sample():
            n0 = last["n"]
            _spin_until(ctx, graph, lambda: last["n"] > n0, 10, "a fresh /ee_pose")
            return last["stamp"], last["src"]

        peers = [_paused(graph, peer)] if peer is not None else []
        s0, src0 = sample()
        time.sleep(seconds)  # nothing spins here: the probe costs the graph nothing
        s1, src1 = sample()
        if peer is not None:
            peers.append(_paused(graph, peer))
            res["peer_steps_per_s_before_after"] = peers
            res["peer_steps_per_s"] = sum(peers) / len(peers)
        _check_alive(graph)
        steps = _step_of(s1) - _step_of(s0)
        res["window_s"] = (src1 - src0) / 1e9
        res["window_steps"] = steps
        res["steps_per_s"] = steps / res["window_s"]

        # -- latency: an active probe on both halves of the loop
        targets: dict[int, tuple[int, int]] = {}
        poses: dict[int, tuple[int, int]] = {}

        def on_target(data, minfo):
            targets[_step_of(_stamp_ns(data))] = (time.monotonic_ns(), minfo["source_timestamp"])

        def on_pose(data, minfo):
            poses[_step_of(_stamp_ns(data))] = (time.monotonic_ns(), minfo["source_timestamp"])

        probe.create_subscription(PoseStamped, T.POSE_TARGET, on_target, qos.qos_for(T.POSE_TARGET), raw=True)
        probe.create_subscription(PoseStamped, T.EE_POSE, on_pose, qos.qos_for(T.EE_POSE), raw=True)
        _spin_until(ctx, graph, lambda: len(targets) > 5 and len(poses) > 5, 10, "the latency probe matching")
        ctx.spin_for(0.2)
        targets.clear()
        poses.clear()
        t0 = time.monotonic()
        ctx.spin_for(latency_s)
        dt = time.monotonic() - t0
        _check_alive(graph)
        probe_lat, pub_lat, other_half = [], [], []
        for step, (arr_t, src_t) in targets.items():
            nxt = poses.get(step + 1)
            if nxt is not None:
                probe_lat.append((nxt[0] - arr_t) / 1e3)
                pub_lat.append((nxt[1] - src_t) / 1e3)
            cur = poses.get(step)
            if cur is not None:
                other_half.append((src_t - cur[1]) / 1e3)
        res["latency_pairs"] = len(pub_lat)
        res["latency_us"] = {
            "pub_to_pub_p50": _pct(pub_lat, 50), "pub_to_pub_p99": _pct(pub_lat, 99),
            "probe_arrival_p50": _pct(probe_lat, 50), "probe_arrival_p99": _pct(probe_lat, 99),
            "ee_pose_to_target_p50": _pct(other_half, 50), "ee_pose_to_target_p99": _pct(other_half, 99),
        }
        res["steps_per_s_under_active_probe"] = len(poses) / dt if dt > 0 else None
    logs = run_dir / "logs"
    res["exit_codes"] = info["exit_codes"]
    res["stop_s"] = info["stop_s"]
    res["sim_counters"] = _counters(logs / "sim_bridge.log", "sim_bridge")
    res["executor_counters"] = _counters(logs / "skill_executor.log", "skill_executor")
    res["warnings"] = {n: w for n in nodes if (w := _warnings(logs / f"{n}.log"))}
    return res


def measure_recorder_graph(run_dir: Path, task: str, seed: int, static_every: int, seconds: float,
                           warmup_steps: int) -> dict:
    """The full lockstep graph with the gripper image every step, recorded; then direct write of its bag."""
    from std_msgs.msg import String

    from msgs_py import qos
    from msgs_py import topics as T
    from ros_nodes.recorder import STATS_TOPIC

    bag = run_dir / "bag"
    nodes = control_nodes(task, seed, 1, static_every, False)
    nodes["sim_bridge"].update(wait_for_subscribers=2, wait_for_recorder=True)
    nodes["sequencer"].update(expected_subscribers=2, wait_for_recorder=True)
    nodes["recorder"] = {"output": str(bag), "compress": False}
    res: dict = {"nodes": sorted(nodes), "image_every": 1, "static_every": static_every}
    t_start = time.monotonic()
    with running_graph(nodes, run_dir) as (graph, ctx, info):
        probe = ctx.node("bench_probe")
        stats: list[dict] = []
        probe.create_subscription(String, STATS_TOPIC, lambda m: stats.append(json.loads(m.data)),
                                  qos.COMMAND_QOS)

        def ee_received():
            return stats[-1]["topics"].get(T.EE_POSE, {}).get("received", 0) if stats else 0

        _spin_until(ctx, graph, lambda: ee_received() >= warmup_steps, 60, f"{warmup_steps} recorded /ee_pose")
        res["startup_s"] = round(time.monotonic() - t_start, 2)
        a = stats[-1]
        _spin_until(ctx, graph, lambda: stats[-1]["elapsed_s"] - a["elapsed_s"] >= seconds - 0.05, seconds + 10,
                    "the recorder's stats after the window")
        b = stats[-1]
        _check_alive(graph)
    logs = run_dir / "logs"
    res["exit_codes"] = info["exit_codes"]
    res["stop_s"] = info["stop_s"]
    dt = b["elapsed_s"] - a["elapsed_s"]
    d_recv = {t: v["received"] - a["topics"].get(t, {}).get("received", 0) for t, v in b["topics"].items()}

    messages = read_bag_messages(bag)
    sizes: dict[str, list[int]] = {}
    for topic, _, _, data in messages:
        sizes.setdefault(topic, []).append(len(data))
    mean_size = {t: sum(v) / len(v) for t, v in sizes.items()}
    res["window_s"] = dt
    res["recorder_msgs_per_s"] = sum(d_recv.values()) / dt
    res["recorder_mb_per_s"] = sum(n * mean_size.get(t, 0) for t, n in d_recv.items()) / dt / 1e6
    res["graph_steps_per_s"] = d_recv.get(T.EE_POSE, 0) / dt
    res["mean_msg_bytes"] = {t: round(v, 1) for t, v in sorted(mean_size.items())}

    # drops: publishers' own counts vs the recorder's received counts
    final = json.loads((bag / "stats.json").read_text()) if (bag / "stats.json").is_file() else {"topics": {}}
    published = {**_published(logs / "sim_bridge.log"), **_published(logs / "skill_executor.log")}
    drops = {}
    for topic, n_pub in sorted(published.items()):
        rec = final["topics"].get(topic, {})
        n_rec = rec.get("received", 0)
        drops[topic] = {"published": n_pub, "received": n_rec, "dropped": n_pub - n_rec,
                        "seq_gaps": rec.get("seq_gaps"),
                        "reliable": qos.qos_for(topic).reliability.name == "RELIABLE"}
    res["per_topic"] = drops
    res["dropped_reliable"] = sum(max(0, d["dropped"]) for d in drops.values() if d["reliable"])
    res["dropped_best_effort"] = sum(max(0, d["dropped"]) for d in drops.values() if not d["reliable"])
    res["bag_messages"] = len(messages)
    res["sim_counters"] = _counters(logs / "sim_bridge.log", "sim_bridge")
    res["warnings"] = {n: w for n in nodes if (w := _warnings(logs / f"{n}.log"))}

    res["direct"] = direct_write(messages, run_dir / "direct_bag")
    res["ratio_msgs"] = res["recorder_msgs_per_s"] / res["direct"]["msgs_per_s"]
    res["ratio_mb"] = res["recorder_mb_per_s"] / res["direct"]["mb_per_s"]
    del messages
    shutil.rmtree(bag, ignore_errors=True)
    return res


def measure_recorder_synthetic(run_dir: Path, world: TabletopWorld, seconds: float, rate: float = 0.0) -> dict:
    """The recorder alone against a probe publishing pre-serialised images and poses.

    ``rate``: messages/s offered (images + poses); 0 = as fast as this process can.
    """
    from geometry_msgs.msg import PoseStamped
    from sensor_msgs.msg import Image
    from std_msgs.msg import String

    from msgs_py import convert, qos
    from msgs_py import topics as T
    from ros_nodes.recorder import STATS_TOPIC

    img_topic, pose_topic = "/bench/gripper_camera/image_raw", "/bench/ee_pose"
    img_cdr = convert.to_cdr(convert.image_to_msg(world.gripper_image(), 1_000_000, "gripper_camera"))
    pos, quat = world.ee_pose()
    pose_cdr = convert.to_cdr(convert.pose_to_msg(pos, quat, 1_000_000))
    bag = run_dir / "bag"
    nodes = {"recorder": {"output": str(bag), "compress": False, "include": "['/bench/.*']", "stats_period_s": 0.2}}
    res: dict = {"image_bytes": len(img_cdr), "pose_bytes": len(pose_cdr), "publish_s": seconds,
                 "offered_rate": rate or "max"}
    with running_graph(nodes, run_dir) as (graph, ctx, info):
        probe = ctx.node("bench_fast_publisher")
        stats: list[dict] = []
        probe.create_subscription(String, STATS_TOPIC, lambda m: stats.append(json.loads(m.data)),
                                  qos.COMMAND_QOS)
        pub_img = probe.create_publisher(Image, img_topic, qos.qos_for(T.GRIPPER_IMAGE))
        pub_pose = probe.create_publisher(PoseStamped, pose_topic, qos.qos_for(T.EE_POSE))
        _spin_until(ctx, graph, lambda: pub_img.get_subscription_count() and pub_pose.get_subscription_count(), 30,
                    "the recorder subscribing to the synthetic topics")
        ctx.spin_for(0.3)
        rec_pid = graph.procs["recorder"].proc.pid
        cpu0 = _proc_cpu_s(rec_pid)
        n = 0
        t0 = time.perf_counter()
        pi, pp = pub_img.publish, pub_pose.publish
        burst = 64 if rate <= 0 else 1
        next_t = t0
        while True:
            for _ in range(burst):
                pi(img_cdr)
                pp(pose_cdr)
            n += 2 * burst
            now = time.perf_counter()
            if now - t0 >= seconds:
                break
            if rate > 0:
                next_t += 2.0 / rate
                if next_t > now:
                    time.sleep(next_t - now)
        dt = time.perf_counter() - t0
        res["published"] = n
        res["publisher_msgs_per_s"] = n / dt
        # Keep the publisher alive until the recorder has taken what it will get: destroying
        # it earlier would discard samples still in its history and count them as drops.
        seen = {"total": -1, "since": time.monotonic()}

        def settled() -> bool:
            total = sum(v["received"] for v in stats[-1]["topics"].values()) if stats else 0
            if total != seen["total"]:
                seen["total"], seen["since"] = total, time.monotonic()
            return total >= n or time.monotonic() - seen["since"] > 0.6

        _spin_until(ctx, graph, settled, 10, "the recorder catching up")
        cpu1 = _proc_cpu_s(rec_pid)
    res["exit_codes"] = info["exit_codes"]
    final = json.loads((bag / "stats.json").read_text()) if (bag / "stats.json").is_file() else {"topics": {}}
    received = {t: v["received"] for t, v in final["topics"].items()}
    res["received"] = received
    res["dropped"] = n - sum(received.values())
    res["seq_gaps"] = sum(v.get("seq_gaps", 0) for v in final["topics"].values())
    if cpu0 is not None and cpu1 is not None and sum(received.values()):
        res["recorder_cpu_us_per_msg"] = (cpu1 - cpu0) / sum(received.values()) * 1e6
    messages = read_bag_messages(bag)
    stamps = sorted(m[2] for m in messages)
    span = (stamps[-1] - stamps[0]) / 1e9 if len(stamps) > 1 else float("nan")
    nbytes = sum(len(m[3]) for m in messages)
    res["receive_span_s"] = span
    res["recorder_msgs_per_s"] = len(messages) / span
    res["recorder_mb_per_s"] = nbytes / span / 1e6
    # The peer writes exactly what the recorder got, alternating image/pose like the publisher.
    res["direct"] = direct_write(messages, run_dir / "direct_bag")
    res["ratio_msgs"] = res["recorder_msgs_per_s"] / res["direct"]["msgs_per_s"]
    res["ratio_mb"] = res["recorder_mb_per_s"] / res["direct"]["mb_per_s"]
    del messages
    shutil.rmtree(bag, ignore_errors=True)
    return res


# --------------------------------------------------------------------------- main


def _fmt(v, nd=0):
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "NO"
    if isinstance(v, str):  # a goal on a busy machine: "not judged (...); would be True"
        return f"not judged (busy machine), would be {v.rsplit('would be ', 1)[-1]}"
    return f"{v:,.{nd}f}"


def prepare_environment() -> None:
    """What every graph measurement needs: SIGTERM runs the ``finally`` blocks that stop the
    nodes; the nodes start from the repository, discover on this machine only."""

    def _term(signum, frame):  # a SIGTERM must still run every `finally` that stops the nodes
        raise SystemExit(128 + signum)

    signal.signal(signal.SIGTERM, _term)
    os.chdir(REPO)  # the launcher starts `python -m ros_nodes.<module>` in the working directory
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ.pop("ROS_STATIC_PEERS", None)
    os.environ.pop("ROS_LOCALHOST_ONLY", None)
    os.environ["PYTHONPATH"] = os.pathsep.join([str(REPO), str(REPO / "src"), os.environ.get("PYTHONPATH", "")])
    logging.getLogger("sim_bridge").setLevel(logging.ERROR)  # workspace-clamp warnings, as in the node logs


def main(argv: list[str] | None = None) -> int:
    ap = benchlib.parser(__doc__, __file__)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--seconds", type=float, default=2.5, help="steady-state window per measurement (s)")
    ap.add_argument("--latency-seconds", type=float, default=1.0, help="latency probe window (s)")
    ap.add_argument("--synthetic-seconds", type=float, default=1.5, help="fast-publisher duration (s)")
    ap.add_argument("--synthetic-rate", type=float, default=0.0,
                    help="fast publisher's offered msgs/s (images + poses); 0 = as fast as it can")
    ap.add_argument("--synthetic-paced-rate", type=float, default=4000.0,
                    help="also offer this many msgs/s (paced) to the recorder to check it drops nothing below "
                         "saturation; 0 = skip")
    ap.add_argument("--warmup-steps", type=int, default=90, help="lockstep steps before a window opens")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--task-repeat", type=int, default=60, help=f"the graph's task is {TASK_UNIT!r} x this")
    ap.add_argument("--record-static-every", type=int, default=30,
                    help="static camera period on the recorded graph (30 = the design rate)")
    ap.add_argument("--two-node", action=BooleanOptionalAction, default=True,
                    help="also measure sim_bridge <-> executor (lockstep:=false, fixed skill A) without the sequencer")
    args = ap.parse_args(argv)
    prepare_environment()

    task = TASK_UNIT * args.task_repeat
    work = Path(tempfile.mkdtemp(prefix="skillgraph-bench-graph-"))
    world = TabletopWorld()
    skills = load_skills(SKILLS_DIR)
    rounds: list[dict] = []
    t_all = time.monotonic()
    load_watch = benchlib.start()  # the machine's load before, during and after (bench/machine_load.py)
    try:
        for r in range(args.rounds):
            rd = work / f"round{r}"
            rnd: dict = {"physics": physics_times(world, skills, args.seed)}
            # Each peer runs with its graph paused, right before and after the graph's window.
            rnd["graph_none"] = measure_control_graph(
                rd / "none", task, args.seed, 0, args.seconds, args.latency_seconds, args.warmup_steps,
                peer=lambda: inprocess_rate(world, skills, TASK_UNIT, args.seed, args.seconds / 2))
            rnd["inproc_none"] = rnd["graph_none"]["peer_steps_per_s"]
            rnd["graph_img16"] = measure_control_graph(
                rd / "img16", task, args.seed, MACRO_STEP, args.seconds, args.latency_seconds, args.warmup_steps,
                peer=lambda: inprocess_rate(world, skills, TASK_UNIT, args.seed, args.seconds / 2, MACRO_STEP))
            rnd["inproc_img16"] = rnd["graph_img16"]["peer_steps_per_s"]
            if args.two_node:
                rnd["graph_two_node"] = measure_control_graph(
                    rd / "two", "A", args.seed, 0, args.seconds, args.latency_seconds, args.warmup_steps,
                    two_node=True,
                    peer=lambda: inprocess_rate(world, skills, "A", args.seed, args.seconds / 2, judge=False))
                rnd["inproc_two_node"] = rnd["graph_two_node"]["peer_steps_per_s"]
            rnd["recorder_graph"] = measure_recorder_graph(rd / "rec", task, args.seed, args.record_static_every,
                                                           args.seconds, args.warmup_steps)
            rnd["recorder_synthetic"] = measure_recorder_synthetic(rd / "syn", world, args.synthetic_seconds,
                                                                   args.synthetic_rate)
            if args.synthetic_paced_rate > 0:
                rnd["recorder_synthetic_paced"] = measure_recorder_synthetic(
                    rd / "paced", world, args.synthetic_seconds, args.synthetic_paced_rate)
            rnd["ratio_none"] = rnd["graph_none"]["steps_per_s"] / rnd["inproc_none"]
            rnd["ratio_img16"] = rnd["graph_img16"]["steps_per_s"] / rnd["inproc_img16"]
            if args.two_node:
                rnd["ratio_two_node"] = rnd["graph_two_node"]["steps_per_s"] / rnd["inproc_two_node"]
            rounds.append(rnd)
            rg, sy = rnd["recorder_graph"], rnd["recorder_synthetic"]
            print(f"round {r + 1}/{args.rounds} ({time.monotonic() - t_all:.0f} s): "
                  f"lockstep {rnd['graph_none']['steps_per_s']:.0f}/s vs in-process {rnd['inproc_none']:.0f}/s "
                  f"({rnd['ratio_none']:.2f}x); img16 {rnd['graph_img16']['steps_per_s']:.0f} vs "
                  f"{rnd['inproc_img16']:.0f}/s ({rnd['ratio_img16']:.2f}x); "
                  f"latency p50 {rnd['graph_none']['latency_us']['pub_to_pub_p50']:.0f} us; "
                  f"recorder graph {rg['recorder_msgs_per_s']:.0f} msg/s, drops {rg['dropped_reliable']}; "
                  f"synthetic {sy['recorder_msgs_per_s']:.0f} msg/s vs direct {sy['direct']['msgs_per_s']:.0f}/s",
                  flush=True)
    finally:
        world.close()
        shutil.rmtree(work, ignore_errors=True)

    def med(path):
        def get(rnd):
            v = rnd
            for k in path.split("."):
                v = v.get(k) if isinstance(v, dict) else None
                if v is None:
                    return None
            return v
        return benchlib.median(get(x) for x in rounds)

    median = {
        "inprocess_steps_per_s": med("inproc_none"),
        "graph_lockstep_steps_per_s": med("graph_none.steps_per_s"),
        "inprocess_img16_steps_per_s": med("inproc_img16"),
        "graph_lockstep_img16_steps_per_s": med("graph_img16.steps_per_s"),
        "latency_target_to_applied_us_p50": med("graph_none.latency_us.pub_to_pub_p50"),
        "latency_target_to_applied_us_p99": med("graph_none.latency_us.pub_to_pub_p99"),
        "latency_target_to_applied_probe_us_p50": med("graph_none.latency_us.probe_arrival_p50"),
        "latency_target_to_applied_probe_us_p99": med("graph_none.latency_us.probe_arrival_p99"),
        "latency_ee_pose_to_target_us_p50": med("graph_none.latency_us.ee_pose_to_target_p50"),
        "latency_ee_pose_to_target_us_p99": med("graph_none.latency_us.ee_pose_to_target_p99"),
        "latency_img16_target_to_applied_us_p50": med("graph_img16.latency_us.pub_to_pub_p50"),
        "latency_img16_target_to_applied_us_p99": med("graph_img16.latency_us.pub_to_pub_p99"),
        "control_step_us_p50": med("physics.control_step_us_p50"),
        "physics_substep_us_p50": med("physics.physics_substep_us_p50"),
        "recorder_graph_msgs_per_s": med("recorder_graph.recorder_msgs_per_s"),
        "recorder_graph_mb_per_s": med("recorder_graph.recorder_mb_per_s"),
        "recorder_graph_steps_per_s": med("recorder_graph.graph_steps_per_s"),
        "direct_write_graph_bag_msgs_per_s": med("recorder_graph.direct.msgs_per_s"),
        "direct_write_graph_bag_mb_per_s": med("recorder_graph.direct.mb_per_s"),
        "recorder_dropped_reliable": med("recorder_graph.dropped_reliable"),
        "recorder_dropped_best_effort": med("recorder_graph.dropped_best_effort"),
        "synthetic_publisher_msgs_per_s": med("recorder_synthetic.publisher_msgs_per_s"),
        "recorder_synthetic_msgs_per_s": med("recorder_synthetic.recorder_msgs_per_s"),
        "recorder_synthetic_mb_per_s": med("recorder_synthetic.recorder_mb_per_s"),
        "direct_write_synthetic_msgs_per_s": med("recorder_synthetic.direct.msgs_per_s"),
        "direct_write_synthetic_mb_per_s": med("recorder_synthetic.direct.mb_per_s"),
        "synthetic_dropped": med("recorder_synthetic.dropped"),
        "synthetic_dds_seq_gaps": med("recorder_synthetic.seq_gaps"),
        "recorder_synthetic_cpu_us_per_msg": med("recorder_synthetic.recorder_cpu_us_per_msg"),
        "paced_offered_msgs_per_s": med("recorder_synthetic_paced.publisher_msgs_per_s"),
        "paced_recorder_msgs_per_s": med("recorder_synthetic_paced.recorder_msgs_per_s"),
        "paced_recorder_mb_per_s": med("recorder_synthetic_paced.recorder_mb_per_s"),
        "paced_dropped": med("recorder_synthetic_paced.dropped"),
    }
    if args.two_node:
        median["inprocess_two_node_steps_per_s"] = med("inproc_two_node")
        median["graph_two_node_steps_per_s"] = med("graph_two_node.steps_per_s")
        median["latency_two_node_target_to_applied_us_p50"] = med("graph_two_node.latency_us.pub_to_pub_p50")
        median["latency_two_node_target_to_applied_us_p99"] = med("graph_two_node.latency_us.pub_to_pub_p99")
    ratios = {
        "graph_lockstep_vs_inprocess": med("ratio_none"),
        "graph_lockstep_img16_vs_inprocess": med("ratio_img16"),
        "recorder_graph_vs_direct_msgs": med("recorder_graph.ratio_msgs"),
        "recorder_graph_vs_direct_mb": med("recorder_graph.ratio_mb"),
        "recorder_synthetic_vs_direct_msgs": med("recorder_synthetic.ratio_msgs"),
        "recorder_synthetic_vs_direct_mb": med("recorder_synthetic.ratio_mb"),
    }
    if args.two_node:
        ratios["graph_two_node_vs_inprocess"] = med("ratio_two_node")
    all_drops_zero = all(x["recorder_graph"]["dropped_reliable"] == 0 for x in rounds)
    goals = {
        "graph_lockstep_at_least_0.5x_inprocess": ratios["graph_lockstep_vs_inprocess"] >= GOAL_GRAPH_RATIO,
        "graph_lockstep_img16_at_least_0.5x_inprocess": ratios["graph_lockstep_img16_vs_inprocess"] >= GOAL_GRAPH_RATIO,
        "zero_reliable_drops_at_design_rate": all_drops_zero,
        "recorder_kept_up_with_graph": all_drops_zero and all(
            x["recorder_graph"]["dropped_best_effort"] == 0 for x in rounds),
    }
    # The recorder's goals as issue 18 restated them (two VGA cameras, the highest lossless
    # paced rate against the offered one) are judged by bench/recorder_cameras.py; the
    # synthetic ratio against a direct write of what it received is kept as information.
    result = benchlib.header(__file__, _ros_versions()) | {
        "params": {"rounds": args.rounds, "seconds": args.seconds, "latency_seconds": args.latency_seconds,
                   "synthetic_seconds": args.synthetic_seconds, "synthetic_rate": args.synthetic_rate or "max",
                   "synthetic_paced_rate": args.synthetic_paced_rate, "warmup_steps": args.warmup_steps,
                   "seed": args.seed, "task": f"{TASK_UNIT} x {args.task_repeat}", "macro_step": MACRO_STEP,
                   "record_static_every": args.record_static_every, "two_node": args.two_node,
                   "loop_measured": "sim_bridge(lockstep) <-> skill_executor(lockstep:=true) <-> sequencer, "
                                    "3 processes; in-process peer = skill_rollout's loop body"},
        "total_runtime_s": round(time.monotonic() - t_all, 1),
        "median": median,
        "ratios": ratios,
        "goals_met": goals,
        "rounds": rounds,
    }
    benchlib.save(result, args.out, load_watch)
    print_table(result)
    return 0


def _ros_versions() -> dict[str, str]:
    from importlib import metadata

    out = {}
    for pkg in ("ros-jazzy-rclpy", "ros-jazzy-rmw-fastrtps-cpp", "mcap-ros2-support"):
        with contextlib.suppress(metadata.PackageNotFoundError):
            out[pkg] = metadata.version(pkg)
    out["rmw_implementation"] = os.environ.get("RMW_IMPLEMENTATION", "(default)")
    return out


def print_table(result: dict) -> None:
    m, r, g = result["median"], result["ratios"], result["goals_met"]
    rows = [
        ("closed loop, lockstep, no images (steps/s)", m["graph_lockstep_steps_per_s"], m["inprocess_steps_per_s"],
         r["graph_lockstep_vs_inprocess"], "graph / in-process >= 0.5", g["graph_lockstep_at_least_0.5x_inprocess"]),
        ("closed loop, lockstep, image every 16 (steps/s)", m["graph_lockstep_img16_steps_per_s"],
         m["inprocess_img16_steps_per_s"], r["graph_lockstep_img16_vs_inprocess"], "graph / in-process >= 0.5",
         g["graph_lockstep_img16_at_least_0.5x_inprocess"]),
    ]
    if "graph_two_node_steps_per_s" in m:
        rows.append(("sim <-> executor only, fixed skill (steps/s)", m["graph_two_node_steps_per_s"],
                     m["inprocess_two_node_steps_per_s"], r["graph_two_node_vs_inprocess"], "(info)", None))
    rows += [
        ("recorder on graph, img every step (msgs/s)", m["recorder_graph_msgs_per_s"],
         m["direct_write_graph_bag_msgs_per_s"], r["recorder_graph_vs_direct_msgs"], "(graph-bound)", None),
        ("recorder on graph, img every step (MB/s)", m["recorder_graph_mb_per_s"],
         m["direct_write_graph_bag_mb_per_s"], r["recorder_graph_vs_direct_mb"], "(graph-bound)", None),
        ("recorder vs fast publisher (msgs/s)", m["recorder_synthetic_msgs_per_s"],
         m["direct_write_synthetic_msgs_per_s"], r["recorder_synthetic_vs_direct_msgs"],
         "(info; goals: bench/recorder_cameras.py)", None),
        ("recorder vs fast publisher (MB/s)", m["recorder_synthetic_mb_per_s"],
         m["direct_write_synthetic_mb_per_s"], r["recorder_synthetic_vs_direct_mb"], "(info)", None),
    ]
    w = 50
    print(f"\n{'measurement':<{w}} {'graph/ROS':>11} {'peer':>11} {'ratio':>7}  goal")
    for name, a, b, ratio, goal, ok in rows:
        oks = "" if ok is None else (
            "  met" if ok is True else "  NOT met" if ok is False else "  not judged: busy machine")
        nd = 1 if "MB/s" in name else 0
        print(f"{name:<{w}} {_fmt(a, nd):>11} {_fmt(b, nd):>11} {_fmt(ratio, 3):>7}  {goal}{oks}")
    print(f"\nlatency pose target(t) -> state(t+1) published, no images: p50 "
          f"{_fmt(m['latency_target_to_applied_us_p50'])} us, p99 {_fmt(m['latency_target_to_applied_us_p99'])} us "
          f"(probe arrival: p50 {_fmt(m['latency_target_to_applied_probe_us_p50'])}, p99 "
          f"{_fmt(m['latency_target_to_applied_probe_us_p99'])} us)")
    print(f"  with image every 16: p50 {_fmt(m['latency_img16_target_to_applied_us_p50'])} us, p99 "
          f"{_fmt(m['latency_img16_target_to_applied_us_p99'])} us")
    print(f"  includes one control step in-process: world.step p50 {_fmt(m['control_step_us_p50'])} us "
          f"(8 x stepSimulation p50 {_fmt(m['physics_substep_us_p50'], 1)} us)")
    print(f"  other half, /ee_pose(t) -> target(t) via sequencer + executor: p50 "
          f"{_fmt(m['latency_ee_pose_to_target_us_p50'])} us, p99 {_fmt(m['latency_ee_pose_to_target_us_p99'])} us")
    print(f"recorder on the graph: {_fmt(m['recorder_graph_steps_per_s'])} steps/s; dropped reliable "
          f"{_fmt(m['recorder_dropped_reliable'])}, best effort {_fmt(m['recorder_dropped_best_effort'])} "
          f"(median over rounds) -> zero reliable drops: {_fmt(g['zero_reliable_drops_at_design_rate'])}; "
          f"kept up: {_fmt(g['recorder_kept_up_with_graph'])}")
    print(f"fast publisher: {_fmt(m['synthetic_publisher_msgs_per_s'])} msgs/s offered, "
          f"{_fmt(m['synthetic_dropped'])} not recorded (median; reliable keep-last 100 under overload), "
          f"{_fmt(m.get('synthetic_dds_seq_gaps'))} of them lost before the recorder's queue (DDS sequence gaps); "
          f"recorder CPU {_fmt(m.get('recorder_synthetic_cpu_us_per_msg'), 1)} us/message (all threads)")
    if m.get("paced_offered_msgs_per_s") is not None:
        drops = [x["recorder_synthetic_paced"]["dropped"] for x in result["rounds"] if "recorder_synthetic_paced" in x]
        print(f"paced publisher: {_fmt(m['paced_offered_msgs_per_s'])} msgs/s offered -> recorder "
              f"{_fmt(m['paced_recorder_msgs_per_s'])} msgs/s, {_fmt(m['paced_recorder_mb_per_s'], 1)} MB/s, "
              f"dropped per round {drops}")


if __name__ == "__main__":
    sys.exit(main())
