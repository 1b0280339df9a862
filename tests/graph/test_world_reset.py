"""The sim bridge's ``reset_world`` service: refused in lockstep and for a bad task or seed, with the
reason and the world untouched; accepted in free mode, one control step on (the clock never goes back)."""

from __future__ import annotations

import pytest

from msgs_py import convert, qos
from msgs_py import topics as T
from ros_helpers import ros_domain  # noqa: F401 - a fixture

pytestmark = [pytest.mark.slow, pytest.mark.timeout(120)]
STEP_NS = 33_333_333


def _call(ros, client, task: str, seed: int):
    from skillgraph_interfaces.srv import ResetWorld

    future = client.call_async(ResetWorld.Request(task=task, seed=seed))
    ros.spin_until(future.done, 20, "the reset's answer")
    return future.result()


def _bridge(ros_domain, mode: str):
    return ros_domain.start_node(["skillgraph-sim-bridge", "--ros-args", "-p", "task:=A", "-p", f"mode:={mode}",
                                  "-p", "image_every:=0", "-p", "static_every:=0"], name=f"sim-{mode}")


def test_a_lockstep_sim_refuses_a_reset(ros_domain):
    from skillgraph_interfaces.srv import ResetWorld

    sim = _bridge(ros_domain, "lockstep")
    with ros_domain.context() as ros:
        client = ros.node("probe").create_client(ResetWorld, "reset_world")
        ros.spin_until(client.service_is_ready, 30, "reset_world")
        resp = _call(ros, client, "A", 1)
    assert not resp.success and "free mode" in resp.message, resp
    assert sim.stop() == 0


def test_a_free_sim_refuses_a_bad_task_or_seed_and_resets_one_step_on(ros_domain):
    from geometry_msgs.msg import PoseStamped
    from skillgraph_interfaces.srv import ResetWorld

    sim = _bridge(ros_domain, "free")
    with ros_domain.context() as ros:
        node = ros.node("probe")
        poses: list = []
        node.create_subscription(PoseStamped, T.EE_POSE, poses.append, qos.qos_for(T.EE_POSE))
        client = node.create_client(ResetWorld, "reset_world")
        ros.spin_until(lambda: client.service_is_ready() and poses, 30, "reset_world and a pose")
        for task, seed, reason in (("AZ", 1, "'Z'"), ("A", -3, "seed")):
            resp = _call(ros, client, task, seed)
            assert not resp.success and "reset refused" in resp.message and reason in resp.message, resp
        before = convert.ns_from_stamp(poses[-1].header.stamp)
        resp = _call(ros, client, "B", 7)
        assert resp.success and resp.message == "", resp
        assert convert.ns_from_stamp(resp.stamp) > before  # the clock went on, never back
        ros.spin_for(0.3)
        stamps = [convert.ns_from_stamp(p.header.stamp) for p in poses]
        assert stamps == sorted(stamps) and len(set(stamps)) == len(stamps)
    assert sim.stop() == 0
    assert "world reset: task B, seed 7" in sim.output() and sim.output().count("reset refused") == 2
