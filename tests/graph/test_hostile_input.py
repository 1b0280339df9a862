"""A hostile graph: what a stranger on the domain publishes never takes a step, never displaces a
good message, is counted, and makes the launcher say the run cannot be trusted (issue 13)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from msgs_py import convert, qos, skill_msgs
from msgs_py import topics as T
from ros_helpers import alive, child_pids, reserve_domain_id, ros_domain, wait_for  # noqa: F401 - ros_domain is a fixture
from skillgraph.wire import faults

REPO = Path(__file__).resolve().parents[2]
SKILLS_DIR = REPO / "policies" / "skills"
STEP_NS = round(1e9 / 30)


# ------------------------------------------------------------------ the core: reports and logs

def test_reject_log_writes_a_flood_as_a_few_lines():
    lines: list[str] = []
    now = [0.0]
    log = faults.RejectLog(lines.append, burst=5, every_s=5.0, clock=lambda: now[0])
    for i in range(10_000):
        now[0] = i * 1e-4  # 10,000 rejects in one second
        log.warn("nan delta", f"delta {i} has NaN")
    assert len(lines) == 5, lines  # the burst, then silence within the same 5 s
    now[0] = 6.0
    log.warn("nan delta", "one more")
    assert len(lines) == 6 and "9996 more 'nan delta' rejects (10001 in all)" in lines[-1], lines[-1]
    log.warn("other kind", "first of its kind")  # a new kind is logged at once
    assert lines[-1] == "first of its kind"


def test_fault_summary_names_every_reason_not_to_trust_a_run(tmp_path):
    faults.write_report("sim_bridge", {"steps": 80, "malformed_targets": 3, "stale_targets": 2}, 0, tmp_path)
    faults.write_report("skill_executor", {"steps": 80, "repeated_states": 4}, 0, tmp_path)
    (tmp_path / "sequencer.json").write_text("{not json")
    s = faults.summarize(faults.read_reports(tmp_path),
                         {"sim_bridge": 0, "skill_executor": -9, "sequencer": 0, "recorder": -9})
    assert not s.trusted
    text = "\n".join(s.untrusted)
    assert "sim_bridge: malformed_targets=3" in text
    assert "stale_targets" not in text  # bookkeeping, not a fault
    assert "skill_executor: exit code -9" in text
    assert "sequencer: unreadable fault report (sequencer.json" in text
    assert "recorder: no fault report" in text
    assert s.totals["steps"] == 160
    assert "malformed_targets=3" in s.table()
    clean = tmp_path / "clean"
    clean.mkdir()
    faults.write_report("sim_bridge", {"steps": 80, "stale_targets": 2}, 0, clean)
    ok = faults.summarize(faults.read_reports(clean), {"sim_bridge": 0})
    assert ok.trusted and ok.table() == "faults (all nodes): none"


# ------------------------------------------------------------------ one node, driven by a probe

def _report(report_dir: Path, node: str) -> dict[str, int]:
    path = report_dir / f"{node}.json"
    assert path.is_file(), f"{node} left no fault report"
    return json.loads(path.read_text())["counters"]


def _raw_pose(stamp_ns: int, pos, quat, frame: str = convert.DEFAULT_FRAME):
    """A PoseStamped built field by field: convert.pose_to_msg refuses NaN (rightly)."""
    from geometry_msgs.msg import PoseStamped

    m = PoseStamped()
    m.header.stamp = convert.stamp_from_ns(stamp_ns)
    m.header.frame_id = frame
    m.pose.position.x, m.pose.position.y, m.pose.position.z = (float(v) for v in pos)
    m.pose.orientation.x, m.pose.orientation.y, m.pose.orientation.z, m.pose.orientation.w = (float(v) for v in quat)
    return m


@pytest.mark.slow
def test_a_bad_pose_target_never_takes_the_step_and_a_second_source_is_caught(ros_domain, tmp_path):
    from geometry_msgs.msg import PoseStamped

    sim = ros_domain.start_node(["skillgraph-sim-bridge", "--ros-args", "-p", "task:=A", "-p", "seed:=0",
                                 "-p", "image_every:=0", "-p", "static_every:=0"],
                                env={faults.REPORT_DIR_ENV: str(tmp_path)})
    with ros_domain.context() as ros:
        node = ros.node("probe")
        poses: list = []
        node.create_subscription(PoseStamped, T.EE_POSE, poses.append, qos.qos_for(T.EE_POSE))
        pub = node.create_publisher(PoseStamped, T.POSE_TARGET, qos.qos_for(T.POSE_TARGET))
        ros.spin_until(lambda: poses and pub.get_subscription_count(), 30, "the sim's first state")
        first = poses[-1]
        assert convert.ns_from_stamp(first.header.stamp) == 0
        pos, quat = convert.msg_to_pose(first)
        # Three bad targets for the current step (stamp 0): none may take it.
        pub.publish(_raw_pose(0, [np.nan, 0, 0], quat))
        pub.publish(_raw_pose(0, pos, [0, 0, 0, 0]))
        pub.publish(_raw_pose(0, pos, quat, frame="world_upside_down"))
        ros.spin_for(1.0)
        assert all(convert.ns_from_stamp(m.header.stamp) == 0 for m in poses), "a bad target took the step"
        # The good target for the same step still takes it ...
        pub.publish(convert.pose_to_msg(pos, quat, 0))
        ros.spin_until(lambda: any(convert.ns_from_stamp(m.header.stamp) == STEP_NS for m in poses), 10,
                       "the step taken by the good target")
        # ... a second answer to that step is a duplicate, and a second publisher a foreign one.
        pub.publish(convert.pose_to_msg(pos, quat, 0))
        intruder = ros.node("intruder")
        pub2 = intruder.create_publisher(PoseStamped, T.POSE_TARGET, qos.qos_for(T.POSE_TARGET))
        ros.spin_until(lambda: pub2.get_subscription_count(), 10, "the sim to see the intruder")
        ros.spin_for(1.0)  # a few graph checks of the sim
    assert sim.stop() == 0
    counters = _report(tmp_path, "sim_bridge")
    assert counters["steps"] == 1, counters
    assert counters["malformed_targets"] == 3, counters
    assert counters["duplicate_targets"] == 1, counters
    assert counters["foreign_publishers"] == 1, counters
    log = sim.output()
    assert "world_upside_down" in log and "foreign publisher on /skill/pose_target: node /intruder" in log


@pytest.mark.slow
@pytest.mark.parametrize("entry", ["never", "auto"])  # auto: the start is outside the box, the entry move runs
def test_the_executor_keeps_the_good_delta_whatever_else_comes_for_the_step(ros_domain, tmp_path, entry):
    from geometry_msgs.msg import PoseStamped
    from skillgraph_interfaces.msg import ParamDelta, SequencerProgress

    from sim_bridge.tabletop.skills import ENTRY
    from skillgraph.sacngmm.macro_step import MacroStepRefiner
    from skillgraph.skills.entry import SkillMotion
    from skillgraph.skills.skill_file import load_skills

    skills = load_skills(SKILLS_DIR)
    ex = ros_domain.start_node(["skillgraph-skill-executor", "--ros-args", "-p", f"skills_dir:={SKILLS_DIR}",
                                "-p", f"entry:={entry}", "-p", "lockstep:=true", "-p", "sync_refiner:=true"],
                                env={faults.REPORT_DIR_ENV: str(tmp_path)})
    size = skills["C"].n_components * 10
    good = np.zeros(size)
    good[0] = 0.01  # a small, in-bounds shift of the first mean: visible in the target
    with ros_domain.context() as ros:
        node = ros.node("probe")
        pub_pose = node.create_publisher(PoseStamped, T.EE_POSE, qos.qos_for(T.EE_POSE))
        pub_prog = node.create_publisher(SequencerProgress, T.SEQUENCER_PROGRESS, qos.qos_for(T.SEQUENCER_PROGRESS))
        pub_delta = node.create_publisher(ParamDelta, T.PARAM_DELTA, qos.qos_for(T.PARAM_DELTA))
        targets: list = []
        node.create_subscription(PoseStamped, T.POSE_TARGET, targets.append, qos.qos_for(T.POSE_TARGET))
        ros.spin_until(lambda: pub_pose.get_subscription_count() and pub_prog.get_subscription_count()
                       and pub_delta.get_subscription_count() and node.count_publishers(T.POSE_TARGET), 30,
                       "the executor")
        t = 5 * STEP_NS
        pub_prog.publish(skill_msgs.progress_to_msg(skill_msgs.Progress(t, "C", 0, 0, "running"), "C"))
        pub_delta.publish(skill_msgs.delta_to_msg("C", np.full(size, np.nan), t))  # first, and malformed
        pub_delta.publish(skill_msgs.delta_to_msg("C", good, t))
        pub_delta.publish(skill_msgs.delta_to_msg("C", -good, t))  # a second one for the same step
        ros.spin_for(1.0)  # all three taken before the state comes
        pos = skills["C"].goal + np.array([-0.05, -0.1, 0.1])
        pub_pose.publish(_raw_pose(t, pos + 0.05, [1.0, 0, 0, 0], frame="world"))  # first, in a foreign frame
        pub_pose.publish(convert.pose_to_msg(pos, [1.0, 0, 0, 0], t))
        ros.spin_until(lambda: targets, 10, "the target of the step")
        # A flood of NaN deltas for the step just executed, and a good-looking stale one.
        for _ in range(2000):
            pub_delta.publish(skill_msgs.delta_to_msg("C", np.full(size, np.nan), t))
        pub_delta.publish(skill_msgs.delta_to_msg("C", good, t))
        ros.spin_for(2.0)
    assert ex.stop() == 0
    got = convert.msg_to_pose(targets[0])
    motion = SkillMotion(pos, np.array([1.0, 0, 0, 0]), ENTRY, entry)
    assert motion.entering == (entry == "auto")
    expected = motion.step(pos, MacroStepRefiner(skills=skills).apply("C", good))
    np.testing.assert_allclose(got[0], expected[0], atol=1e-12)
    np.testing.assert_allclose(got[1], expected[1], atol=1e-12)  # entering: turned toward the refined skill
    counters = _report(tmp_path, "skill_executor")
    assert counters["malformed_inputs"] == 1, counters  # the foreign-frame pose
    assert counters["entry_steps"] == (entry == "auto"), counters
    assert counters["deltas_applied"] == 1, counters
    assert counters["duplicate_deltas"] == 1, counters
    assert counters["stale_deltas"] == 1, counters
    # Every NaN delta counted (the flood may lose some in the keep-last queue, never to a count of 0).
    assert 1 + 100 <= counters["deltas_rejected"] <= 1 + 2000, counters
    log_lines = [ln for ln in ex.output().splitlines() if "malformed delta" in ln or "'malformed delta'" in ln]
    assert len(log_lines) <= 8, f"{len(log_lines)} log lines for one flood"


_REFINER_ZERO = ["skillgraph-skill-refiner", "--ros-args", "-p", "policy:=zero", "-p", f"skills_dir:={SKILLS_DIR}",
                 "-p", "use_image:=false"]


def _refiner_inputs(node):
    """The probe's publishers of what a refiner decides from: (/ee_pose, /sequencer/progress)."""
    from geometry_msgs.msg import PoseStamped
    from skillgraph_interfaces.msg import SequencerProgress

    return (node.create_publisher(PoseStamped, T.EE_POSE, qos.qos_for(T.EE_POSE)),
            node.create_publisher(SequencerProgress, T.SEQUENCER_PROGRESS, qos.qos_for(T.SEQUENCER_PROGRESS)))


