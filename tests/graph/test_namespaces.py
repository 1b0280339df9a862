"""Two namespaced robots in one domain, each on its own sim's clock (``use_sim_time``).

Each sim bridge publishes ``/<ns>/clock``; rclpy's time source subscribes to the absolute
``/clock``, so ``ros_nodes.runtime.node_main.run_node`` remaps ``/clock:=/<ns>/clock`` for a
node started with ``-r __ns:=/<ns>``. Without it every log time of a namespaced node read 0.
Here two graphs (sim, executor, sequencer, recorder) run task D in one domain with
``use_sim_time:=true``: each result equals the in-process run of its seed, and each robot's
recorder logs its messages at its own sim's time (a bag's log time is the node's ROS time:
the stamp of the state it recorded, not 0 and not the wall clock).
"""

from __future__ import annotations

import json

import pytest
from rosbags.highlevel import AnyReader

from policies import SKILLS_DIR
from ros_helpers import ros_domain  # noqa: F401 - a fixture
from ros_nodes.runtime.node_main import namespaced_clock
from sim_bridge.tabletop.skill_rollout import run_task as run_task_in_process
from sim_bridge.tabletop.world import TabletopWorld
from skillgraph.skills.skill_file import load_skills

CONTROL_HZ = 30


def test_a_namespace_brings_its_clock_and_a_users_remap_wins() -> None:
    assert namespaced_clock(["n", "--ros-args", "-r", "__ns:=/robot1/"])[-3:] == ["--ros-args", "-r",
                                                                                   "/clock:=/robot1/clock"]
    user = ["n", "--ros-args", "-r", "__ns:=/r", "-r", "/clock:=/sim/clock"]
    assert namespaced_clock(user) == user
    assert namespaced_clock(["n", "--ros-args", "-p", "a:=1"]) == ["n", "--ros-args", "-p", "a:=1"]
    assert namespaced_clock(["n", "-r", "__ns:=/x"]) == ["n", "-r", "__ns:=/x"]  # not a ROS argument


@pytest.mark.slow
@pytest.mark.timeout(180)
def test_two_namespaced_robots_run_on_their_own_sim_time(ros_domain, tmp_path):
    seeds = {"robot1": 0, "robot2": 1}
    seqs = {}
    sim_time = ["-p", "use_sim_time:=true"]
    for ns, seed in seeds.items():
        remap = ["-r", f"__ns:=/{ns}"]
        ros_domain.start_node(["skillgraph-sim-bridge", "--ros-args", *remap, "-p", "task:=D", "-p", f"seed:={seed}",
                               "-p", "image_every:=0", "-p", "static_every:=0", "-p", "wait_for_subscribers:=1",
                               "-p", "wait_for_nodes:=['skill_executor']"], name=f"sim-{ns}")
        ros_domain.start_node(["skillgraph-skill-executor", "--ros-args", *remap, *sim_time,
                               "-p", f"skills_dir:={SKILLS_DIR}"], name=f"executor-{ns}")
        ros_domain.start_node(["skillgraph-record", "--ros-args", *remap, *sim_time, "-p",
                               f"output:={tmp_path / ns / 'bag'}", "-p", f"include:=['/{ns}/ee_pose']"],
                              name=f"rec-{ns}")
        seqs[ns] = ros_domain.start_node(
            ["skillgraph-sequencer", "--ros-args", *remap, *sim_time, "-p", "task:=D",
             "-p", "expected_nodes:=['skill_executor', 'recorder']", "-p", "expected_subscribers:=2",
             "-p", f"result_path:={tmp_path / ns}.json"], name=f"seq-{ns}")
    for proc in seqs.values():
        assert proc.wait(120) == 0, proc.output()[-2000:]
    world = TabletopWorld()
    try:
        skills = load_skills(SKILLS_DIR)
        for ns, seed in seeds.items():
            got = json.loads((tmp_path / f"{ns}.json").read_text())["skills"]
            run = run_task_in_process(world, "D", skills, seed)
            assert got == [{"skill": r.skill, "success": r.success, "steps": r.steps} for r in run.runs], ns
    finally:
        world.close()
    ros_domain.stop_all()  # the recorders finish their bags on SIGINT
    for ns in seeds:
        with AnyReader([tmp_path / ns / "bag"]) as reader:
            rows = [(t, reader.deserialize(r, c.msgtype).header.stamp) for c, t, r in reader.messages()]
        assert len(rows) > 30, ns
        lags = [t - (s.sec * 10**9 + s.nanosec) for t, s in rows]
        # Logged at the sim time of (about) the state itself: within a few steps, never 0 or wall time.
        assert all(abs(lag) <= 5 * 10**9 // CONTROL_HZ for lag in lags[5:]), (ns, min(lags), max(lags))
