"""``skillgraph serve`` driven by a plain rclpy client (``ros_nodes.commander.SkillCommander``).

One server for the module (``skillgraph serve --policy n-gmm``, in a ROS domain it reserves
itself and prints): an ``ExecuteTask`` goal runs with feedback on every judged step and ends
with the outcomes the sequencer published on ``/sequencer/result``; a cancel holds the end
effector from the step after the sequencer took it (targets equal the measured pose); a
second goal preempts the first (ABORTED, "preempted"); goals naming an unknown skill, another
policy or a seed below -1 are rejected. Every wait is bounded; the server runs in its own
session, is stopped with SIGTERM (exit 0) and none of its node processes outlives it.
"""

from __future__ import annotations

import os
import signal
from collections.abc import Iterator

import numpy as np
import pytest

from ros_helpers import alive, child_pids

pytestmark = [pytest.mark.slow, pytest.mark.timeout(240)]  # a graph of node processes

START_TIMEOUT_S = 90
STEP_NS = 33_333_333  # one control step at 30 Hz (the stamps are sim time)
STATUS_SUCCEEDED, STATUS_CANCELED, STATUS_ABORTED = 4, 5, 6  # action_msgs/GoalStatus


@pytest.fixture(scope="module")
def commander(tmp_path_factory) -> Iterator:
    from ros_nodes.commander import SkillCommander
    from ros_nodes.launch.serve import ServerProcess

    server = ServerProcess("--policy", "n-gmm", "--out", str(tmp_path_factory.mktemp("serve")))
    sc = None
    try:
        sc = SkillCommander(domain_id=server.domain(START_TIMEOUT_S))
        yield sc
    finally:
        if sc is not None:
            sc.close()
        nodes = child_pids(server.proc.pid)  # the graph's node processes
        code = server.stop()
        left = [p for p in nodes if alive(p)]
        for pid in left:
            os.kill(pid, signal.SIGKILL)
        assert code == 0, "\n".join(server.lines[-30:])
        assert len(nodes) >= 3 and not left, f"node processes {nodes}; left behind by the server: {left}"


def _watch(sc) -> dict[str, list]:
    """The client's own view of the graph: poses, targets, progress and results, as they arrive."""
    from geometry_msgs.msg import PoseStamped
    from skillgraph_interfaces.msg import SequencerProgress, TaskResult

    from msgs_py import qos
    from msgs_py import topics as T

    seen: dict[str, list] = {"pose": [], "target": [], "progress": [], "result": []}
    for key, typ, topic in (("pose", PoseStamped, T.EE_POSE), ("target", PoseStamped, T.POSE_TARGET),
                            ("progress", SequencerProgress, T.SEQUENCER_PROGRESS),
                            ("result", TaskResult, T.SEQUENCER_RESULT)):
        sc.node.create_subscription(typ, topic, seen[key].append, qos.qos_for(topic))
    return seen


def _ns(stamp) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def test_a_goal_runs_with_feedback_on_every_step_and_the_published_outcomes(commander):
    seen = _watch(commander)
    commander.spin(0.5)
    run = commander.send_task("ABCD", seed=3)
    result = commander.wait(run, 120)
    assert [o.skill for o in result.outcomes][:1] == ["A"] and result.message, result
    assert run.status == (STATUS_SUCCEEDED if result.completed == 4 else STATUS_ABORTED), (run.status, result)
    commander.spin(0.5)
    published = seen["result"][-1]
    assert published.task == "ABCD"
    assert [(s.skill, s.success, s.steps) for s in published.skills] == [
        (o.skill, o.success, o.steps) for o in result.outcomes]
    # Feedback on every judged step: within each skill the step counts 0, 1, 2, ... without a gap.
    for skill in {o.skill for o in result.outcomes}:
        steps = [f.step for f in run.feedback if f.skill == skill]
        assert steps == list(range(len(steps))), (skill, steps[:20])
    assert sum(1 for f in run.feedback if f.skill) == sum(o.steps for o in result.outcomes)
    assert {f.skill_count for f in run.feedback} == {4}


def test_cancel_holds_the_pose_from_the_next_step(commander):
    seen = _watch(commander)
    run = commander.send_task("CD", seed=2)
    commander.spin(1.5)
    assert run.feedback, "no feedback in 1.5 s of a running goal"
    assert commander.cancel(run)
    result = commander.wait(run, 30)
    assert run.status == STATUS_CANCELED and "canceled" in result.message, (run.status, result.message)
    commander.spin(1.0)
    stops = [_ns(p.header.stamp) for p in seen["progress"] if p.state == "done" and not p.ended_skill]
    assert stops, "the sequencer published no stop"
    stop = stops[-1]
    poses = {_ns(p.header.stamp): p.pose for p in seen["pose"]}
    after = [t for t in seen["target"] if _ns(t.header.stamp) > stop and _ns(t.header.stamp) in poses]
    assert len(after) > 10, "too few targets after the cancel to judge the hold"
    first = min(_ns(t.header.stamp) for t in after)
    assert first - stop <= STEP_NS, (first, stop)  # held from the very next step
    for t in after:
        p = poses[_ns(t.header.stamp)]
        got = np.array([t.pose.position.x, t.pose.position.y, t.pose.position.z])
        np.testing.assert_allclose(got, [p.position.x, p.position.y, p.position.z], atol=1e-9)


def test_a_second_goal_preempts_the_first(commander):
    first = commander.send_task("ABCD", seed=5)
    commander.spin(1.0)
    second = commander.send_task(skills=["B", "A"], seed=4)
    r1 = commander.wait(first, 30)
    assert first.status == STATUS_ABORTED and "preempted" in r1.message, (first.status, r1.message)
    r2 = commander.wait(second, 60)
    assert second.status in (STATUS_SUCCEEDED, STATUS_ABORTED) and r2.outcomes and r2.outcomes[0].skill == "B"


@pytest.mark.parametrize("goal", [dict(task="AZ"), dict(task="AB", policy="sac-q"), dict(task="AB", seed=-2),
                                  dict(task="")])
def test_bad_goals_are_rejected(commander, goal):
    from ros_nodes.commander import CommanderError

    with pytest.raises(CommanderError, match="rejected"):
        commander.send_task(**goal)