@pytest.mark.slow
def test_the_refiner_holds_its_first_delta_until_the_executor_is_matched(ros_domain, tmp_path):
    # A delta published before the executor's subscription matched was lost (volatile), and a
    # lockstep executor waited 10 s for it. It is held -- but a stranger's subscription that
    # never matches (transient local against a volatile publisher) cannot stall it for good.
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from skillgraph_interfaces.msg import ParamDelta

    ref = ros_domain.start_node(_REFINER_ZERO, env={faults.REPORT_DIR_ENV: str(tmp_path)})
    with ros_domain.context() as ros:
        node = ros.node("probe")
        pub_pose, pub_prog = _refiner_inputs(node)
        ros.spin_until(lambda: pub_pose.get_subscription_count() and pub_prog.get_subscription_count(), 30,
                       "the refiner")
        pos, quat = np.array([0.4, 0.0, 0.3]), np.array([1.0, 0, 0, 0])
        pub_pose.publish(convert.pose_to_msg(pos, quat, 0))
        pub_prog.publish(skill_msgs.progress_to_msg(skill_msgs.Progress(0, "C", 0, 0, "running"), "C"))
        ros.spin_for(1.0)  # the decision is due, and nobody listens for deltas yet
        deltas: list = []
        node.create_subscription(ParamDelta, T.PARAM_DELTA, deltas.append, qos.qos_for(T.PARAM_DELTA))
        ros.spin_until(lambda: deltas, 10, "the held first delta")
        # Second run of the refiner's wait: a subscription that can never match.
        stranger = ros.node("stranger")
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        stranger.create_subscription(ParamDelta, T.PARAM_DELTA, lambda m: None, latched)
    assert ref.stop() == 0
    assert [skill_msgs.msg_to_delta(m).stamp_ns for m in deltas] == [0]
    ref2 = ros_domain.start_node(_REFINER_ZERO, name="refiner2")
    with ros_domain.context() as ros:
        node = ros.node("probe2")
        stranger = ros.node("stranger2")
        stranger.create_subscription(ParamDelta, T.PARAM_DELTA, lambda m: None, latched)
        pub_pose, pub_prog = _refiner_inputs(node)
        deltas2: list = []
        node.create_subscription(ParamDelta, T.PARAM_DELTA, deltas2.append, qos.qos_for(T.PARAM_DELTA))
        ros.spin_until(lambda: pub_pose.get_subscription_count() and pub_prog.get_subscription_count()
                       and node.count_publishers(T.PARAM_DELTA), 30, "the second refiner")
        pub_pose.publish(convert.pose_to_msg(pos, quat, 0))
        pub_prog.publish(skill_msgs.progress_to_msg(skill_msgs.Progress(0, "C", 0, 0, "running"), "C"))
        ros.spin_until(lambda: deltas2, 15, "a decision despite the never-matching subscription")
    assert ref2.stop() == 0
    # Its QoS can never match (transient local against volatile): left out of the wait at once,
    # not waited on for the 5 s fallback.
    assert "deciding anyway" not in ref2.output()


