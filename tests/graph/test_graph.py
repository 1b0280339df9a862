"""Topic-level tests of the node graph: separate processes, one isolated domain per test."""

from __future__ import annotations

import itertools
import json
import os
import re
import signal
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from msgs_py import convert, qos, skill_msgs
from msgs_py import topics as T
from ros_helpers import pids_in_domain, reserve_domain_id, ros_domain  # noqa: F401 - ros_domain is a fixture
from ros_nodes.launch import launcher
from sim_bridge.tabletop.skill_rollout import run_task as run_task_in_process
from sim_bridge.tabletop.world import TabletopWorld
from skillgraph.errors import BagError
from skillgraph.skills.refinement import N_FIELDS
from skillgraph_cli.evaluate import load_skills

pytestmark = pytest.mark.slow  # separate node processes on DDS

REPO = Path(__file__).resolve().parents[2]
SKILLS_DIR = REPO / "policies" / "skills"
TASK, SEED = "DA", 5  # two skills, about 80 control steps


def _published(log: Path) -> dict[str, int]:
    """The per-topic publish counts a node logs at shutdown."""
    m = re.search(r"published (\{.*\})", log.read_text())
    assert m, f"no publish counts in {log}"
    return json.loads(m.group(1))


@pytest.fixture(scope="module")
def in_process_outcome():
    world = TabletopWorld()
    try:
        run = run_task_in_process(world, TASK, load_skills(SKILLS_DIR), SEED)
    finally:
        world.close()
    # A starts where D pressed the button, outside the SSP box: it makes its entry move first.
    assert run.runs[0].entry_steps == 0 and run.runs[1].entry_steps > 0
    return [{"skill": r.skill, "success": r.success, "steps": r.steps, "entry_steps": r.entry_steps}
            for r in run.runs]


@pytest.fixture(scope="module")
def recorded_run(tmp_path_factory, in_process_outcome):
    """One full graph run (sim_bridge, executor, refiner with the zero policy, sequencer, recorder)."""
    out = tmp_path_factory.mktemp("runs")
    with reserve_domain_id() as domain:
        res = launcher.run_task(TASK, SEED, record=True, refiner="zero", skills_dir=str(SKILLS_DIR), out=out,
                                domain_id=domain, timeout_s=120, log=lambda *_: None)
    return res


def test_graph_outcome_equals_in_process_evaluation(recorded_run, in_process_outcome):
    res = recorded_run
    assert res.ok, (res.died, res.interrupted, res.run_dir)
    plain = [{k: v for k, v in r.items() if k != "entry_steps"} for r in in_process_outcome]
    assert res.result["skills"] == plain
    leading = 0
    for r in in_process_outcome:
        if not r["success"]:
            break
        leading += 1
    assert res.result["completed"] == leading
    # Lockstep held: no step was taken on a timeout (that would make the run timing-dependent).
    logs = res.run_dir / "logs"
    assert "'timeouts': 0" in (logs / "sim_bridge.log").read_text()
    executor_log = (logs / "skill_executor.log").read_text()
    assert "'wait_timeouts': 0" in executor_log
    # Every node stopped cleanly (exit 0), and the result file is where it says.
    assert set(res.exit_codes.values()) == {0}, res.exit_codes
    assert json.loads((res.run_dir / "result.json").read_text())["skills"] == plain
    # The progress says which steps were the entry move's: as many as the executor and the
    # in-process run made, all of them the second skill's.
    with AnyReader([res.bag]) as reader:
        conns = [c for c in reader.connections if c.topic == T.SEQUENCER_PROGRESS]
        progress = [skill_msgs.msg_to_progress(reader.deserialize(r, c.msgtype))
                    for c, _, r in reader.messages(connections=conns)]
    entering = [p for p in progress if p.entering]
    assert len(entering) == in_process_outcome[1]["entry_steps"] and {p.active for p in entering} == {"A"}
    assert re.search(rf"'entry_steps': {len(entering)}\b", executor_log), "the executor entered otherwise"


