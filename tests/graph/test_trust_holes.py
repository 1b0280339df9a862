"""The trust holes of issue 26: each case a stranger on the domain tried, fed again, and what it
ends in now -- a refusal, or a counted fault and exit 3, never rc 0 with a changed result."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from contextlib import suppress
from pathlib import Path

import pytest

from ros_helpers import alive, child_pids, reserve_domain_id, ros_domain, wait_for  # noqa: F401 - ros_domain is a fixture

REPO = Path(__file__).resolve().parents[2]


def _start_intruder(code: str, domain: int, *args: str) -> subprocess.Popen:
    from ros_nodes.runtime.domains import domain_env

    proc = subprocess.Popen([sys.executable, "-c", code, *args], env=domain_env(domain), cwd=REPO,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, start_new_session=True)
    assert proc.stdout.readline().strip() == b"ready", proc.stdout.read()
    return proc


def _stop(proc: subprocess.Popen) -> str:
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(timeout=10)
    return proc.stdout.read().decode(errors="replace")


# ------------------------------------------------------------------ 1. a forged result

_RESULT_FORGER = """
import time, rclpy
from skillgraph_interfaces.msg import TaskResult
from msgs_py import qos
rclpy.init()
node = rclpy.create_node("viewer")
topic = "/sequencer/result"
real = []
node.create_subscription(TaskResult, topic, real.append, qos.qos_for(topic))
print("ready", flush=True)
while not real:
    rclpy.spin_once(node, timeout_sec=0.01)
print("forging", flush=True)
forged = real[0]
for r in forged.skills:
    r.success = True
forged.completed = len(forged.skills)
pub = node.create_publisher(TaskResult, topic, qos.qos_for(topic))
end = time.monotonic() + 3.0
while time.monotonic() < end:
    pub.publish(forged)
    rclpy.spin_once(node, timeout_sec=0.05)