@pytest.mark.slow
def test_a_future_stamped_pose_does_not_stall_the_refiner_and_a_lost_one_is_skipped(ros_domain, tmp_path):
    from skillgraph_interfaces.msg import ParamDelta

    ref = ros_domain.start_node(_REFINER_ZERO, env={faults.REPORT_DIR_ENV: str(tmp_path)})
    with ros_domain.context() as ros:
        node = ros.node("probe")
        pub_pose, pub_prog = _refiner_inputs(node)
        deltas: list = []
        node.create_subscription(ParamDelta, T.PARAM_DELTA, deltas.append, qos.qos_for(T.PARAM_DELTA))
        ros.spin_until(lambda: pub_pose.get_subscription_count() and pub_prog.get_subscription_count()
                       and node.count_publishers(T.PARAM_DELTA), 30, "the refiner")
        pos, quat = np.array([0.4, 0.0, 0.3]), np.array([1.0, 0, 0, 0])

        def step(k: int, with_pose: bool = True) -> None:
            t = k * STEP_NS
            if with_pose:
                pub_pose.publish(convert.pose_to_msg(pos, quat, t))
            pub_prog.publish(skill_msgs.progress_to_msg(skill_msgs.Progress(t, "C", 0, k, "running"), "C"))
            ros.spin_for(0.01)

        pub_pose.publish(_raw_pose(0, pos, quat, frame="world"))  # first for step 0, but in a foreign frame
        step(0)
        ros.spin_until(lambda: len(deltas) == 1, 10, "the first decision")
        pub_pose.publish(convert.pose_to_msg(pos, quat, 1000 * 10**9))  # a stranger's pose, +1000 s
        for k in range(1, 48):
            step(k)
        ros.spin_until(lambda: len(deltas) == 3, 10, "decisions at steps 16 and 32 despite the +1000 s pose")
        step(48, with_pose=False)  # the decision's observation never comes ...
        for k in range(49, 65):
            step(k)  # ... and newer ones do: step 48 is skipped, step 64 decided
        ros.spin_until(lambda: len(deltas) == 4, 10, "the decision at step 64")
    assert ref.stop() == 0
    stamps = [skill_msgs.msg_to_delta(m).stamp_ns for m in deltas]
    assert stamps == [0, 16 * STEP_NS, 32 * STEP_NS, 64 * STEP_NS]
    counters = _report(tmp_path, "skill_refiner")
    assert counters["malformed_inputs"] == 1, counters
    assert counters["future_stamps"] == 1, counters
    assert counters["decisions_skipped"] == 1, counters


