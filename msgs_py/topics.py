"""Topic names and ROS 2 message types of the wire contract.

The name strings live in :mod:`skillgraph.wire.topics` (import-free, so the ROS-free
core can use them); this module re-exports them and adds what only the ROS side
needs. Nothing else in the project hard-codes a topic string.
"""

from __future__ import annotations

from skillgraph.wire.topics import (
    ALL_TOPICS,
    CLOCK,
    EE_POSE,
    GRIPPER_COMMAND,
    GRIPPER_IMAGE,
    JOINT_STATES,
    LIGHT_NAMES,
    PARAM_DELTA,
    POSE_TARGET,
    RECORDER_STATS,
    SACQ_ACTION,
    SACQ_INTENTION,
    SACQ_OBSERVATION,
    SACQ_REWARDS,
    SACQ_TOPICS,
    REFINER_TRANSITION,
    SCENE_JOINTS,
    SCENE_LIGHTS,
    SEQUENCER_PROGRESS,
    SEQUENCER_RESULT,
    SKILL_ACTIVE,
    SKILL_STATUS,
    STATIC_IMAGE,
)

__all__ = [
    "ALL_TOPICS",
    "CLOCK",
    "EE_POSE",
    "GRIPPER_COMMAND",
    "GRIPPER_IMAGE",
    "JOINT_STATES",
    "LIGHT_NAMES",
    "PARAM_DELTA",
    "POSE_TARGET",
    "RECORDER_STATS",
    "SACQ_ACTION",
    "SACQ_INTENTION",
    "SACQ_OBSERVATION",
    "SACQ_REWARDS",
    "SACQ_TOPICS",
    "REFINER_TRANSITION",
    "SCENE_JOINTS",
    "SCENE_LIGHTS",
    "SEQUENCER_PROGRESS",
    "SEQUENCER_RESULT",
    "SKILL_ACTIVE",
    "SKILL_STATUS",
    "STATIC_IMAGE",
    "TOPIC_TYPES",
    "msg_class",
]

# ROS 2 type string of each topic, in the "pkg/msg/Name" form rosbag2 and rosbags use.
TOPIC_TYPES: dict[str, str] = {
    CLOCK: "rosgraph_msgs/msg/Clock",
    JOINT_STATES: "sensor_msgs/msg/JointState",
    EE_POSE: "geometry_msgs/msg/PoseStamped",
    GRIPPER_IMAGE: "sensor_msgs/msg/Image",
    STATIC_IMAGE: "sensor_msgs/msg/Image",
    SCENE_JOINTS: "sensor_msgs/msg/JointState",
    SCENE_LIGHTS: "sensor_msgs/msg/JointState",
    SKILL_ACTIVE: "std_msgs/msg/String",
    SKILL_STATUS: "diagnostic_msgs/msg/DiagnosticStatus",
    POSE_TARGET: "geometry_msgs/msg/PoseStamped",
    GRIPPER_COMMAND: "std_msgs/msg/Float64",
    PARAM_DELTA: "std_msgs/msg/Float64MultiArray",
    REFINER_TRANSITION: "diagnostic_msgs/msg/DiagnosticStatus",
    SEQUENCER_PROGRESS: "diagnostic_msgs/msg/DiagnosticArray",
    SEQUENCER_RESULT: "std_msgs/msg/String",
    **{t: "std_msgs/msg/Float64MultiArray" for t in SACQ_TOPICS},
}


def msg_class(type_string: str) -> type:
    """The rclpy message class of a ``pkg/msg/Name`` type string (or of a contract topic).

    The wheels ship no rosidl_runtime_py, so this imports ``pkg.msg`` and takes the
    attribute. Raises ValueError for a malformed string, ImportError/AttributeError
    propagate for a type that is not installed.
    """
    import importlib

    type_string = TOPIC_TYPES.get(type_string, type_string)
    parts = type_string.split("/")
    if len(parts) != 3 or parts[1] != "msg" or not all(parts):
        raise ValueError(f"expected a message type like 'std_msgs/msg/String', got {type_string!r}")
    return getattr(importlib.import_module(f"{parts[0]}.msg"), parts[2])