print("forged", flush=True)
"""


@pytest.mark.slow
def test_a_forged_result_never_reads_as_the_runs(tmp_path, capsys):
    from ros_nodes.launch import launcher

    with reserve_domain_id() as domain:
        forger = _start_intruder(_RESULT_FORGER, domain)
        try:
            # Free mode (30 steps a second): the sequencer lives for seconds, long enough for DDS on a
            # busy machine to match it with the forger (a lockstep DCBA can end before that).
            # --entry never: the raw skills as fitted fail part of DCBA (with entry moves they do not).
            rc = launcher.main(["run", "--task", "DCBA", "--seed", "0", "--policy", "n-gmm", "--no-images",
                                "--mode", "free", "--entry", "never", "--domain-id", str(domain),
                                "--out", str(tmp_path), "--timeout", "180"])
        finally:
            forger_log = _stop(forger)
    assert "forging" in forger_log, f"the forger never saw the real result: {forger_log!r}"
    out = capsys.readouterr()
    (run_dir,) = tmp_path.iterdir()
    saved = json.loads((run_dir / "result.json").read_text())
    # The sequencer's own record of the run, from its log: what result.json must hold.
    log = (run_dir / "logs" / "sequencer.log").read_text()
    real_successes = log.count(" succeeded after ")
    assert saved["completed"] == real_successes < 4, (saved, log[-2000:])  # n-gmm fails part of DCBA
    assert f"task DCBA: {real_successes}/4 skills completed" in out.out, out.out
    assert rc == launcher.EXIT_UNTRUSTED, f"rc {rc}; forger: {forger_log!r}; stderr: {out.err[-800:]}"
    assert "on /sequencer/result" in out.err, out.err


# ------------------------------------------------------------------ 2. hit-and-run progress

SKILLS_DIR = REPO / "policies" / "skills"
STEP_NS = round(1e9 / 30)


@pytest.mark.slow
def test_a_hit_and_run_progress_publisher_is_caught_however_short_it_lives(ros_domain, tmp_path):
    # The test is the sim and the sequencer of one executor; a publisher of a second participant
    # sends progress for the coming steps, waits for the acks and is gone in milliseconds.
    import time

    from geometry_msgs.msg import PoseStamped
    from rclpy.duration import Duration
    from skillgraph_interfaces.msg import SequencerProgress

    from msgs_py import convert, qos, skill_msgs
    from msgs_py import topics as T
    from ros_nodes.runtime.context import RclpyContext
    from skillgraph.wire import faults

    ex = ros_domain.start_node(["skillgraph-skill-executor", "--ros-args", "-p", f"skills_dir:={SKILLS_DIR}",
                                "-p", "lockstep:=true"], env={faults.REPORT_DIR_ENV: str(tmp_path)})
    pose = ([0.45, 0.0, 0.45], [1.0, 0.0, 0.0, 0.0])

    def progress(step: int, active: str) -> SequencerProgress:
        return skill_msgs.progress_to_msg(skill_msgs.Progress(step * STEP_NS, active, 0 if active else -1, step,
                                                              "running"), "A")

    with ros_domain.context() as ros:
        node = ros.node("probe")
        pub_pose = node.create_publisher(PoseStamped, T.EE_POSE, qos.qos_for(T.EE_POSE))
        pub_prog = node.create_publisher(SequencerProgress, T.SEQUENCER_PROGRESS, qos.qos_for(T.SEQUENCER_PROGRESS))
        targets: list = []
        node.create_subscription(PoseStamped, T.POSE_TARGET, targets.append, qos.qos_for(T.POSE_TARGET))
        ros.spin_until(lambda: pub_pose.get_subscription_count() and pub_prog.get_subscription_count()
                       and node.count_publishers(T.POSE_TARGET), 30, "the executor")
        pub_prog.publish(progress(0, "A"))
        pub_pose.publish(convert.pose_to_msg(*pose, 0))
        ros.spin_until(lambda: targets, 10, "the first target")
        with RclpyContext(ros_domain.domain_id) as hit:
            intruder = hit.node("hit_and_run")
            pub = intruder.create_publisher(SequencerProgress, T.SEQUENCER_PROGRESS, qos.qos_for(T.SEQUENCER_PROGRESS))
            wait_for(lambda: pub.get_subscription_count(), 20, "the executor to match the intruder", 0.001)
            matched_at = time.monotonic()
            for step in range(1, 15):
                pub.publish(progress(step, ""))
            pub.wait_for_all_acked(Duration(seconds=1.0))
            time.sleep(0.03)  # long enough for the executor to take them, most of the time
            intruder.destroy_publisher(pub)
            lived_ms = 1000 * (time.monotonic() - matched_at)
        for step in range(1, 4):  # the sequencer's real progress for the same steps
            pub_prog.publish(progress(step, "A"))
            pub_pose.publish(convert.pose_to_msg(*pose, step * STEP_NS))
            ros.spin_until(lambda n=step: len(targets) > n, 10, f"the target of step {step}")
        ros.spin_for(0.5)
    assert ex.stop() == 0
    counters = json.loads((tmp_path / "skill_executor.json").read_text())["counters"]
    # Milliseconds on a quiet machine; on a loaded one the acks can take longer, and the count
    # must not depend on it.
    assert counters["foreign_publishers"] == 1, (counters, lived_ms)
    # Whether the executor took the forged progress before Fast DDS dropped it with its writer is
    # timing; each real progress of steps 1-3 that came second was counted.
    assert 0 <= counters["duplicate_progress"] <= 3, counters
    assert not faults.summarize({"skill_executor": {"exit_code": 0, "counters": counters}},
                                {"skill_executor": 0}).trusted


# ------------------------------------------------------------------ 3. forged transitions, forged /clock

_TRANSITION_AND_CLOCK = """
import time, rclpy
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from rosgraph_msgs.msg import Clock
from msgs_py import qos
rclpy.init()
node = rclpy.create_node(__import__("sys").argv[1])
pubs = {"/refiner/transition": node.create_publisher(DiagnosticStatus, "/refiner/transition",
                                                       qos.qos_for("/refiner/transition")),
        "/clock": node.create_publisher(Clock, "/clock", qos.qos_for("/clock"))}
print("ready", flush=True)
offset_s = int(__import__("sys").argv[2])
for i in range(40):
    pubs["/refiner/transition"].publish(DiagnosticStatus(name="refiner", values=[KeyValue(key="reward", value="10")]))
    c = Clock(); c.clock.sec = offset_s + i
    pubs["/clock"].publish(c)
    rclpy.spin_once(node, timeout_sec=0.05)
print("done", flush=True)
while rclpy.ok():
    rclpy.spin_once(node, timeout_sec=0.1)
