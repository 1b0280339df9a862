"""Where one lockstep step's time goes on the graph: a per-step timeline from DDS source stamps.

    python bench/graph_timeline.py               # ~1 min: 3 graphs of ~600 steps each
    python bench/graph_timeline.py --steps 300 --graphs 1

The lockstep loop of ``bench/graph.py`` (sim_bridge <-> skill_executor <-> sequencer, three
processes, no images) runs while a probe records, for every step t, the DDS *source*
timestamp (the moment the publishing process handed the message to DDS, one clock for all
processes on the host) of each message of the loop:

    /scene/joint_states(t)  first state message of step t (sim_bridge)
    /scene/lights(t)        the sequencer's second input
    /ee_pose(t)             last state message the loop needs (sim_bridge)
    /sequencer/progress(t)  the sequencer's answer (judged from the scene)
    /skill/pose_target(t)   the executor's answer (needs /ee_pose(t) and progress(t))
    /joint_states(t)        last message sim_bridge publishes for a step

From these, per step (medians and p90 over all steps, microseconds):

* ``sim_publish``: /scene/joint_states(t) -> /ee_pose(t): the sim publishing the loop's inputs;
* ``sequencer``: /scene/lights(t) -> progress(t): wake-up, parse, judge, publish;
* ``executor_after_last_input``: the later of /ee_pose(t) and progress(t) -> target(t): wake-up,
  parse, GMR, publish (and which input came last: ``progress_last_fraction``);
* ``sim_step``: target(t) -> /scene/joint_states(t+1): the sim's wake-up, IK + physics, state
  readout and building the first message;
* ``sim_after_loop``: /ee_pose(t) -> /joint_states(t): what the sim publishes after the loop's
  inputs (off the critical path unless the executor answers sooner);
* ``step``: /scene/joint_states(t) -> /scene/joint_states(t+1), the whole step.

Beside it: each process's CPU time per step over the window (all threads, DDS included, from
/proc), the in-process ``world.step`` time, and the in-process loop's rate measured with the
graph paused right before and after (``bench/graph.py``'s peer), so the graph's share can be
read off. The
probe's readers cost each publisher one more delivery; the graph's rate with the probe is
reported beside the one ``bench/graph.py`` measures with a passive probe.
Results go to ``bench/graph_timeline.json`` (with the machine's load, bench/machine_load.py).
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
import time
from pathlib import Path

import benchlib  # bench/benchlib.py, first: it puts this checkout on sys.path
import graph as bench_graph  # bench/graph.py: the graph, its helpers and the in-process peer

REPO = benchlib.REPO


def _percentiles(values: list[float]) -> dict[str, float | None]:
    return {"p50": bench_graph._pct(values, 50), "p90": bench_graph._pct(values, 90), "n": len(values)}


def timeline(run_dir: Path, steps: int, seed: int, warmup_steps: int, peer) -> dict:
    """One lockstep graph: the per-step source-stamp timeline over ``steps`` steps; ``peer()``
    (the in-process rate) runs with the graph paused right before and after them."""
    from geometry_msgs.msg import PoseStamped
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState
    from skillgraph_interfaces.msg import SequencerProgress

    from msgs_py import cdr
    from msgs_py import topics as T

    topics = {T.SCENE_JOINTS: JointState, T.SCENE_LIGHTS: JointState, T.EE_POSE: PoseStamped,
              T.SEQUENCER_PROGRESS: SequencerProgress, T.POSE_TARGET: PoseStamped, T.JOINT_STATES: JointState}
    stamps: dict[str, dict[int, int]] = {t: {} for t in topics}
    nodes = bench_graph.control_nodes(bench_graph.TASK_UNIT * 60, seed, 0, 0, False)
    res: dict = {}
    with bench_graph.running_graph(nodes, run_dir) as (graph, ctx, info):
        probe = ctx.node("timeline_probe")
        deep = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        for topic, cls in topics.items():
            def on(data, minfo, _store=stamps[topic]):
                _store[bench_graph._step_of(cdr.stamp_of_cdr(data))] = minfo["source_timestamp"]
            probe.create_subscription(cls, topic, on, deep, raw=True)
        bench_graph._spin_until(ctx, graph, lambda: max(stamps[T.EE_POSE], default=-1) >= warmup_steps, 60,
                                f"{warmup_steps} lockstep steps")
        peers = [bench_graph._paused(graph, peer)]
        pids = {name: p.proc.pid for name, p in graph.procs.items()}
        cpu0 = {n: bench_graph._proc_cpu_s(pid) for n, pid in pids.items()}
        first = max(stamps[T.EE_POSE])
        t0 = time.monotonic()
        bench_graph._spin_until(ctx, graph, lambda: max(stamps[T.JOINT_STATES], default=-1) >= first + steps + 1,
                                120, f"{steps} more steps")
        wall = time.monotonic() - t0
        cpu1 = {n: bench_graph._proc_cpu_s(pid) for n, pid in pids.items()}
        peers.append(bench_graph._paused(graph, peer))
        bench_graph._check_alive(graph)
    s = stamps
    seg: dict[str, list[float]] = {k: [] for k in ("sim_publish", "sequencer", "executor_after_last_input",
                                                   "sim_step", "sim_after_loop", "step")}
    progress_last = 0
    counted = 0
    for t in range(first + 1, first + steps + 1):
        try:
            scene, lights = s[T.SCENE_JOINTS][t], s[T.SCENE_LIGHTS][t]
            ee, prog = s[T.EE_POSE][t], s[T.SEQUENCER_PROGRESS][t]
            target, joints, scene_next = s[T.POSE_TARGET][t], s[T.JOINT_STATES][t], s[T.SCENE_JOINTS][t + 1]
        except KeyError:
            continue
        counted += 1
        seg["sim_publish"].append((ee - scene) / 1e3)
        seg["sequencer"].append((prog - lights) / 1e3)
        seg["executor_after_last_input"].append((target - max(ee, prog)) / 1e3)
        progress_last += prog > ee
        seg["sim_step"].append((scene_next - target) / 1e3)
        seg["sim_after_loop"].append((joints - ee) / 1e3)
        seg["step"].append((scene_next - scene) / 1e3)
    res["steps_timed"] = counted
    res["inprocess_steps_per_s"] = sum(peers) / len(peers)
    res["inprocess_before_after"] = peers
    res["segments_us"] = {k: _percentiles(v) for k, v in seg.items()}
    res["progress_last_fraction"] = progress_last / counted if counted else None
    res["steps_per_s_with_probe"] = steps / wall
    res["cpu_ms_per_step"] = {n: (cpu1[n] - cpu0[n]) * 1e3 / steps for n in pids
                              if cpu0[n] is not None and cpu1[n] is not None}
    res["exit_codes"] = info["exit_codes"]
    return res


def main(argv: list[str] | None = None) -> int:
    ap = benchlib.parser(__doc__, __file__)
    ap.add_argument("--steps", type=int, default=600, help="steps timed per graph")
    ap.add_argument("--graphs", type=int, default=3, help="graphs started (medians over them)")
    ap.add_argument("--warmup-steps", type=int, default=90)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    load_watch = benchlib.start()
    bench_graph.prepare_environment()
    world = bench_graph.TabletopWorld()
    skills = bench_graph.load_skills(bench_graph.SKILLS_DIR)
    work = Path(tempfile.mkdtemp(prefix="skillgraph-bench-timeline-"))
    runs = []
    for g in range(args.graphs):
        phys = bench_graph.physics_times(world, skills, args.seed)
        run = timeline(work / f"graph{g}", args.steps, args.seed, args.warmup_steps,
                       lambda: bench_graph.inprocess_rate(world, skills, bench_graph.TASK_UNIT, args.seed, 1.0))
        run["ratio"] = run["steps_per_s_with_probe"] / run["inprocess_steps_per_s"]
        run["control_step_us_p50"] = phys["control_step_us_p50"]
        runs.append(run)
        seg = run["segments_us"]
        print(f"graph {g + 1}/{args.graphs}: step p50 {seg['step']['p50']:.0f} us = sim step "
              f"{seg['sim_step']['p50']:.0f} + publish {seg['sim_publish']['p50']:.0f} + executor "
              f"{seg['executor_after_last_input']['p50']:.0f} (+ waits); sequencer {seg['sequencer']['p50']:.0f}; "
              f"in-process world.step {run['control_step_us_p50']:.0f} us; CPU ms/step {run['cpu_ms_per_step']}; "
              f"{run['steps_per_s_with_probe']:.0f} vs {run['inprocess_steps_per_s']:.0f} steps/s "
              f"({run['ratio']:.2f}x)",
              flush=True)
    keys = runs[0]["segments_us"].keys()
    median = {k: benchlib.median([r["segments_us"][k]["p50"] for r in runs]) for k in keys}
    median_p90 = {k: benchlib.median([r["segments_us"][k]["p90"] for r in runs]) for k in keys}
    result = benchlib.header(__file__, bench_graph._ros_versions()) | {
        "params": benchlib.params(args),
        "median_of_p50_us": median,
        "median_of_p90_us": median_p90,
        "progress_last_fraction": benchlib.median([r["progress_last_fraction"] for r in runs]),
        "cpu_ms_per_step": {n: benchlib.median([r["cpu_ms_per_step"].get(n) for r in runs])
                            for n in runs[0]["cpu_ms_per_step"]},
        "control_step_us_p50": benchlib.median([r["control_step_us_p50"] for r in runs]),
        "inprocess_steps_per_s": benchlib.median([r["inprocess_steps_per_s"] for r in runs]),
        "graph_steps_per_s_with_probe": benchlib.median([r["steps_per_s_with_probe"] for r in runs]),
        "ratio_with_probe": benchlib.median([r["ratio"] for r in runs]),
        "runs": runs,
    }
    benchlib.save(result, args.out, load_watch)
    print(json.dumps({k: result[k] for k in ("median_of_p50_us", "progress_last_fraction", "cpu_ms_per_step",
                                             "control_step_us_p50", "inprocess_steps_per_s",
                                             "graph_steps_per_s_with_probe", "ratio_with_probe")}, indent=1))
    return 0


if __name__ == "__main__":
    os.environ.setdefault("PYTHONUNBUFFERED", "1")
    sys.exit(main())