def test_bag_has_every_topic_with_the_published_counts(recorded_run):
    res = recorded_run
    with AnyReader([res.bag]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
    expected_topics = {T.CLOCK, T.JOINT_STATES, T.EE_POSE, T.GRIPPER_IMAGE, T.STATIC_IMAGE, T.SCENE_JOINTS,
                       T.SCENE_LIGHTS, T.SKILL_ACTIVE, T.SKILL_STATUS, T.POSE_TARGET, T.GRIPPER_COMMAND,
                       T.PARAM_DELTA, T.SEQUENCER_PROGRESS, T.SEQUENCER_RESULT}
    assert expected_topics <= set(counts), expected_topics - set(counts)
    logs = res.run_dir / "logs"
    published = {**_published(logs / "sim_bridge.log"), **_published(logs / "skill_executor.log")}
    for topic, n in published.items():
        if qos.qos_for(topic).reliability.name == "RELIABLE":
            assert counts[topic] == n, (topic, counts[topic], n)
    # The zero-policy refiner decided every 16 steps of each skill.
    assert counts[T.PARAM_DELTA] >= 2


def test_every_topic_of_the_bag_decodes_by_field_name_from_the_bag_alone(recorded_run):
    """No label protocol is left: each contract topic has its typed message, and a reader with none of
    this project's code (rosbags from the bag's own ros2msg schemas, as Foxglove reads them) gets fields."""
    with AnyReader([recorded_run.bag]) as reader:  # no typestore: the definitions come from the bag
        first = {}
        for c in reader.connections:
            raw = next((r for _, _, r in reader.messages(connections=[c])), None)
            if raw is not None:  # a topic with a publisher and no message yet (/skill/loaded: no swap)
                first[c.topic] = (c.msgtype, reader.deserialize(raw, c.msgtype))
    for topic, (msgtype, _) in first.items():
        if topic in T.TOPIC_TYPES:
            assert msgtype == T.TOPIC_TYPES[topic], topic
    assert {t for t, (m, _) in first.items() if m.startswith("skillgraph_interfaces/")} == {
        T.PARAM_DELTA, T.REFINER_TRANSITION, T.SEQUENCER_PROGRESS, T.SEQUENCER_RESULT}
    result = first[T.SEQUENCER_RESULT][1]
    assert result.task == TASK
    assert [s.skill for s in result.skills] == [s["skill"] for s in recorded_run.result["skills"]]
    assert first[T.SEQUENCER_PROGRESS][1].skill_count == len(TASK)
    delta = first[T.PARAM_DELTA][1]
    assert delta.fields_per_component == 10 and len(delta.delta) == 10 * delta.n_components
    assert first[T.REFINER_TRANSITION][1].skill == delta.skill


def _compose(a, b):
    """(t, q) of frame b expressed through a: a * b, quaternions x, y, z, w."""
    (ta, qa), (tb, qb) = a, b

    def rot(q, v):
        x, y, z, w = q
        u = np.array([x, y, z])
        return v + 2 * np.cross(u, np.cross(u, v) + w * v)

    x1, y1, z1, w1 = qa
    x2, y2, z2, w2 = qb
    q = np.array([w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2, w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
                  w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2, w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2])
    return ta + rot(np.asarray(qa), np.asarray(tb)), q


def test_a_bag_draws_the_robot_from_its_description_and_tf(recorded_run, tmp_path):
    """/robot_description is latched into the bag; skillgraph-bag tf adds /tf from /joint_states (on a
    copy without the live ones), and the URDF chain base -> grasp target it gives is the recorded /ee_pose."""
    from skillgraph.bags.rosbag import read_bag
    from skillgraph_cli.bag import main as bag_main
    from tf_helpers import copy_without, unresolved_mesh_uris

    bag = copy_without(recorded_run.bag, tmp_path / "without_tf", {T.TF, T.TF_STATIC})  # the live ones out
    out = tmp_path / "with_tf"
    assert bag_main(["tf", str(bag), "--out", str(out)]) == 0
    assert bag_main(["tf", str(bag), "--out", str(out)]) == 2  # exists: refused, not overwritten
    msgs = read_bag(out, [T.ROBOT_DESCRIPTION, T.TF, T.TF_STATIC, T.JOINT_STATES, T.EE_POSE])
    ((_, desc),) = msgs[T.ROBOT_DESCRIPTION]
    # Meshes by package:// URIs that the ament index resolves to installed files (the sim's own meshes).
    assert '<robot name="panda"' in desc.data and "file://" not in desc.data
    assert unresolved_mesh_uris(desc.data, tmp_path / "install") == []
    assert len(msgs[T.TF]) == len(msgs[T.JOINT_STATES])
    ee = {convert.ns_from_stamp(m.header.stamp): m.pose for _, m in msgs[T.EE_POSE]}
    checked = 0
    ((_, static),) = msgs[T.TF_STATIC]  # the fixed joints (hand, grasp target, cameras)
    for _, tf in msgs[T.TF][::10]:
        edges = {t.child_frame_id: t for t in [*static.transforms, *tf.transforms]}
        frame, chain = "panda_grasptarget", []
        while frame in edges:
            chain.append(edges[frame])
            frame = edges[frame].header.frame_id
        assert frame == "panda_link0"  # the base frame of every pose
        pose = (np.zeros(3), np.array([0.0, 0, 0, 1]))
        for t in reversed(chain):
            tr, r = t.transform.translation, t.transform.rotation
            pose = _compose(pose, (np.array([tr.x, tr.y, tr.z]), np.array([r.x, r.y, r.z, r.w])))
        stamp = convert.ns_from_stamp(tf.transforms[0].header.stamp)
        if stamp in ee:
            p = ee[stamp].position
            np.testing.assert_allclose(pose[0], [p.x, p.y, p.z], atol=1e-4)
            checked += 1
    assert checked >= 5


def test_lockstep_stream_is_one_answer_per_state(recorded_run):
    res = recorded_run
    with AnyReader([res.bag]) as reader:
        conns = {c.topic: c for c in reader.connections}
        poses = [reader.deserialize(r, c.msgtype) for c, _, r in reader.messages(connections=[conns[T.EE_POSE]])]
        targets = [reader.deserialize(r, c.msgtype) for c, _, r in reader.messages(connections=[conns[T.POSE_TARGET]])]
    pose_stamps = [convert.ns_from_stamp(m.header.stamp) for m in poses]
    target_stamps = [convert.ns_from_stamp(m.header.stamp) for m in targets]
    assert target_stamps == sorted(target_stamps) and len(set(target_stamps)) == len(target_stamps)
    assert set(target_stamps) <= set(pose_stamps)
    # Consecutive 30 Hz steps, no gap: the sim never stepped without its command.
    steps = np.round(np.array(target_stamps) * 30e-9).astype(int)
    assert np.all(np.diff(steps) == 1)


def _bag_targets(bag: Path) -> list[tuple[int, tuple[float, ...]]]:
    with AnyReader([bag]) as reader:
        conns = [c for c in reader.connections if c.topic == T.POSE_TARGET]
        out = []
        for c, _, raw in reader.messages(connections=conns):
            m = reader.deserialize(raw, c.msgtype)
            p, o = m.pose.position, m.pose.orientation
            out.append((convert.ns_from_stamp(m.header.stamp), (p.x, p.y, p.z, o.x, o.y, o.z, o.w)))
    return out


def test_lockstep_replay_reproduces_the_pose_target_stream(recorded_run, ros_domain):
    """The recorded states, progress and refiner deltas drive a fresh executor: it answers exactly as recorded."""
    from geometry_msgs.msg import PoseStamped

    recorded = _bag_targets(recorded_run.bag)
    ex = ros_domain.start_node(["skillgraph-skill-executor", "--ros-args", "-p", f"skills_dir:={SKILLS_DIR}",
                                "-p", "lockstep:=true", "-p", "sync_refiner:=true"])
    with ros_domain.context() as ros:
        node = ros.node("probe")
        got = []
        deep = qos.qos_for(T.POSE_TARGET)
        deep.depth = 1000  # this probe must not fall behind a keep-last-10 queue and lose targets
        node.create_subscription(PoseStamped, T.POSE_TARGET, got.append, deep)
        ros.spin_until(lambda: node.count_publishers(T.POSE_TARGET) > 0, 20, "the executor")
        player = ros_domain.start_node([
            "skillgraph-play", str(recorded_run.bag), "--ros-args", "-p", "lockstep:=true",
            "-p", "step_by:=header_stamp", "-p", "lockstep_timeout_s:=2.0", "-p", "wait_for_subscribers:=true",
            "-p", f"topics:=['{T.EE_POSE}', '{T.SEQUENCER_PROGRESS}', '{T.PARAM_DELTA}']",
            "-p", "publish_clock:=false"])
        ros.spin_until(lambda: player.poll() is not None, 120, "the end of the replay")
        assert player.poll() == 0, player.output()[-2000:]
        try:
            ros.spin_until(lambda: len(got) >= len(recorded), 10, "every pose target")
        except TimeoutError:
            stamps = [convert.ns_from_stamp(m.header.stamp) for m in got]
            raise AssertionError(f"{len(got)} of {len(recorded)} targets; recorded stamps "
                                 f"{[t for t, _ in recorded][:8]}..., replayed {stamps[:8]}...; player: "
                                 f"{player.output()[-800:]}; executor: {ex.output()[-1500:]}") from None
    assert ex.stop() == 0
    replayed = [(convert.ns_from_stamp(m.header.stamp),
                 (m.pose.position.x, m.pose.position.y, m.pose.position.z, m.pose.orientation.x,
                  m.pose.orientation.y, m.pose.orientation.z, m.pose.orientation.w)) for m in got]
    # The run's last answered state may lie after the recorder's last target: compare the common span.
    assert replayed[: len(recorded)] == recorded
    # Only steps the recording holds half of wait out their timeout: the last states, recorded
    # after the sequencer had stopped (no progress for them).
    with AnyReader([recorded_run.bag]) as reader:
        stamps = {t: set() for t in (T.EE_POSE, T.SEQUENCER_PROGRESS)}
        for c, _, raw in reader.messages(connections=[c for c in reader.connections if c.topic in stamps]):
            stamps[c.topic].add(convert.ns_from_stamp(reader.deserialize(raw, c.msgtype).header.stamp))
    unanswerable = len(stamps[T.EE_POSE] ^ stamps[T.SEQUENCER_PROGRESS])
    m = re.search(r"(\d+) timed out", player.output())
    assert m and int(m.group(1)) <= unanswerable, (unanswerable, player.output()[-1500:])


def test_malformed_deltas_and_unknown_skills_are_rejected_and_counted(ros_domain):
    """The executor alone (free mode), driven by a probe node; execution must go on."""
    from diagnostic_msgs.msg import DiagnosticStatus
    from geometry_msgs.msg import PoseStamped
    from skillgraph_interfaces.msg import ParamDelta
    from std_msgs.msg import String

    skills = load_skills(SKILLS_DIR)
    # entry:=never: the probe's poses lie outside the SSP box, and this test is about the deltas.
    ex = ros_domain.start_node(["skillgraph-skill-executor", "--ros-args", "-p", f"skills_dir:={SKILLS_DIR}",
                                "-p", "entry:=never", "-p", "lockstep:=false", "-p", "status_every:=1"])
    with ros_domain.context() as ros:
        node = ros.node("probe")
        pub_pose = node.create_publisher(PoseStamped, T.EE_POSE, qos.qos_for(T.EE_POSE))
        pub_active = node.create_publisher(String, T.SKILL_ACTIVE, qos.qos_for(T.SKILL_ACTIVE))
        pub_delta = node.create_publisher(ParamDelta, T.PARAM_DELTA, qos.qos_for(T.PARAM_DELTA))
        targets, statuses = [], []
        node.create_subscription(PoseStamped, T.POSE_TARGET, targets.append, qos.qos_for(T.POSE_TARGET))
        node.create_subscription(DiagnosticStatus, T.SKILL_STATUS, statuses.append, qos.qos_for(T.SKILL_STATUS))
        ros.spin_until(lambda: pub_pose.get_subscription_count() and pub_delta.get_subscription_count()
                       and node.count_publishers(T.POSE_TARGET), 20, "the executor")
        pub_active.publish(convert.string_to_msg("C"))
        stamp = [10**9]
        probe_pos = skills["C"].goal + np.array([-0.05, -0.1, 0.1])

        def tick():
            """One EE pose (a new step): with status_every:=1 every step brings a fresh status,
            so no single status message the probe might miss at start-up decides the test."""
            stamp[0] += 33_333_333
            pub_pose.publish(convert.pose_to_msg(probe_pos, [1.0, 0, 0, 0], stamp[0]))

        def status_says(pred):
            def check():
                tick()
                ros.spin_for(0.02)
                vals = [skill_msgs.msg_to_status(s)[3] for s in statuses]
                return bool(vals) and pred(vals[-1])
            return check

        ros.spin_until(status_says(lambda v: v.get("skill") == "C"), 20, "skill C active")
        k = skills["C"].n_components
        size = k * N_FIELDS
        good = skill_msgs.delta_to_msg("C", np.zeros(size), 0)
        bad = []
        wrong_len = skill_msgs.delta_to_msg("C", np.zeros(size + N_FIELDS), 0)
        bad.append(wrong_len)
        nan = skill_msgs.delta_to_msg("C", np.full(size, np.nan), 0)
        bad.append(nan)
        out_of_bounds = skill_msgs.delta_to_msg("C", np.full(size, 0.5), 0)
        bad.append(out_of_bounds)
        other_skill = skill_msgs.delta_to_msg("A", np.zeros(size), 0)
        bad.append(other_skill)
        wrong_shape = skill_msgs.delta_to_msg("C", np.zeros(size), 0)
        wrong_shape.fields_per_component = 5
        bad.append(wrong_shape)
        pub_delta.publish(good)
        for msg in bad:
            pub_delta.publish(msg)
        pub_active.publish(convert.string_to_msg("Z"))  # unknown: ignored, C keeps running

        def counters():
            vals = [skill_msgs.msg_to_status(s)[3] for s in statuses]
            return vals[-1] if vals else {}
        ros.spin_until(status_says(lambda v: v.get("deltas_rejected") == "5" and v.get("unknown_skills") == "1"),
                       20, "5 rejected deltas and 1 unknown skill in /skill/status")
        assert counters()["deltas_applied"] == "1"
        assert counters()["skill"] == "C"
        # Execution goes on with C's last good (here: original) parameters.
        pos = skills["C"].goal + np.array([-0.05, -0.1, 0.1])
        last = stamp[0] + 10**9  # newer than every tick: states older than the last answer are ignored
        pub_pose.publish(convert.pose_to_msg(pos, [1.0, 0, 0, 0], last))
        ros.spin_until(lambda: any(convert.ns_from_stamp(m.header.stamp) == last for m in targets), 10,
                       "a pose target after the bad input")
        answer = [m for m in targets if convert.ns_from_stamp(m.header.stamp) == last][-1]
        got, _ = convert.msg_to_pose(answer)
        expected, _ = skills["C"].step(pos)
        np.testing.assert_allclose(got, expected, atol=1e-12)
    assert ex.stop() == 0
    log = ex.output()
    for reason in ("shape", "nan", "out of bounds", "while C is active", "fields_per_component 5",
                   "unknown skill 'Z'"):
        assert reason in log, reason


@pytest.mark.parametrize("victim", ["sim_bridge", "sequencer"])
def test_a_killed_node_stops_the_rest_and_is_reported(tmp_path, victim):
    """Any node, the sequencer (whose exit normally ends the run) too: named, and the run fails."""
    with reserve_domain_id() as domain:
        box = {}

        def kill_when_running():
            deadline = time.monotonic() + 60
            while time.monotonic() < deadline:
                pids = pids_in_domain(f"ros_nodes.{victim}_node", domain)
                runs = list(tmp_path.glob("*/logs/sequencer.log"))
                if pids and runs and "start" in runs[0].read_text():
                    time.sleep(0.3)
                    for pid in pids:
                        os.kill(pid, signal.SIGKILL)
                    box["killed"] = pids
                    return
                time.sleep(0.05)

        killer = threading.Thread(target=kill_when_running, daemon=True)
        killer.start()
        # A long task in free mode at real time: it is still running when the sim is killed.
        res = launcher.run_task("ABCDA'B'C'", 1, mode="free", skills_dir=str(SKILLS_DIR), out=tmp_path,
                                domain_id=domain, timeout_s=90, log=lambda *_: None)
        killer.join(timeout=5)
        assert box.get("killed"), f"the {victim} was never seen running"
        assert any(d.startswith(victim) for d in res.died), res.died
        assert not res.ok
        for module in ("sim_bridge_node", "skill_executor_node", "sequencer_node"):
            assert not pids_in_domain(f"ros_nodes.{module}", domain), f"{module} left running"


def test_a_trained_agent_refines_on_the_graph(tmp_path):
    """skill_refiner loads a (tiny, briefly trained) SAC-N-GMM agent and its deltas are applied."""
    from skillgraph.sacngmm.agent import SACNGMMConfig
    from skillgraph_cli import train

    cfg = SACNGMMConfig(latent_dim=8, ae_channels=(8, 8, 8, 8), hidden=(32, 32), learning_starts=10, batch_size=8,
                        buffer_size=200, seed=1)
    train.train(cfg, 20, tmp_path / "train", SKILLS_DIR, progress=False)
    with reserve_domain_id() as domain:
        res = launcher.run_task("DC", 5, record=True, policy="sac-n-gmm", refiner=str(tmp_path / "train" / "agent"),
                                skills_dir=str(SKILLS_DIR), out=tmp_path / "runs", domain_id=domain, timeout_s=180,
                                log=lambda *_: None)
    assert res.ok, res.died
    # Refined on the graph exactly as in process (same agent, same seed, same decision schedule).
    from sim_bridge.tabletop.skill_rollout import RefinerHook
    from skillgraph.sacngmm.policies import load_policy

    skills = load_skills(SKILLS_DIR)
    world = TabletopWorld()
    try:
        hook = RefinerHook(world, load_policy(str(tmp_path / "train" / "agent"), skills))
        local = run_task_in_process(world, "DC", skills, 5, hook=hook)
    finally:
        world.close()
    assert [(r.skill, r.success, r.steps) for r in local.runs] == [
        (r["skill"], r["success"], r["steps"]) for r in res.result["skills"]]
    # The recorded run is learnable: one transition per decision, closed by the next decision
    # or by the sequencer's verdict, whose outcome it carries.
    from skillgraph.sacngmm.rollout_bag import read_transitions
    from skillgraph.skills.refinement import RefinementSpace

    spaces = {sid: RefinementSpace(sk) for sid, sk in skills.items()}
    trans = read_transitions(res.bag, spaces)
    assert trans and [t.decision for t in trans] == list(range(len(trans)))
    for skill in res.result["skills"]:
        mine = [t for t in trans if t.skill == skill["skill"]]
        assert mine and len(mine) == -(-skill["steps"] // 16), (skill, len(mine))  # ceil(steps / 16)
        last = mine[-1]
        assert (last.terminated, last.truncated, last.reward) == (
            (True, False, 10.0) if skill["success"] else (False, True, 0.0))
        assert last.control_steps == skill["steps"]
        for a, b in itertools.pairwise(mine):  # each next observation is the next decision's observation
            assert not (a.terminated or a.truncated) and a.reward == 0.0
            np.testing.assert_array_equal(a.next_ee_pose, b.ee_pose)
            np.testing.assert_array_equal(a.next_image, b.image)
    # A stranger's transitions in a bag are refused by name: a second record of a decision, or
    # the recorder's count of two publishers on the topic.
    _copy_bag(res.bag, tmp_path / "doubled", double=T.REFINER_TRANSITION)
    with pytest.raises(BagError, match="are both env 0 episode 0 decision 0"):
        read_transitions(tmp_path / "doubled", spaces)
    _copy_bag(res.bag, tmp_path / "counted", publishers={T.REFINER_TRANSITION: 2})
    with pytest.raises(BagError, match="2 publishers on /refiner/transition"):
        read_transitions(tmp_path / "counted", spaces)
    logs = res.run_dir / "logs"
    refiner_log = (logs / "skill_refiner.log").read_text()
    m = re.search(r"'deltas': (\d+), 'repaired': (\d+)", refiner_log)
    assert m and int(m.group(1)) >= 1, refiner_log[-1500:]
    executor_log = (logs / "skill_executor.log").read_text()
    m2 = re.search(r"'deltas_applied': (\d+), 'deltas_rejected': (\d+)", executor_log)
    assert m2 and int(m2.group(1)) == int(m.group(1)) and int(m2.group(2)) == 0, executor_log[-1500:]


def _copy_bag(src: Path, dst: Path, double: str = "", publishers: dict | None = None) -> None:
    """``src`` rewritten to ``dst``, raw: the first message of ``double`` twice, ``publishers`` as the recorder's
    count."""
    from rosbags.rosbag2 import Reader

    from skillgraph.bags.rosbag import BagWriter
    from skillgraph.bags.trust import PUBLISHERS_KEY

    with Reader(src) as reader, BagWriter(dst) as writer:
        for conn in reader.connections:
            writer.add_topic(conn.topic, conn.msgtype)
        doubled = False
        for conn, stamp, raw in reader.messages():
            writer.write(conn.topic, stamp, raw)
            if conn.topic == double and not doubled:
                writer.write(conn.topic, stamp, raw)
                doubled = True
        writer.set_metadata(PUBLISHERS_KEY, json.dumps(publishers or {}))


def test_direct_cdr_codecs_read_and_write_what_rclpy_does():
    """The nodes publish msgs_py.cdr bytes on the lockstep path: rclpy and rosbags must decode them as the
    messages convert builds, and the parsers must read rclpy's own bytes (padding aside, see msgs_py.cdr)."""
    from geometry_msgs.msg import PoseStamped
    from rclpy.serialization import deserialize_message, serialize_message
    from rosbags.typesys import Stores, get_typestore
    from sensor_msgs.msg import JointState

    from msgs_py import cdr
    from sim_bridge.robot.panda import JOINT_NAMES
    from sim_bridge.tabletop.layout import SCENE_JOINTS

    store = get_typestore(Stores.ROS2_JAZZY)
    rng = np.random.default_rng(0)
    for frame in ("panda_link0", "", "abc", "abcdefgh"):
        pos, quat = rng.normal(size=3), rng.normal(size=4)
        quat /= np.linalg.norm(quat)
        msg = convert.pose_to_msg(pos, quat, 12_345_678_901, frame)
        data = cdr.pose_cdr(pos, quat, 12_345_678_901, frame)
        assert deserialize_message(data, PoseStamped) == msg
        assert store.deserialize_cdr(data, "geometry_msgs/msg/PoseStamped").header.frame_id == frame
        stamp, got_frame, p, q = cdr.parse_pose_cdr(serialize_message(msg))
        assert (stamp, got_frame) == (12_345_678_901, frame) and np.array_equal(p, pos) and np.array_equal(q, quat)
    for names in (JOINT_NAMES, SCENE_JOINTS, T.LIGHT_NAMES):
        n = len(names)
        for vel, eff in ((None, None), (rng.normal(size=n), rng.normal(size=n)), (rng.normal(size=n), None)):
            p = rng.normal(size=n)
            msg = convert.joint_state_to_msg(names, p, vel, eff, stamp_ns=5_000_000_033)
            data = cdr.joint_state_cdr(names, p, vel, eff, stamp_ns=5_000_000_033)
            assert deserialize_message(data, JointState) == msg
            store.deserialize_cdr(data, "sensor_msgs/msg/JointState")  # rosbags is strict about the length
            stamp, got_names, got_p, got_v, _ = cdr.parse_joint_state_cdr(serialize_message(msg))
            assert stamp == 5_000_000_033 and got_names == list(names) and np.array_equal(got_p, p)
            assert got_v.size == 0 if vel is None else np.array_equal(got_v, vel)
    assert cdr.parse_lights_cdr(cdr.joint_state_cdr(T.LIGHT_NAMES, [1.0, 0.0], stamp_ns=7)) == (
        7, {"lightbulb": True, "led": False})
    assert cdr.clock_cdr(42_000_000_007) == serialize_message(convert.clock_to_msg(42_000_000_007))
    assert cdr.float64_cdr(0.25) == serialize_message(convert.float64_to_msg(0.25))
    # The sequencer's progress and the refiner's deltas (skillgraph_interfaces, msgs_py.typed_cdr).
    from skillgraph_interfaces.msg import ParamDelta, SequencerProgress

    from skillgraph.bags.typestore import typestore

    for prog, task in ((skill_msgs.Progress(123_456_789, "C'", 2, 17, "running"), "ABC'D"),
                       (skill_msgs.Progress(5, "", -1, 0, "done", "A:success"), "A")):
        data = skill_msgs.progress_to_cdr(prog, task)
        assert deserialize_message(data, SequencerProgress) == skill_msgs.progress_to_msg(prog, task)
        typestore().deserialize_cdr(data, T.TOPIC_TYPES[T.SEQUENCER_PROGRESS])
        assert skill_msgs.cdr_to_progress(serialize_message(skill_msgs.progress_to_msg(prog, task))) == prog
    for k in (1, 8):
        delta = rng.normal(size=10 * k)
        parsed = skill_msgs.cdr_to_delta(serialize_message(skill_msgs.delta_to_msg("B'", delta, 99)))
        assert (parsed.skill_id, parsed.stamp_ns) == ("B'", 99) and np.array_equal(parsed.delta, delta)
        data = skill_msgs.delta_to_cdr("B'", delta, 99)
        assert deserialize_message(data, ParamDelta) == skill_msgs.delta_to_msg("B'", delta, 99)
        typestore().deserialize_cdr(data, T.TOPIC_TYPES[T.PARAM_DELTA])
    for bad in (b"", b"\x00\x01\x00\x00", cdr.pose_cdr([0, 0, 0], [0, 0, 0, 1], 1, "x")[:30],
                b"\x00\x01\x00\x00" + b"\xff" * 40):
        for parse in (cdr.parse_pose_cdr, cdr.parse_joint_state_cdr, skill_msgs.cdr_to_progress,
                      skill_msgs.cdr_to_delta):
            with pytest.raises(convert.ConversionError):
                parse(bad)
    with pytest.raises(convert.ConversionError):
        cdr.pose_cdr([0, 0, np.nan], [0, 0, 0, 1], 1, "x")
    with pytest.raises(convert.ConversionError):
        cdr.pose_cdr([0, 0, 0], [0, 0, 0, 2], 1, "x")


def test_recorder_options_pass_through_the_launcher(tmp_path):
    with reserve_domain_id() as domain:
        res = launcher.run_task("D", 0, record=True, out=tmp_path, domain_id=domain, timeout_s=120, images=False,
                                recorder={"include": ["/ee_pose", "/skill/pose_target"], "max_duration_s": 0.5},
                                log=lambda *_: None)
    assert res.ok, (res.faults.untrusted, res.died)
    with AnyReader([res.bag]) as reader:
        assert {c.topic for c in reader.connections} == {T.EE_POSE, T.POSE_TARGET}
    assert len(list(res.bag.glob("*.mcap"))) >= 2  # split by duration
    with pytest.raises(launcher.LaunchError, match="need --record"):
        launcher.run_task("D", 0, out=tmp_path, recorder={"max_duration_s": 1.0})


def test_a_stopped_recorder_makes_the_run_untrusted_and_says_why(tmp_path):
    """SIGSTOP the recorder: the launcher SIGKILLs it after the grace period and must not call the
    run good -- the bag has no metadata.yaml and the recorder no fault report."""
    with reserve_domain_id() as domain:
        connected = threading.Event()

        def stop_recorder_when_running():
            # Only once the launcher has seen the whole graph: a recorder stopped during discovery is a
            # start-up failure (LaunchError), not the mid-run fault this test is about.
            deadline = time.monotonic() + 90
            while time.monotonic() < deadline:
                runs = list(tmp_path.glob("*/logs/sequencer.log"))
                pids = pids_in_domain("ros_nodes.recorder", domain)
                if connected.is_set() and pids and runs and "start" in runs[0].read_text():
                    for pid in pids:
                        os.kill(pid, signal.SIGSTOP)
                    return
                time.sleep(0.05)

        def log(line: str) -> None:
            if line.startswith("graph connected"):
                connected.set()

        threading.Thread(target=stop_recorder_when_running, daemon=True).start()
        res = launcher.run_task("DA", 0, record=True, skills_dir=str(SKILLS_DIR), out=tmp_path, domain_id=domain,
                                timeout_s=120, images=False, log=log)
    assert res.result is not None and not res.ok
    text = "\n".join(res.faults.untrusted)
    assert "recorder: no fault report" in text and "is not complete (no metadata.yaml)" in text, text
    assert res.exit_codes["recorder"] == -9