@pytest.mark.slow
def test_the_sequencer_judges_the_good_scene_whatever_else_comes_for_the_step(ros_domain, tmp_path):
    # A scene state lacking joints, one with NaN, and one stamped 1000 s ahead are counted
    # and never kept: the good state that follows for the same step is the one judged. The
    # same for the EE pose the judge follows the entry move on: NaN, foreign-frame and
    # far-future poses are counted and never displace the good one.
    from geometry_msgs.msg import PoseStamped
    from sensor_msgs.msg import JointState
    from skillgraph_interfaces.msg import SequencerProgress

    from msgs_py import cdr
    from sim_bridge.tabletop.layout import SCENE_JOINTS

    seq = ros_domain.start_node(
        ["skillgraph-sequencer", "--ros-args", "-p", "task:=A", "-p", "expected_subscribers:=1"],
        env={faults.REPORT_DIR_ENV: str(tmp_path)})
    good = np.zeros(len(SCENE_JOINTS))
    with ros_domain.context() as ros:
        node = ros.node("probe")
        pub_j = node.create_publisher(JointState, T.SCENE_JOINTS, qos.qos_for(T.SCENE_JOINTS))
        pub_l = node.create_publisher(JointState, T.SCENE_LIGHTS, qos.qos_for(T.SCENE_LIGHTS))
        pub_p = node.create_publisher(PoseStamped, T.EE_POSE, qos.qos_for(T.EE_POSE))
        progress: list = []
        node.create_subscription(SequencerProgress, T.SEQUENCER_PROGRESS, progress.append,
                                 qos.qos_for(T.SEQUENCER_PROGRESS))
        ros.spin_until(lambda: pub_j.get_subscription_count() and pub_l.get_subscription_count()
                       and pub_p.get_subscription_count() and node.count_publishers(T.SEQUENCER_PROGRESS), 30,
                       "the sequencer")

        def lights(t: int) -> None:
            pub_l.publish(cdr.joint_state_cdr(T.LIGHT_NAMES, [0.0, 0.0], stamp_ns=t))

        for step in range(3):
            t = step * STEP_NS
            pub_j.publish(cdr.joint_state_cdr(SCENE_JOINTS[:-1], good[:-1], stamp_ns=t))  # a joint short
            marked = cdr.joint_state_cdr(SCENE_JOINTS, np.full(len(SCENE_JOINTS), 0.123456789), stamp_ns=t)
            pub_j.publish(marked.replace(np.float64(0.123456789).tobytes(), np.float64(np.nan).tobytes()))  # NaN
            pub_j.publish(cdr.joint_state_cdr(SCENE_JOINTS, good, stamp_ns=t + 1000 * 10**9))  # far ahead
            pub_j.publish(cdr.joint_state_cdr(SCENE_JOINTS, good, stamp_ns=t))
            lights(t)
            bad = cdr.pose_cdr([0.123456789, 0.0, 0.2], [1.0, 0.0, 0.0, 0.0], t, "panda_link0")
            pub_p.publish(bad.replace(np.float64(0.123456789).tobytes(), np.float64(np.nan).tobytes()))
            # Inside the SSP box (no entry move, were it the one judged), in a foreign frame and +1000 s ahead:
            inside = [0.34, 0.0, 0.24]
            pub_p.publish(cdr.pose_cdr(inside, [1.0, 0.0, 0.0, 0.0], t, "world"))
            pub_p.publish(cdr.pose_cdr(inside, [1.0, 0.0, 0.0, 0.0], t + 1000 * 10**9, "panda_link0"))
            # Hooked at the drawer handle, outside the SSP box: A makes its entry move first.
            pub_p.publish(cdr.pose_cdr([0.29, -0.33, 0.07], [1.0, 0.0, 0.0, 0.0], t, "panda_link0"))
            ros.spin_until(lambda step=step: len(progress) > step, 10, f"the progress of step {step}")
    assert seq.stop() == 0
    judged = [skill_msgs.msg_to_progress(m) for m in progress]
    assert [p.stamp_ns for p in judged] == [0, STEP_NS, 2 * STEP_NS], judged
    assert all(p.entering for p in judged), judged
    counters = _report(tmp_path, "sequencer")
    assert counters["malformed_inputs"] == 12, counters
    assert counters["future_stamps"] == 6, counters
    assert counters["steps"] == 3, counters


