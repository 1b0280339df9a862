"""QoS profile of every contract topic, for rclpy and for rosbag2 metadata.

Four classes of topic:

* sensor data (best effort, keep last 5, volatile): clock, the static camera -- a late
  sample is worthless;
* state (reliable, keep last 10, volatile): joint states, ee pose, gripper camera, scene
  joint states -- each one is a step of the lockstep loop (see STATE_QOS);
* latched (reliable, transient local): ``/skill/active`` and ``/sequencer/result``
  (keep last 1), ``/scene/lights`` (keep last 10, see LATCHED_STATE_QOS) -- a node that
  joins late must still learn the current value;
* commands (reliable, keep last 10, volatile): status, pose target, gripper command,
  parameter deltas, sequencer progress -- every one must arrive.

For bags: the installed rosbags (0.11.x) ``Writer.add_connection`` takes
``offered_qos_profiles`` as a *sequence of* :class:`rosbags.interfaces.Qos`, not a YAML
string (it renders the v9 YAML itself), so :func:`offered_qos` is what to pass to
``skillgraph.bags.rosbag.BagWriter.add_topic``. :func:`offered_qos_yaml` gives the string
rosbags stores in the MCAP channel metadata, for comparison and for tools that want
the string form.
"""

from __future__ import annotations

import copy
from io import StringIO

from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
)
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)

from msgs_py import topics as t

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
    "to_rosbags_qos",
]

SENSOR_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=5,
    reliability=ReliabilityPolicy.BEST_EFFORT,
    durability=DurabilityPolicy.VOLATILE,
)
LATCHED_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
COMMAND_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

# Robot and scene state: reliable (keep last 10), not best effort as DESIGN.md sketched.
# In lockstep every state message is one step of the loop: a dropped /ee_pose would stall
# the step until its timeout and make a run depend on DDS timing. A reliable publisher
# still serves best-effort subscribers (Foxglove, rqt), so nothing is lost for viewers.
STATE_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

# Scene lights: latched for late joiners, and published every step (stamped) so the
# sequencer can pair them with that step's joints; depth 10 so a busy subscriber does
# not lose a step's lights to the next one.
LATCHED_STATE_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)

TOPIC_QOS: dict[str, QoSProfile] = {
    t.CLOCK: SENSOR_QOS,
    t.JOINT_STATES: STATE_QOS,
    t.EE_POSE: STATE_QOS,
    t.GRIPPER_IMAGE: STATE_QOS,
    t.STATIC_IMAGE: SENSOR_QOS,
    t.SCENE_JOINTS: STATE_QOS,
    t.SCENE_LIGHTS: LATCHED_STATE_QOS,
    t.SKILL_ACTIVE: LATCHED_QOS,
    t.SKILL_STATUS: COMMAND_QOS,
    t.POSE_TARGET: COMMAND_QOS,
    t.GRIPPER_COMMAND: COMMAND_QOS,
    t.PARAM_DELTA: COMMAND_QOS,
    t.REFINER_TRANSITION: COMMAND_QOS,
    t.SEQUENCER_PROGRESS: COMMAND_QOS,
    t.SEQUENCER_RESULT: LATCHED_QOS,
    # Reliable, keep-last 10: a learner needs every step (the lockstep loop waits on them).
    **{topic: COMMAND_QOS for topic in t.SACQ_TOPICS},
}


def qos_for(topic: str) -> QoSProfile:
    """The rclpy QoS profile of a contract topic; KeyError naming the known topics otherwise.

    Returns a copy: QoSProfile is mutable, and one node tweaking its profile must not
    change every other topic of the same class.
    """
    try:
        return copy.copy(TOPIC_QOS[topic])
    except KeyError:
        known = ", ".join(sorted(TOPIC_QOS))
        raise KeyError(f"no QoS profile for topic {topic!r}; known topics: {known}") from None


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


def offered_qos(topic: str) -> list[Qos]:
    """The ``offered_qos_profiles`` argument rosbags 0.11 ``Writer.add_connection`` takes."""
    return [to_rosbags_qos(qos_for(topic))]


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
