"""Topic names and ROS 2 message types of the wire contract.

The name and type strings live in :mod:`skillgraph.wire.topics` (import-free, so the
ROS-free core can use them); this module re-exports them and adds what only the ROS side
needs: the rclpy message class of a type (:func:`msg_class`). Nothing else in the project
hard-codes a topic string.
"""

from __future__ import annotations

import re

from skillgraph.wire.topics import (
    ALL_TOPICS,
    CLOCK,
    EE_POSE,
    GRIPPER_CAMERA_INFO,
    GRIPPER_COMMAND,
    GRIPPER_IMAGE,
    JOINT_STATES,
    LEGACY_TOPIC_TYPES,
    LIGHT_NAMES,
    PARAM_DELTA,
    POSE_TARGET,
    RECORDER_STATS,
    RECORDER_STATS_TYPE,
    REFINER_TRANSITION,
    ROBOT_DESCRIPTION,
    SACQ_ACTION,
    SACQ_INTENTION,
    SACQ_OBSERVATION,
    SACQ_REWARDS,
    SACQ_TOPICS,
    SCENE_JOINTS,
    SCENE_LIGHTS,
    SEQUENCER_PROGRESS,
    SEQUENCER_RESULT,
    SKILL_ACTIVE,
    SKILL_LOADED,
    SKILL_STATUS,
    STATIC_CAMERA_INFO,
    STATIC_IMAGE,
    TF,
    TF_STATIC,
    TOPIC_TYPES,
)

__all__ = [
    "ALL_TOPICS",
    "CLOCK",
    "EE_POSE",
    "GRIPPER_COMMAND",
    "GRIPPER_CAMERA_INFO",
    "LEGACY_TOPIC_TYPES",
    "RECORDER_STATS_TYPE",
    "GRIPPER_IMAGE",
    "JOINT_STATES",
    "LIGHT_NAMES",
    "PARAM_DELTA",
    "POSE_TARGET",
    "RECORDER_STATS",
    "ROBOT_DESCRIPTION",
    "TF",
    "TF_STATIC",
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
    "SKILL_LOADED",
    "SKILL_STATUS",
    "STATIC_CAMERA_INFO",
    "STATIC_IMAGE",
    "TOPIC_TYPES",
    "msg_class",
    "relative",
]


def relative(topic: str) -> str:
    """A contract topic as the graph's nodes create it: relative ("ee_pose"), so that
    ``-r __ns:=/robot1`` moves a node's topics with it and two robots can share a domain.
    In the root namespace it resolves to the contract name ("/ee_pose")."""
    return topic.lstrip("/")


# The interface packages a message type may come from: the ones this project's dependencies
# install. A type name read from a bag or from DDS discovery is input: importing whatever
# package it names would run any module of that name on sys.path (a file next to a bag,
# say), so anything else is refused before an import is tried.
INTERFACE_PACKAGES = frozenset({
    "action_msgs", "actionlib_msgs", "builtin_interfaces", "diagnostic_msgs", "geometry_msgs",
    "lifecycle_msgs", "nav_msgs", "rcl_interfaces", "rosgraph_msgs", "sensor_msgs", "service_msgs",
    "shape_msgs", "skillgraph_interfaces", "std_msgs", "stereo_msgs", "tf2_msgs", "trajectory_msgs",
    "type_description_interfaces", "unique_identifier_msgs", "visualization_msgs",
})
_TYPE_NAME = re.compile(r"[A-Z][A-Za-z0-9]*")


def msg_class(type_string: str) -> type:
    """The rclpy message class of a ``pkg/msg/Name`` type string (or of a contract topic).

    The wheels ship no rosidl_runtime_py, so this imports ``pkg.msg`` and takes the
    attribute -- only for ``pkg`` in :data:`INTERFACE_PACKAGES`. Raises ValueError for a
    malformed string or a package outside that list; ImportError/AttributeError propagate
    for a type that is not installed.
    """
    import importlib

    type_string = TOPIC_TYPES.get(type_string, type_string)
    parts = type_string.split("/")
    if len(parts) != 3 or parts[1] != "msg" or not all(parts):
        raise ValueError(f"expected a message type like 'std_msgs/msg/String', got {type_string!r}")
    if parts[0] not in INTERFACE_PACKAGES or not _TYPE_NAME.fullmatch(parts[2]):
        raise ValueError(f"message type {type_string!r} is not one of the installed interface packages "
                         f"({', '.join(sorted(INTERFACE_PACKAGES))}): refused, nothing imported")
    return getattr(importlib.import_module(f"{parts[0]}.msg"), parts[2])