# ------------------------------------------------------------------ the launcher

_INTRUDER = """
import sys, time, rclpy
from geometry_msgs.msg import PoseStamped
rclpy.init()
node = rclpy.create_node("intruder")
pub = node.create_publisher(PoseStamped, "/skill/pose_target", 10)
msg = PoseStamped()
msg.header.frame_id = "world_upside_down"
msg.pose.orientation.w = 1.0
print("publishing", flush=True)
while rclpy.ok():
    pub.publish(msg)
    rclpy.spin_once(node, timeout_sec=0.02)
"""


@pytest.mark.slow
def test_a_foreign_publisher_makes_the_launcher_exit_untrusted(tmp_path, capsys):
    from ros_nodes.launch import launcher
    from ros_nodes.runtime.domains import domain_env

    with reserve_domain_id() as domain:
        intruder = subprocess.Popen([sys.executable, "-c", _INTRUDER], env=domain_env(domain),
                                    stdout=subprocess.PIPE, stderr=subprocess.STDOUT, start_new_session=True)
        try:
            assert intruder.stdout.readline().strip() == b"publishing"
            # Free mode (30 steps a second, not as fast as the machine can): the run lasts seconds on any host,
            # long enough for the intruder -- started first, but starved of CPU on a busy machine -- to be
            # discovered; a lockstep "D" took ~0.2 s on a fast host and ended before that (CI, 2026-12-17).
            rc = launcher.main(["run", "--task", "DA", "--seed", "0", "--policy", "n-gmm", "--no-images",
                                "--mode", "free", "--domain-id", str(domain), "--out", str(tmp_path),
                                "--timeout", "120"])
        finally:
            os.killpg(intruder.pid, signal.SIGKILL)
            intruder.wait(timeout=10)
    out = capsys.readouterr()
    assert rc == launcher.EXIT_UNTRUSTED, out
    assert "NOT TRUSTED: sim_bridge: foreign_publishers=1" in out.out
    assert "malformed_targets" in out.out  # its wrong-frame targets were counted, none was used
    (run_dir,) = tmp_path.iterdir()
    saved = json.loads((run_dir / "faults.json").read_text())
    assert saved["per_node"]["sim_bridge"]["foreign_publishers"] == 1


