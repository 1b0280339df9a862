"""The ROS-free wire tables and messages agree with the rclpy side, topic for topic and byte for byte.

``skillgraph.wire.topics`` / ``skillgraph.wire.qos`` are the one source of the type strings
and QoS classes; ``msgs_py`` builds its rclpy profiles from them. The rollout writer
(``skillgraph.sacngmm.rollout_writer``) serialises rosbags' messages; its CDR must be what
``msgs_py.convert.to_cdr`` gives for the same rclpy messages.
"""

from __future__ import annotations

import numpy as np
import pytest

from msgs_py import convert, qos, skill_msgs
from msgs_py import topics as T
from skillgraph.bags.typestore import typestore
from skillgraph.sacngmm import rollout_writer as rw
from skillgraph.sacngmm.rollout_bag import transition_fields
from skillgraph.wire import qos as wire_qos
from skillgraph.wire import topics as wire_topics
from skillgraph.wire.topics import BASE_FRAME, GRIPPER_CAMERA_FRAME

STAMP_NS = 3 * rw.RECORD_PERIOD_NS


def _policies(profile) -> tuple[str, int, str, str]:
    """History, depth, reliability, durability of an rclpy profile or a core class, by name."""
    return profile.history.name, profile.depth, profile.reliability.name, profile.durability.name


def test_every_contract_topic_has_a_type_and_a_qos_class_in_the_core() -> None:
    assert set(wire_topics.TOPIC_TYPES) == set(wire_topics.ALL_TOPICS) == set(wire_qos.TOPIC_QOS)
    assert T.TOPIC_TYPES is wire_topics.TOPIC_TYPES  # re-exported, not copied
    for typ in wire_topics.TOPIC_TYPES.values():
        assert typ in typestore().types, typ  # a Jazzy or skillgraph_interfaces type rosbags can write
    with pytest.raises(KeyError, match="known topics"):
        wire_qos.offered_qos("/nope")


@pytest.mark.parametrize("topic", wire_topics.ALL_TOPICS)
def test_rclpy_profiles_and_the_core_table_agree(topic: str) -> None:
    profile = qos.qos_for(topic)
    assert _policies(profile) == _policies(wire_qos.qos_class(topic))
    # What goes into bag metadata is the same whichever side builds it.
    assert [qos.to_rosbags_qos(profile)] == wire_qos.offered_qos(topic) == qos.offered_qos(topic)


@pytest.mark.parametrize("name, c", [("SENSOR_QOS", wire_qos.SENSOR), ("STATE_QOS", wire_qos.STATE),
                                     ("LATCHED_QOS", wire_qos.LATCHED), ("LATCHED_STATE_QOS", wire_qos.LATCHED_STATE),
                                     ("COMMAND_QOS", wire_qos.COMMAND)])
def test_each_rclpy_class_is_built_from_its_core_class(name: str, c: wire_qos.QosClass) -> None:
    assert _policies(getattr(qos, name)) == _policies(c)
    # Every topic of the class shares the class's one profile (state and command stay apart).
    assert all(qos.TOPIC_QOS[t] is getattr(qos, name) for t, k in wire_qos.TOPIC_QOS.items() if k is c)


# --------------------------------------------------------------------------- rollout messages


def _pose() -> np.ndarray:
    rng = np.random.default_rng(0)
    q = rng.normal(size=4)
    return np.concatenate([rng.normal(size=3), q / np.linalg.norm(q)]).astype(np.float32)  # as the env gives


def _pairs() -> dict[str, tuple[object, object]]:
    """(rclpy message, rosbags message) of each rollout topic, built from the same values."""
    pose = _pose()
    p = np.asarray(pose, np.float64)
    image = np.random.default_rng(1).integers(0, 256, (64, 64, 3), dtype=np.uint8)
    delta = np.random.default_rng(2).normal(size=30)
    values = transition_fields(env=1, episode=4, decision=17, skill="C", episode_seed=12345, reward=0.1,
                               terminated=False, truncated=True, success=False, control_steps=128,
                               obs_stamp_ns=STAMP_NS, next_obs_stamp_ns=STAMP_NS + rw.RECORD_PERIOD_NS)
    return {
        T.EE_POSE: (convert.pose_to_msg(p[:3], p[3:], STAMP_NS, BASE_FRAME), rw.pose_msg(pose, STAMP_NS)),
        T.GRIPPER_IMAGE: (convert.image_to_msg(image, STAMP_NS, GRIPPER_CAMERA_FRAME), rw.image_msg(image, STAMP_NS)),
        T.PARAM_DELTA: (skill_msgs.delta_to_msg("C", delta, STAMP_NS), rw.delta_msg("C", delta, STAMP_NS)),
        T.REFINER_TRANSITION: (skill_msgs.transition_to_msg(values), rw.transition_msg(values)),
    }


@pytest.mark.parametrize("topic", [T.EE_POSE, T.GRIPPER_IMAGE, T.PARAM_DELTA, T.REFINER_TRANSITION])
def test_rollout_messages_serialise_as_the_rclpy_ones(topic: str) -> None:
    theirs, ours_msg = _pairs()[topic]
    typ = T.TOPIC_TYPES[topic]
    assert ours_msg.__msgtype__ == typ
    ours, rclpy_cdr = bytes(typestore().serialize_cdr(ours_msg, typ)), convert.to_cdr(theirs)
    assert len(ours) == len(rclpy_cdr)
    # Byte for byte, but for alignment padding: Fast CDR leaves whatever was in its buffer
    # there (it differs run to run), rosbags writes zeros. Readers skip padding.
    assert all(o == 0 for o, r in zip(ours, rclpy_cdr, strict=True) if o != r)
    assert bytes(typestore().serialize_cdr(typestore().deserialize_cdr(rclpy_cdr, typ), typ)) == ours
    # ... and rclpy reads our bytes back as the very message it built.
    assert convert.from_cdr(ours, typ) == theirs


def test_rollout_messages_refuse_what_msgs_py_refuses() -> None:
    from skillgraph.errors import DeltaError

    pose = _pose()
    with pytest.raises(rw.RolloutRecordError, match="not unit"):
        rw.pose_msg(np.concatenate([pose[:3], 2 * pose[3:]]), STAMP_NS)
    with pytest.raises(rw.RolloutRecordError, match="finite"):
        rw.pose_msg(np.full(7, np.nan), STAMP_NS)
    with pytest.raises(rw.RolloutRecordError, match="uint8"):
        rw.image_msg(np.zeros((4, 4, 3), np.float32), STAMP_NS)
    with pytest.raises(DeltaError, match="multiple of 10"):
        rw.delta_msg("C", np.zeros(7), STAMP_NS)
    with pytest.raises(DeltaError, match="bad skill id"):
        rw.delta_msg("", np.zeros(10), STAMP_NS)