"""


@pytest.mark.slow
def test_the_recorder_counts_a_second_publisher_and_trainers_refuse_its_bag(ros_domain, tmp_path):
    from rosbags.rosbag2 import Reader

    from skillgraph.bags.rosbag import bag_custom_data
    from skillgraph.bags.trust import PUBLISHERS_KEY, check_single_publishers
    from skillgraph.errors import BagError

    reports = tmp_path / "reports"
    reports.mkdir()
    bag = tmp_path / "bag"
    rec = ros_domain.start_node([sys.executable, "-m", "ros_nodes.recorder", "--ros-args", "-p", f"output:={bag}",
                                 "-p", "use_sim_time:=true", "-p", "discovery_period_s:=0.1"],
                                env={"SKILLGRAPH_REPORT_DIR": str(reports)})
    own = _start_intruder(_TRANSITION_AND_CLOCK, ros_domain.domain_id, "skill_refiner", "0")
    try:
        wait_for(lambda: b"done" in own.stdout.readline(), 60, "the graph's own messages")
        forger = _start_intruder(_TRANSITION_AND_CLOCK, ros_domain.domain_id, "forger", "3600")
        wait_for(lambda: b"done" in forger.stdout.readline(), 60, "the forged messages")
        _stop(forger)
    finally:
        _stop(own)
    assert rec.stop() == 0
    counters = json.loads((reports / "recorder.json").read_text())["counters"]
    assert counters["foreign_publishers"] == 2, counters  # one on each topic
    custom = bag_custom_data(bag)
    assert json.loads(custom[PUBLISHERS_KEY]) == {"/clock": 2, "/refiner/transition": 2}
    with pytest.raises(BagError, match="2 publishers on /refiner/transition"):
        check_single_publishers(bag, custom, ["/refiner/transition"])
    with Reader(bag) as reader:  # the bag itself is complete
        assert reader.message_count > 0


# ------------------------------------------------------------------ 4. SAC-Q: a stranger's actions

_ACTION_FORGER = """
import rclpy
from skillgraph_interfaces.msg import SacqAction, SacqObservation
from msgs_py import qos, sacq_msgs
from skillgraph.wire.intentions import INTENTIONS
rclpy.init()
node = rclpy.create_node("stranger")
pub = node.create_publisher(SacqAction, "/sacq/action", qos.qos_for("/sacq/action"))

def answer(msg):
    values, _ = sacq_msgs.parse_record(msg, "observation", None)
    pub.publish(sacq_msgs.action_to_msg(6, 1.0, 0, values["episode"], values["step"], values["stamp_ns"], INTENTIONS))
    if pub.get_subscription_count():
        print("answered", flush=True)

node.create_subscription(SacqObservation, "/sacq/observation", answer, qos.qos_for("/sacq/observation"))
print("ready", flush=True)
while rclpy.ok():
    rclpy.spin_once(node, timeout_sec=0.05)