_FLOODER = """
import sys, time, rclpy
import numpy as np
from rclpy.serialization import serialize_message
from skillgraph_interfaces.msg import ParamDelta
from msgs_py import qos, skill_msgs
rate = float(sys.argv[1])
rclpy.init()
node = rclpy.create_node("flooder")
pub = node.create_publisher(ParamDelta, "/skill/param_delta", qos.qos_for("/skill/param_delta"))
data = serialize_message(skill_msgs.delta_to_msg("D", np.zeros(70), 0))  # 7 components: wrong length
print("publishing", flush=True)
n, t0, burst = 0, time.monotonic(), max(1, int(rate / 100))
while rclpy.ok():
    for _ in range(burst):
        pub.publish(data)
    n += burst
    time.sleep(max(0.0, n / rate - (time.monotonic() - t0)))
"""


@pytest.mark.slow
def test_a_flood_of_bad_deltas_never_pushes_the_refiners_out_of_the_queue(tmp_path, capsys):
    # 6K msg/s, the rate that lost 5 of 12 real deltas in the keep-last-10 queue.
    from ros_nodes.launch import launcher
    from ros_nodes.runtime.domains import domain_env

    with reserve_domain_id() as domain:
        flooder = subprocess.Popen([sys.executable, "-c", _FLOODER, "6000"], env=domain_env(domain), cwd=REPO,
                                   stdout=subprocess.PIPE, stderr=subprocess.STDOUT, start_new_session=True)
        try:
            assert flooder.stdout.readline().strip() == b"publishing"
            rc = launcher.main(["run", "--task", "D", "--seed", "0", "--policy", "sac-n-gmm",
                                "--domain-id", str(domain), "--out", str(tmp_path), "--timeout", "180"])
        finally:
            os.killpg(flooder.pid, signal.SIGKILL)
            flooder.wait(timeout=10)
    out = capsys.readouterr()
    assert rc == launcher.EXIT_UNTRUSTED, out  # a stranger published: never a trusted run
    (run_dir,) = tmp_path.iterdir()
    per_node = json.loads((run_dir / "faults.json").read_text())["per_node"]
    ex, ref = per_node["skill_executor"], per_node["skill_refiner"]
    assert ex["deltas_rejected"] > 1000, ex  # the flood reached the executor ...
    assert ex["deltas_applied"] == ref["deltas"] >= 2, (ex, ref)  # ... and every real delta was applied
    assert ex["wait_timeouts"] == 0 and per_node["sim_bridge"]["timeouts"] == 0, per_node


@pytest.mark.slow
def test_a_recorder_started_by_hand_gets_every_message_of_the_run(tmp_path):
    # A separately started recorder missed 3 of 13 topics, or got nothing (another domain):
    # with --wait-for-recorder the graph waits for it, and the run says how to start it.
    from ros_nodes.launch import launcher
    from ros_nodes.runtime.domains import domain_env
    from skillgraph.bags.rosbag import read_bag

    bag = tmp_path / "bag"
    recorder: list[subprocess.Popen] = []

    def log(line: str) -> None:
        if "skillgraph-record" in line:
            command = line.splitlines()[-1].split()
            env = dict(domain_env(0), **dict(kv.split("=", 1) for kv in command[:2]))
            assert command[2] == "skillgraph-record"
            recorder.append(subprocess.Popen([str(Path(sys.executable).parent / "skillgraph-record"),
                                              "--ros-args", "-p", f"output:={bag}"], env=env,
                                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                             start_new_session=True))

    try:
        res = launcher.run_task("D", seed=0, policy="n-gmm", images=False, out=tmp_path / "runs",
                                external_recorder=True, timeout_s=120, log=log)
    finally:
        for p in recorder:
            p.send_signal(signal.SIGINT)
            p.wait(timeout=30)
    assert recorder and recorder[0].returncode == 0
    assert res.result is not None and res.faults.trusted, res.faults.untrusted
    published: dict[str, int] = {}
    for node in ("sim_bridge", "skill_executor"):
        line = next(ln for ln in (res.run_dir / "logs" / f"{node}.log").read_text().splitlines() if "published {" in ln)
        published.update(json.loads(line.split("published ", 1)[1]))
    counts = {topic: len(msgs) for topic, msgs in read_bag(bag).items()}
    for topic, n in published.items():
        assert counts.get(topic) == n, (topic, counts.get(topic), n)




