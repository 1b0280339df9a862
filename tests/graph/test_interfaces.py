"""The interface packages built by msgs_py/interfaces/build.py, used from rclpy.

- ``skillgraph_interfaces/action/ExecuteTask`` between an rclpy ActionServer and an
  ActionClient in two processes of an isolated domain: a goal is accepted, streams feedback
  and returns outcomes; a second goal is cancelled while it runs (the server accepts the
  cancel, the result comes back CANCELED); a goal with no skills is rejected.
- ``ParamDelta``, ``TaskResult`` and ``tf2_msgs/TFMessage`` survive
  ``rclpy.serialization.serialize_message`` and back.

Needs the packages built into the running interpreter's venv (``make test`` builds them first:
``python msgs_py/interfaces/build.py --venv .venv --out build/interfaces``); a missing build
fails with that command, never skips. Every wait is bounded; both processes run in their own
session in the test's own domain (``ros_domain``) and are reaped (and the session checked
empty) whatever the outcome.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from ros_helpers import ros_domain  # noqa: F401 - a fixture

BUILD_HINT = "python msgs_py/interfaces/build.py --venv .venv --out build/interfaces (make interfaces)"
CLIENT_TIMEOUT_S = 90
SERVER_LIFETIME_S = 120  # the server exits by itself after this even if nobody stops it
STOP_TIMEOUT_S = 10

SERVER = textwrap.dedent(
    """
    import sys, threading, time
    import rclpy
    from rclpy.action import ActionServer, CancelResponse, GoalResponse
    from rclpy.callback_groups import ReentrantCallbackGroup
    from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
    from skillgraph_interfaces.action import ExecuteTask
    from skillgraph_interfaces.msg import SkillOutcome

    STEPS_PER_SKILL = int(sys.argv[1])
    STEP_S = float(sys.argv[2])

    def on_goal(goal):
        return GoalResponse.ACCEPT if goal.skills else GoalResponse.REJECT

    def on_cancel(goal_handle):
        return CancelResponse.ACCEPT

    def execute(goal_handle):
        goal = goal_handle.request
        outcomes, last = [], ""
        for i, skill in enumerate(goal.skills):
            for step in range(STEPS_PER_SKILL):
                if goal_handle.is_cancel_requested:
                    goal_handle.canceled()
                    return ExecuteTask.Result(outcomes=outcomes, completed=len(outcomes), message="canceled")
                goal_handle.publish_feedback(ExecuteTask.Feedback(
                    skill_index=i, skill_count=len(goal.skills), skill=skill, step=step, last_outcome=last))
                time.sleep(STEP_S)
            outcomes.append(SkillOutcome(skill=skill, success=True, steps=STEPS_PER_SKILL))
            last = "success"
        goal_handle.succeed()
        return ExecuteTask.Result(outcomes=outcomes, completed=len(outcomes), message="done")

    rclpy.init()
    node = rclpy.create_node("spike_execute_task_server")
    server = ActionServer(node, ExecuteTask, "execute_task", execute_callback=execute,
                          goal_callback=on_goal, cancel_callback=on_cancel,
                          callback_group=ReentrantCallbackGroup())
    executor = MultiThreadedExecutor(num_threads=4)
    executor.add_node(node)
    lifetime = threading.Timer(float(sys.argv[3]), rclpy.try_shutdown)
    lifetime.daemon = True
    lifetime.start()
    print("server ready", flush=True)
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        server.destroy()
        node.destroy_node()
        rclpy.try_shutdown()
    """
)

CLIENT = textwrap.dedent(
    """
    import json, sys, time
    import rclpy
    from action_msgs.msg import GoalStatus
    from rclpy.action import ActionClient
    from skillgraph_interfaces.action import ExecuteTask

    WAIT_S = 20.0
    rclpy.init()
    node = rclpy.create_node("spike_execute_task_client")
    client = ActionClient(node, ExecuteTask, "execute_task")
    report = {}

    def spin_until(future, what):
        rclpy.spin_until_future_complete(node, future, timeout_sec=WAIT_S)
        if not future.done():
            raise SystemExit(f"timed out after {WAIT_S} s waiting for {what}")
        return future.result()

    try:
        if not client.wait_for_server(timeout_sec=WAIT_S):
            raise SystemExit("no action server within %s s" % WAIT_S)

        # 1. a goal that runs to the end
        feedback = []
        goal = ExecuteTask.Goal(task="AB", skills=["open_drawer", "turn_on_lightbulb"], policy="gmm", seed=-1)
        handle = spin_until(client.send_goal_async(goal, feedback_callback=lambda m: feedback.append(m.feedback)),
                            "goal response")
        report["accepted"] = handle.accepted
        res = spin_until(handle.get_result_async(), "result")
        report["status"] = res.status
        report["succeeded"] = res.status == GoalStatus.STATUS_SUCCEEDED
        report["completed"] = res.result.completed
        report["outcomes"] = [[o.skill, o.success, o.steps] for o in res.result.outcomes]
        report["message"] = res.result.message
        report["feedback"] = [[f.skill_index, f.skill_count, f.skill, f.step, f.last_outcome] for f in feedback]

        # 2. a goal cancelled while it runs
        feedback2 = []
        long_goal = ExecuteTask.Goal(task="long", skills=["a", "b", "c", "d", "e", "f", "g", "h"], policy="gmm", seed=3)
        handle2 = spin_until(client.send_goal_async(long_goal, feedback_callback=lambda m: feedback2.append(m)),
                             "second goal response")
        report["accepted2"] = handle2.accepted
        deadline = time.monotonic() + WAIT_S
        while not feedback2 and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.1)
        report["feedback2_before_cancel"] = len(feedback2)
        cancel = spin_until(handle2.cancel_goal_async(), "cancel response")
        report["cancel_return_code"] = cancel.return_code
        report["goals_canceling"] = len(cancel.goals_canceling)
        res2 = spin_until(handle2.get_result_async(), "result of the cancelled goal")
        report["status2"] = res2.status
        report["canceled2"] = res2.status == GoalStatus.STATUS_CANCELED
        report["completed2"] = res2.result.completed

        # 3. a goal the server rejects
        handle3 = spin_until(client.send_goal_async(ExecuteTask.Goal(task="empty")), "third goal response")
        report["accepted3"] = handle3.accepted
    finally:
        client.destroy()
        node.destroy_node()
        rclpy.try_shutdown()
    print("REPORT " + json.dumps(report), flush=True)
    """
)


def _env(domain_id: int) -> dict[str, str]:
    env = dict(os.environ)
    env.pop("ROS_LOCALHOST_ONLY", None)
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["PYTHONUNBUFFERED"] = "1"
    return env


def test_the_interface_packages_are_built_into_this_venv() -> None:
    try:
        import skillgraph_interfaces.action  # noqa: F401
        import tf2_msgs.msg  # noqa: F401
    except ImportError as exc:
        pytest.fail(f"the interface packages are not built into this venv ({exc}): {BUILD_HINT}")


def _session_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _stop(proc: subprocess.Popen[str]) -> None:
    """SIGINT, then SIGKILL to the whole session; reap; wait until the session is empty."""
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGINT)
        with contextlib.suppress(subprocess.TimeoutExpired):
            proc.wait(timeout=STOP_TIMEOUT_S)
    if _session_alive(proc.pid):
        os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(timeout=STOP_TIMEOUT_S)
    deadline = time.monotonic() + STOP_TIMEOUT_S
    while _session_alive(proc.pid) and time.monotonic() < deadline:
        time.sleep(0.05)


@pytest.mark.slow  # two processes on DDS
def test_execute_task_action_roundtrip(ros_domain) -> None:
    env = _env(ros_domain.domain_id)
    server = subprocess.Popen(
        [sys.executable, "-c", SERVER, "4", "0.05", str(SERVER_LIFETIME_S)], env=env, start_new_session=True,
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    client: subprocess.Popen[str] | None = None
    try:
        client = subprocess.Popen(
            [sys.executable, "-c", CLIENT], env=env, start_new_session=True,
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        try:
            out, _ = client.communicate(timeout=CLIENT_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            _stop(client)
            out = client.stdout.read() if client.stdout else ""
            pytest.fail(f"the action client did not finish in {CLIENT_TIMEOUT_S} s:\n{out}")
        lines = [ln for ln in out.splitlines() if ln.startswith("REPORT ")]
        assert client.returncode == 0 and lines, f"client exit {client.returncode}:\n{out}"
        r = json.loads(lines[-1][len("REPORT "):])
    finally:
        if client is not None:
            _stop(client)
        _stop(server)
    server_out = server.stdout.read() if server.stdout else ""
    assert "server ready" in server_out, server_out
    for proc in (server, client):
        assert proc is not None and proc.poll() is not None
        assert not _session_alive(proc.pid), "a process of the test's session is still running"

    assert r["accepted"] is True
    assert r["succeeded"] is True, r
    assert r["completed"] == 2
    assert r["outcomes"] == [["open_drawer", True, 4], ["turn_on_lightbulb", True, 4]]
    assert r["message"] == "done"
    assert len(r["feedback"]) >= 2, r["feedback"]
    assert r["feedback"][0] == [0, 2, "open_drawer", 0, ""]
    assert {f[2] for f in r["feedback"]} == {"open_drawer", "turn_on_lightbulb"}

    assert r["accepted2"] is True
    assert r["feedback2_before_cancel"] >= 1
    assert r["cancel_return_code"] == 0  # CancelGoal.Response.ERROR_NONE: the server accepted
    assert r["goals_canceling"] == 1
    assert r["canceled2"] is True, r
    assert r["completed2"] < 8

    assert r["accepted3"] is False


def test_serialization_roundtrip() -> None:
    from builtin_interfaces.msg import Time
    from geometry_msgs.msg import TransformStamped
    from rclpy.serialization import deserialize_message, serialize_message
    from skillgraph_interfaces.msg import ParamDelta, SequencerProgress, SkillOutcome, TaskResult
    from tf2_msgs.msg import TFMessage

    delta = ParamDelta(stamp=Time(sec=12, nanosec=345), skill="open_drawer",
                       delta=[0.5 * i for i in range(20)], n_components=2, fields_per_component=10)
    back = deserialize_message(serialize_message(delta), ParamDelta)
    assert back == delta
    assert list(back.delta) == [0.5 * i for i in range(20)]

    result = TaskResult(task="ABCD", completed=1, max_steps=160, stop_on_failure=True,
                        skills=[SkillOutcome(skill="a", success=True, steps=7),
                                SkillOutcome(skill="b", success=False, steps=9)])
    result.header.stamp = Time(sec=1)
    assert deserialize_message(serialize_message(result), TaskResult) == result

    progress = SequencerProgress(task="ABCD", active_skill="b", skill_index=1, skill_count=4, step=3,
                                 state="running", ended_skill="a", ended_success=True, entering=True)
    assert deserialize_message(serialize_message(progress), SequencerProgress) == progress

    tf = TransformStamped(child_frame_id="tool")
    tf.header.frame_id = "world"
    tf.header.stamp = Time(sec=3, nanosec=4)
    tf.transform.translation.x = 0.25
    tf.transform.rotation.w = 1.0
    msg = TFMessage(transforms=[tf, TransformStamped(child_frame_id="cam")])
    back_tf = deserialize_message(serialize_message(msg), TFMessage)
    assert back_tf == msg
    assert back_tf.transforms[0].transform.translation.x == 0.25
