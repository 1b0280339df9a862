"""rclpy QoS profiles of every contract topic, built from the ROS-free table.

The classes (sensor, state, latched, latched state, command), which topic has which and
why, live in :mod:`skillgraph.wire.qos`; this module turns each class into one rclpy
``QoSProfile`` (``SENSOR_QOS``, ``STATE_QOS``, ``LATCHED_QOS``, ``LATCHED_STATE_QOS``,
``COMMAND_QOS``) and ``TOPIC_QOS`` maps every topic to its class's profile.

For bags: :func:`offered_qos` (re-exported from the core) is what to pass to
``skillgraph.bags.rosbag.BagWriter.add_topic``; :func:`to_rosbags_qos` converts any rclpy
profile (the recorder's publishers'); :func:`offered_qos_yaml` gives the string rosbags
stores in the MCAP channel metadata, for comparison and for tools that want the string
form.
"""

from __future__ import annotations

import copy
from io import StringIO

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)

from skillgraph.wire import qos as wire_qos
from skillgraph.wire.qos import offered_qos

__all__ = [
    "COMMAND_QOS",
    "LATCHED_QOS",
    "LATCHED_STATE_QOS",
    "SENSOR_QOS",
    "STATE_QOS",
    "TOPIC_QOS",
    "offered_qos",
    "offered_qos_yaml",
    "qos_for",
    "reader_qos",
    "to_rosbags_qos",
]


def _profile(c: wire_qos.QosClass) -> QoSProfile:
    # By name: rosbags' policy enums and rclpy's share their member names.
    return QoSProfile(
        history=HistoryPolicy[c.history.name],
        depth=c.depth,
        reliability=ReliabilityPolicy[c.reliability.name],
        durability=DurabilityPolicy[c.durability.name],
    )


SENSOR_QOS = _profile(wire_qos.SENSOR)
STATE_QOS = _profile(wire_qos.STATE)
LATCHED_QOS = _profile(wire_qos.LATCHED)
LATCHED_STATE_QOS = _profile(wire_qos.LATCHED_STATE)
COMMAND_QOS = _profile(wire_qos.COMMAND)
_PROFILES: dict[wire_qos.QosClass, QoSProfile] = {
    wire_qos.SENSOR: SENSOR_QOS,
    wire_qos.STATE: STATE_QOS,
    wire_qos.LATCHED: LATCHED_QOS,
    wire_qos.LATCHED_STATE: LATCHED_STATE_QOS,
    wire_qos.COMMAND: COMMAND_QOS,
}

TOPIC_QOS: dict[str, QoSProfile] = {topic: _PROFILES[c] for topic, c in wire_qos.TOPIC_QOS.items()}


def qos_for(topic: str) -> QoSProfile:
    """The rclpy QoS profile of a contract topic; KeyError naming the known topics otherwise.

    Returns a copy: QoSProfile is mutable, and one node tweaking its profile must not
    change every other topic of the same class.
    """
    return copy.copy(_PROFILES[wire_qos.qos_class(topic)])


READER_DEPTH = 1000


def reader_qos(topic: str) -> QoSProfile:
    """The subscription profile of a contract topic for a node of the loop.

    Reliable, non-latched topics are read keep-last :data:`READER_DEPTH` (1000), not 10: with
    10, a burst from any publisher on the domain pushed the graph's own messages out of the
    reader's queue before the node took them (6K rejected deltas/s lost 5 of 12 real ones).
    1000 gives a node that rejects cheaply the slack to take every real message through a
    flood it reads faster than it comes. Not keep-all: with keep-all a full queue makes the
    reliable writers take turns for the freed slots, and a fast flood then starves the
    graph's own writer for good (measured: 0 of 2 deltas applied). History is not part of
    QoS matching, so every publisher still matches. Best-effort and latched topics keep
    their contract profile (a latched reader wants the last value, not a queue).
    """
    profile = qos_for(topic)
    if wire_qos.qos_class(topic) in (wire_qos.STATE, wire_qos.COMMAND, wire_qos.LATCHED_STATE):
        profile.depth = READER_DEPTH
    return profile


def _qos_time(ns: int) -> QosTime:
    # rclpy durations are integer nanoseconds; 0 means "unspecified" in both rclpy and rosbag2.
    sec, nsec = divmod(int(ns), 1_000_000_000)
    return QosTime(sec, nsec)


def to_rosbags_qos(profile: QoSProfile) -> Qos:
    """Convert an rclpy QoSProfile to a rosbags ``Qos`` (enums matched by name)."""
    return Qos(
        history=QosHistory[profile.history.name],
        depth=int(profile.depth),
        reliability=QosReliability[profile.reliability.name],
        durability=QosDurability[profile.durability.name],
        deadline=_qos_time(profile.deadline.nanoseconds),
        lifespan=_qos_time(profile.lifespan.nanoseconds),
        liveliness=QosLiveliness[profile.liveliness.name],
        liveliness_lease_duration=_qos_time(profile.liveliness_lease_duration.nanoseconds),
        avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions),
    )


def offered_qos_yaml(topic: str) -> str:
    """The rosbag2 (metadata v9) ``offered_qos_profiles`` YAML string of a topic.

    Rendered exactly as rosbags renders it into the MCAP channel metadata, so a bag
    written with :func:`offered_qos` carries this string on the topic's channel.
    """
    # Imported here: these are rosbags internals used only for the string form.
    from rosbags.rosbag2.metadata import dump_qos_v9
    from ruamel.yaml import YAML

    stream = StringIO()
    yaml = YAML(typ="safe")
    yaml.default_flow_style = False
    yaml.dump(dump_qos_v9(offered_qos(topic)), stream)
    return stream.getvalue().strip()
