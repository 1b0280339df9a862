"""QoS of every contract topic as plain data: the one table rclpy profiles and bag metadata share.

Five classes of topic:

* sensor data (best effort, keep last 5, volatile): clock, the static camera and its info -- a
  late sample is worthless;
* state (reliable, keep last 100, volatile): joint states, ee pose, gripper camera and its info,
  scene joint states, ``/tf`` -- each one is a step of the lockstep loop (see ``STATE``);
* latched (reliable, keep last 1, transient local): ``/skill/active``,
  ``/sequencer/result``, ``/robot_description`` and ``/tf_static`` -- a node that joins late must
  still learn the current value;
* latched state (reliable, keep last 10, transient local): ``/scene/lights`` (see
  ``LATCHED_STATE``);
* commands (reliable, keep last 100, volatile): status, pose target, gripper command,
  parameter deltas, refiner transitions, sequencer progress, the SAC-Q records -- every
  one must arrive.

The policies are rosbags' enums, whose member names are rclpy's too (``KEEP_LAST``,
``RELIABLE``, ``TRANSIENT_LOCAL``...): ``msgs_py.qos`` builds its rclpy ``QoSProfile``\\ s
from this table by name, and :func:`offered_qos` gives what
``skillgraph.bags.rosbag.BagWriter.add_topic`` takes (rosbags 0.11 ``Writer.add_connection``
wants a *sequence of* :class:`rosbags.interfaces.Qos`, not a YAML string). Deadline,
lifespan and liveliness stay at rclpy's defaults (0 = unspecified, system default).
"""

from __future__ import annotations

from dataclasses import dataclass

from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

from skillgraph.wire import topics as t

__all__ = [
    "COMMAND",
    "LATCHED",
    "LATCHED_STATE",
    "QosClass",
    "SENSOR",
    "STATE",
    "TOPIC_QOS",
    "offered_qos",
    "qos_class",
]


@dataclass(frozen=True)
class QosClass:
    """One QoS class: ``name`` tells classes with equal policies apart (state vs command)."""

    name: str
    history: QosHistory
    depth: int
    reliability: QosReliability
    durability: QosDurability


SENSOR = QosClass("sensor", QosHistory.KEEP_LAST, 5, QosReliability.BEST_EFFORT, QosDurability.VOLATILE)
LATCHED = QosClass("latched", QosHistory.KEEP_LAST, 1, QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL)
# Keep last 100, not 10: a reliable writer overwrites a sample it could not yet deliver
# once its history is full, and a reader starved of CPU (two busy loops on the 2 cores)
# lost messages of a 400 Hz stream at 10 (25 ms of slack; 100 gives 250 ms).
COMMAND = QosClass("command", QosHistory.KEEP_LAST, 100, QosReliability.RELIABLE, QosDurability.VOLATILE)

# Robot and scene state: reliable (keep last 100, as COMMAND), not best effort as DESIGN.md sketched.
# In lockstep every state message is one step of the loop: a dropped /ee_pose would stall
# the step until its timeout and make a run depend on DDS timing. A reliable publisher
# still serves best-effort subscribers (Foxglove, rqt), so nothing is lost for viewers.
STATE = QosClass("state", QosHistory.KEEP_LAST, 100, QosReliability.RELIABLE, QosDurability.VOLATILE)

# Scene lights: latched for late joiners, and published every step (stamped) so the
# sequencer can pair them with that step's joints; depth 10 so a busy subscriber does
# not lose a step's lights to the next one.
LATCHED_STATE = QosClass("latched state", QosHistory.KEEP_LAST, 10, QosReliability.RELIABLE,
                         QosDurability.TRANSIENT_LOCAL)

TOPIC_QOS: dict[str, QosClass] = {
    t.CLOCK: SENSOR,
    t.JOINT_STATES: STATE,
    t.EE_POSE: STATE,
    t.GRIPPER_IMAGE: STATE,
    t.STATIC_IMAGE: SENSOR,
    t.SCENE_JOINTS: STATE,
    t.SCENE_LIGHTS: LATCHED_STATE,
    t.SKILL_ACTIVE: LATCHED,
    t.SKILL_LOADED: LATCHED_STATE,  # the last 10 swaps reach a late joiner (a recorder)
    t.SKILL_STATUS: COMMAND,
    t.POSE_TARGET: COMMAND,
    t.GRIPPER_COMMAND: COMMAND,
    t.PARAM_DELTA: COMMAND,
    t.REFINER_TRANSITION: COMMAND,
    t.SEQUENCER_PROGRESS: COMMAND,
    t.SEQUENCER_RESULT: LATCHED,
    t.ROBOT_DESCRIPTION: LATCHED,
    # As tf2_ros offers them: /tf reliable, keep last 100; /tf_static latched (one message holds all).
    t.TF: STATE,
    t.TF_STATIC: LATCHED,
    # Each camera's info as its image (a viewer pairs them by stamp).
    t.GRIPPER_CAMERA_INFO: STATE,
    t.STATIC_CAMERA_INFO: SENSOR,
    # Reliable, keep-last 100: a learner needs every step (the lockstep loop waits on them).
    **{topic: COMMAND for topic in t.SACQ_TOPICS},
}

_UNSPECIFIED = QosTime(0, 0)  # rclpy's default durations; 0 means "unspecified" in rosbag2 too


def qos_class(topic: str) -> QosClass:
    """The QoS class of a contract topic; KeyError naming the known topics otherwise."""
    try:
        return TOPIC_QOS[topic]
    except KeyError:
        known = ", ".join(sorted(TOPIC_QOS))
        raise KeyError(f"no QoS profile for topic {topic!r}; known topics: {known}") from None


def offered_qos(topic: str) -> list[Qos]:
    """The ``offered_qos_profiles`` of a contract topic for rosbags 0.11 ``Writer.add_connection``."""
    c = qos_class(topic)
    return [Qos(history=c.history, depth=c.depth, reliability=c.reliability, durability=c.durability,
                deadline=_UNSPECIFIED, lifespan=_UNSPECIFIED, liveliness=QosLiveliness.SYSTEM_DEFAULT,
                liveliness_lease_duration=_UNSPECIFIED, avoid_ros_namespace_conventions=False)]