"""


@pytest.mark.slow
def test_a_strangers_sacq_actions_make_the_run_untrusted_and_the_bag_unusable(tmp_path, capsys):
    from ros_nodes.launch import launcher
    from skillgraph.errors import BagError
    from skillgraph.sacq.bag import read_trajectories

    with reserve_domain_id() as domain:
        stranger = _start_intruder(_ACTION_FORGER, domain)
        try:
            # Three episodes: long enough for DDS on a loaded machine to match the stranger with the graph.
            rc = launcher.main(["run", "--scene", "stack", "--policy", "expert", "--episodes", "3", "--record",
                                "--domain-id", str(domain), "--out", str(tmp_path), "--timeout", "300"])
        finally:
            stranger_log = _stop(stranger)
    out = capsys.readouterr()
    assert "answered" in stranger_log, f"the stranger never got an observation: {stranger_log!r}"
    assert rc == launcher.EXIT_UNTRUSTED, out
    (run_dir,) = tmp_path.iterdir()
    per_node = json.loads((run_dir / "faults.json").read_text())["per_node"]
    # Whichever saw it first: the bridge (its publisher matched, or its actions came for a step
    # taken) or the recorder (a second publisher on /sacq/action).
    seen = (per_node["stack_bridge"]["foreign_publishers"] + per_node["stack_bridge"]["unexpected_actions"]
            + per_node["recorder"]["foreign_publishers"])
    assert seen >= 1, per_node
    with pytest.raises(BagError, match="publishers on /sacq/action|records for episode"):
        read_trajectories(run_dir / "bag")


# ------------------------------------------------------------------ 5. a viewer that can never match

_RELIABLE_CLOCK_VIEWER = """
import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
rclpy.init()
node = rclpy.create_node("viewer")
node.create_subscription(Clock, "/clock", lambda m: None, QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
print("ready", flush=True)
while rclpy.ok():
    rclpy.spin_once(node, timeout_sec=0.1)
"""


@pytest.mark.slow
def test_a_viewer_whose_qos_cannot_match_does_not_stall_the_start(tmp_path, capsys):
    from ros_nodes.launch import launcher

    with reserve_domain_id() as domain:
        viewer = _start_intruder(_RELIABLE_CLOCK_VIEWER, domain)
        try:
            rc = launcher.main(["run", "--task", "D", "--seed", "0", "--policy", "n-gmm", "--no-images",
                                "--domain-id", str(domain), "--out", str(tmp_path), "--timeout", "120"])
        finally:
            _stop(viewer)
    out = capsys.readouterr()
    assert rc == 0, out  # a passive viewer changes nothing: the run is trusted
    (run_dir,) = tmp_path.iterdir()
    sim_log = (run_dir / "logs" / "sim_bridge.log").read_text()
    # The sim saw the viewer (rclpy says so) and started anyway: the wait leaves it out.
    assert "topic 'clock', requesting incompatible QoS" in sim_log, sim_log[-2000:]


# ------------------------------------------------------------------ launcher: signals, disk, start-up

@pytest.mark.slow
def test_a_sigkilled_launcher_leaves_a_complete_bag(tmp_path):
    out = tmp_path / "runs"
    launcher_proc = subprocess.Popen(
        [sys.executable, "-m", "ros_nodes.launch.launcher", "run", "--task", "ABCDA'B'C'", "--mode", "free",
         "--policy", "n-gmm", "--no-images", "--record", "--out", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    nodes: list[int] = []
    try:
        wait_for(lambda: "graph connected" in launcher_proc.stdout.readline(), 90, "the graph to start")
        nodes = child_pids(launcher_proc.pid)
        launcher_proc.kill()
        launcher_proc.wait(timeout=30)
        # The kernel's SIGTERM (PR_SET_PDEATHSIG) and a second one, as a supervisor may send.
        for pid in nodes:
            _kill_quietly(pid, signal.SIGTERM)
        wait_for(lambda: not any(alive(p) for p in nodes), 30, "every node to exit after the launcher")
    finally:
        for pid in nodes:
            _kill_quietly(pid, signal.SIGKILL)
    (bag,) = out.glob("*/bag")
    assert (bag / "metadata.yaml").is_file(), list(bag.iterdir())


def _kill_quietly(pid: int, sig: int) -> None:
    with suppress(ProcessLookupError):
        os.kill(pid, sig)




@pytest.mark.slow
def test_graph_connected_is_said_only_once_the_task_runs(tmp_path):
    from ros_nodes.launch import launcher

    seen: list[str] = []

    def log(line: str) -> None:
        if line.startswith("graph connected"):
            (run_dir,) = tmp_path.iterdir()
            seen.append((run_dir / "logs" / "sequencer.log").read_text())

    res = launcher.run_task("D", seed=0, record=True, images=False, out=tmp_path, log=log)
    assert res.ok, res.faults.table()
    (sequencer_log,) = seen
    assert "start D" in sequencer_log, sequencer_log  # the first step was judged: every wait is over


def test_a_full_disk_leaves_no_partial_run_files_and_no_traceback(tmp_path, monkeypatch):
    import errno

    from ros_nodes.launch import launcher
    from skillgraph import atomic_write

    def no_space(fd: int, data: bytes) -> None:
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(atomic_write, "_write_all", no_space)
    res = launcher.RunResult("D", 0, tmp_path, result={"task": "D", "skills": [], "completed": 0})
    lines: list[str] = []
    launcher._save_run_files(res, lines.append)
    assert sorted(p.name for p in tmp_path.iterdir()) == []  # no 0-byte files, no *.tmpPID
    assert not res.faults.trusted
    assert any("No space left on device" in why and "faults.json" in why for why in res.faults.untrusted)
    assert lines and all("\n" not in line and "Traceback" not in line for line in lines), lines


def test_a_node_fault_report_on_a_full_disk_leaves_no_temporary_file(tmp_path, monkeypatch):
    import errno

    from skillgraph import atomic_write
    from skillgraph.wire import faults

    monkeypatch.setattr(atomic_write, "_write_all",
                        lambda fd, data: (_ for _ in ()).throw(OSError(errno.ENOSPC, "No space left on device")))
    with pytest.raises(OSError, match="cannot write .*executor.json: No space left"):
        faults.write_report("executor", {"steps": 3}, 0, tmp_path)
    assert list(tmp_path.iterdir()) == []


def test_a_second_sigterm_during_shutdown_does_not_kill_the_node():
    from ros_nodes.runtime.node_main import _StopFlag

    stop = _StopFlag()
    stop.install()
    try:
        os.kill(os.getpid(), signal.SIGTERM)
        os.kill(os.getpid(), signal.SIGTERM)  # would end this process with the default handler
        assert stop.signal_name == "SIGTERM" and stop.received == 2
    finally:
        stop.restore()