@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM])
def test_no_node_outlives_the_launcher_whatever_signal_it_gets(tmp_path, sig):
    out = tmp_path / "runs"
    # The launcher reserves its own domain (a test-held one would be refused as in use).
    launcher_proc = subprocess.Popen(
        [sys.executable, "-m", "ros_nodes.launch.launcher", "run", "--task", "ABCDA'B'C'", "--mode", "free",
         "--policy", "n-gmm", "--no-images", "--out", str(out)],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    nodes: list[int] = []
    try:
        wait_for(lambda: any("start" in p.read_text() for p in out.glob("*/logs/sequencer.log")), 60,
                 "the task to start")
        nodes = child_pids(launcher_proc.pid)
        assert len(nodes) >= 3, nodes
        launcher_proc.send_signal(sig)
        code = launcher_proc.wait(timeout=30)
        wait_for(lambda: not any(alive(p) for p in nodes), 15, "every node to exit after the launcher")
    finally:
        if launcher_proc.poll() is None:
            launcher_proc.kill()
        for pid in nodes:
            if alive(pid):
                os.kill(pid, signal.SIGKILL)
    assert code == (-9 if sig == signal.SIGKILL else 130)


def test_bad_domain_ids_and_unusable_run_folders_are_one_clear_line(tmp_path, capsys):
    from ros_nodes.launch import launcher

    assert launcher.main(["run", "--domain-id", "500", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err == "skillgraph run: error: --domain-id 500: a ROS domain id is 0-232", err
    for bad in ("-3", " 5", "+5", "5_0", "٥"):  # int() takes all but the first; ROS_DOMAIN_ID takes digits
        with pytest.raises(SystemExit) as exit_:
            launcher.main(["run", "--domain-id", bad, "--out", str(tmp_path)])
        assert exit_.value.code == 2
        err = capsys.readouterr().err.strip().splitlines()[-1]
        assert err.endswith(f"argument --domain-id: {bad!r} is not a ROS domain id: digits only, 0-232"), err
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    assert launcher.main(["run", "--out", str(blocker / "runs")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"skillgraph run: error: cannot create a run folder in {blocker / 'runs'}") and \
        "\n" not in err, err
    # A trained agent decides from the gripper image: without images every decision would be
    # "repaired" to zero, so the contradiction is refused before anything starts.
    assert launcher.main(["run", "--policy", "sac-n-gmm", "--no-images", "--out", str(tmp_path / "runs2")]) == 2
    err = capsys.readouterr().err.strip()
    assert "--no-images" in err and "gripper image" in err and "\n" not in err, err
    assert not (tmp_path / "runs2").exists()


def test_two_runs_started_in_the_same_second_get_their_own_folders(tmp_path):
    from ros_nodes.launch.launcher import _new_run_dir

    a, b = _new_run_dir(tmp_path, "ABCD_seed0"), _new_run_dir(tmp_path, "ABCD_seed0")
    assert a != b and a.is_dir() and b.is_dir()
    if a.name[:15] == b.name[:15]:  # the same second
        assert b.name == a.name + "_2"


# ------------------------------------------------------------------ files and names that are input

def test_a_type_name_from_a_bag_or_dds_never_imports_a_module(tmp_path, monkeypatch):
    """A bag naming the type ``evilmod/msg/X``, with an ``evilmod`` package on sys.path (next to the
    bag, the working directory of a ``python -m`` node): refused before any import."""
    marker = tmp_path / "imported"
    pkg = tmp_path / "evilmod"
    pkg.mkdir()
    (pkg / "__init__.py").write_text(f"open({str(marker)!r}, 'w').write('ran')\n")
    (pkg / "msg.py").write_text("class X: pass\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    for bad in ("evilmod/msg/X", "std_msgs/msg/__class__", "os/msg/path"):
        with pytest.raises(ValueError, match="refused, nothing imported"):
            T.msg_class(bad)
    assert not marker.exists(), "the module named by the type was imported"
    assert T.msg_class("std_msgs/msg/String").__name__ == "String"


def test_the_launcher_starts_nodes_without_the_working_directory_on_sys_path(tmp_path):
    from ros_nodes.launch.launcher import Graph

    g = Graph({"sequencer": {"task": "A"}}, tmp_path, 0)
    argv = g.procs["sequencer"].argv
    assert argv[1:4] == ["-P", "-m", "ros_nodes.sequencer_node"], argv


def test_a_domain_id_held_by_another_run_is_refused(tmp_path, capsys):
    from ros_nodes.launch import launcher

    holder_src = ("import sys, time\nfrom ros_nodes.runtime.domains import try_reserve, DOMAIN_IDS\n"
                  "for d in reversed(DOMAIN_IDS):\n    r = try_reserve(d)\n    if r: break\n"
                  "print(d, flush=True)\ntime.sleep(60)\n")
    holder = subprocess.Popen([sys.executable, "-c", holder_src], stdout=subprocess.PIPE)
    try:
        domain = int(holder.stdout.readline())
        rc = launcher.main(["run", "--task", "A", "--policy", "n-gmm", "--domain-id", str(domain),
                            "--out", str(tmp_path)])
    finally:
        holder.kill()
        holder.wait(timeout=10)
    assert rc == 2
    assert f"ROS domain {domain} is in use by another skillgraph run" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())  # no empty run folder left behind


# ------------------------------------------------------------------ ROS 2 conventions

@pytest.mark.slow
def test_ros2_param_set_of_a_parameter_read_once_is_refused(ros_domain):
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import GetParameters, SetParameters

    sim = ros_domain.start_node(["skillgraph-sim-bridge", "--ros-args", "-p", "mode:=free", "-p", "image_every:=0",
                                 "-p", "static_every:=0", "-p", "real_time_factor:=1.0"])
    with ros_domain.context() as ros:
        node = ros.node("probe")
        setter = node.create_client(SetParameters, "/sim_bridge/set_parameters")
        getter = node.create_client(GetParameters, "/sim_bridge/get_parameters")
        ros.spin_until(lambda: setter.service_is_ready() and getter.service_is_ready(), 30, "the sim's services")
        value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=5.0)
        future = setter.call_async(SetParameters.Request(parameters=[Parameter(name="real_time_factor",
                                                                                value=value)]))
        ros.spin_until(future.done, 10, "the set_parameters answer")
        (result,) = future.result().results
        assert not result.successful and "read-only" in result.reason, result
        future = getter.call_async(GetParameters.Request(names=["real_time_factor"]))
        ros.spin_until(future.done, 10, "the get_parameters answer")
        assert future.result().values[0].double_value == 1.0
    assert sim.stop() == 0


@pytest.mark.slow
def test_the_sim_waits_for_the_named_nodes_not_for_any_subscriber(ros_domain):
    from geometry_msgs.msg import PoseStamped

    sim = ros_domain.start_node(["skillgraph-sim-bridge", "--ros-args", "-p", "image_every:=0", "-p",
                                 "static_every:=0", "-p", "wait_for_subscribers:=1",
                                 "-p", "wait_for_nodes:=['skill_executor']"])
    with ros_domain.context() as ros:
        viewer = ros.node("viewer")  # a passive viewer, there before the graph starts
        seen: list = []
        viewer.create_subscription(PoseStamped, T.EE_POSE, seen.append, qos.qos_for(T.EE_POSE))
        ros.spin_until(lambda: viewer.count_publishers(T.EE_POSE), 30, "the sim on the graph")
        ros.spin_for(2.0)
        assert not seen, "the sim started for a viewer"
        executor = ros.node("skill_executor")
        executor.create_subscription(PoseStamped, T.EE_POSE, lambda _m: None, qos.qos_for(T.EE_POSE))
        ros.spin_until(lambda: seen, 15, "the first state once the named node listens")
    assert sim.stop() == 0


@pytest.mark.slow
def test_the_graph_runs_on_sim_time_and_the_bag_says_so(tmp_path, capsys):
    from ros_nodes.launch import launcher
    from skillgraph_cli import bag as bag_cli

    with reserve_domain_id() as domain:
        sim = launcher.run_task("D", 0, record=True, refiner="zero", out=tmp_path / "sim", domain_id=domain,
                                timeout_s=120, images=False, sim_time=True, log=lambda *_: None)
        wall = launcher.run_task("D", 0, out=tmp_path / "wall", domain_id=domain, timeout_s=120, images=False,
                                 log=lambda *_: None)
    assert sim.ok and wall.ok, (sim.faults.untrusted, sim.died, wall.faults.untrusted)
    assert sim.result["skills"] == wall.result["skills"]  # the same lockstep run, on either clock
    assert bag_cli.main(["info", str(sim.bag)]) == 0
    assert "(simulated time)" in capsys.readouterr().out
    # Log times are the sim's clock (receive times on it): most states are logged within a step of
    # their own stamp, none later than a few seconds of sim time -- wall times would be ~1.8e18 ns.
    from rosbags.highlevel import AnyReader

    with AnyReader([sim.bag]) as reader:
        conns = [c for c in reader.connections if c.topic == T.EE_POSE]
        lags = [log_ns - convert.ns_from_stamp(reader.deserialize(raw, c.msgtype).header.stamp)
                for c, log_ns, raw in reader.messages(connections=conns)]
    assert lags and sorted(abs(x) for x in lags)[len(lags) // 2] <= STEP_NS, sorted(lags)[len(lags) // 2]
    assert max(abs(x) for x in lags) < 5 * 10**9, (min(lags), max(lags))
