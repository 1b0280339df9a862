"""The kitchen expert node under hostile input: only a well-formed pose with its step's progress is answered."""

from __future__ import annotations

import numpy as np
import pytest

from msgs_py import convert, qos
from msgs_py import topics as T
from ros_helpers import reserve_domain_id, ros_domain  # noqa: F401 - ros_domain is a fixture
from sim_bridge.kitchen.world import KitchenWorld
from skillgraph.wire import faults

pytestmark = pytest.mark.slow  # a node process on DDS


def _progress(stamp_ns: int, state: str = "running", skill: str = "microwave", index: int = 0):
    from skillgraph_interfaces.msg import SequencerProgress

    msg = SequencerProgress(task="microwave", active_skill=skill, skill_index=index, skill_count=1, step=0,
                            state=state, ended_skill="", ended_success=False, entering=False)
    msg.header.stamp = convert.stamp_from_ns(stamp_ns)
    return msg


def test_the_kitchen_expert_answers_a_good_pose_once_and_only_with_its_progress(ros_domain, tmp_path) -> None:
    from geometry_msgs.msg import PoseStamped
    from skillgraph_interfaces.msg import SequencerProgress
    from std_msgs.msg import Float64
    from test_hostile_input import _raw_pose, _report

    with KitchenWorld(width=64, height=48) as world:
        world.reset(0)
        pos, quat = world.ee_pose()
    expert = ros_domain.start_node(["skillgraph-kitchen-expert", "--ros-args", "-p", "skill:=microwave",
                                    "-p", "seed:=0"], env={faults.REPORT_DIR_ENV: str(tmp_path)})
    with ros_domain.context() as ros:
        node = ros.node("probe")
        targets: list = []
        grips: list = []
        node.create_subscription(PoseStamped, T.POSE_TARGET, targets.append, qos.qos_for(T.POSE_TARGET))
        node.create_subscription(Float64, T.GRIPPER_COMMAND, grips.append, qos.qos_for(T.GRIPPER_COMMAND))
        pose = node.create_publisher(PoseStamped, T.EE_POSE, qos.qos_for(T.EE_POSE))
        progress = node.create_publisher(SequencerProgress, T.SEQUENCER_PROGRESS, qos.qos_for(T.SEQUENCER_PROGRESS))
        ros.spin_until(lambda: pose.get_subscription_count() and progress.get_subscription_count(), 60,
                       "the expert's subscriptions")
        pose.publish(_raw_pose(0, [np.nan, 0.0, 0.0], quat))  # malformed
        pose.publish(_raw_pose(0, pos, quat, frame="world_upside_down"))  # another frame
        progress.publish(_progress(0, state="exploded"))  # malformed
        pose.publish(convert.pose_to_msg(pos, quat, 0))  # good, but its step's progress has not come
        ros.spin_for(1.0)
        assert not targets, "answered a pose without its step's progress"
        progress.publish(_progress(0))
        ros.spin_until(lambda: targets and grips, 10, "the expert's answer to step 0")
        pose.publish(convert.pose_to_msg(pos, quat, 0))  # the same step again: not answered twice
        progress.publish(_progress(0))
        ros.spin_for(1.0)
        assert len(targets) == 1 and len(grips) == 1
        assert convert.ns_from_stamp(targets[0].header.stamp) == 0 and np.isfinite(grips[0].data)
    assert expert.stop() == 0
    counters = _report(tmp_path, "kitchen_expert")
    assert counters["steps"] == 1 and counters["malformed_inputs"] == 3 and counters["repeated_states"] == 1, counters
