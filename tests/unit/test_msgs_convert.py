"""Round trips and input checks of msgs_py.convert, msgs_py.topics and msgs_py.qos."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from msgs_py import convert as cv
from msgs_py import topics as T
from msgs_py.qos import offered_qos, offered_qos_yaml, qos_for
from skillgraph.wire import topics as topic_names

finite = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False, allow_infinity=False)
stamps = st.integers(min_value=0, max_value=cv._MAX_STAMP_NS)


def unit_quats() -> st.SearchStrategy[np.ndarray]:
    return (
        st.lists(st.floats(-1.0, 1.0, allow_nan=False), min_size=4, max_size=4)
        .map(np.array)
        .filter(lambda q: np.linalg.norm(q) > 1e-3)
        .map(lambda q: q / np.linalg.norm(q))
    )


# --------------------------------------------------------------------------- topics / qos


def test_topics_reexport_core_names_and_every_topic_has_a_type_and_qos() -> None:
    assert T.EE_POSE == topic_names.EE_POSE == "/ee_pose"
    assert T.GRIPPER_IMAGE == "/gripper_camera/image_raw"
    assert set(T.TOPIC_TYPES) == set(T.ALL_TOPICS)
    assert len(set(T.ALL_TOPICS)) == len(T.ALL_TOPICS)  # no name twice
    for topic, typ in T.TOPIC_TYPES.items():
        cls = T.msg_class(typ)
        assert cls.__name__ == typ.rsplit("/", 1)[1]
        qos_for(topic)
    assert T.TOPIC_TYPES[T.SCENE_LIGHTS] == "sensor_msgs/msg/JointState"


def test_msg_class_rejects_malformed_type() -> None:
    with pytest.raises(ValueError, match="std_msgs/msg/String"):
        T.msg_class("std_msgs/String")


def test_qos_classes() -> None:
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

    s = qos_for(T.STATIC_IMAGE)
    assert (s.reliability, s.durability, s.depth) == (ReliabilityPolicy.BEST_EFFORT, DurabilityPolicy.VOLATILE, 5)
    state = qos_for(T.EE_POSE)  # a lockstep step: must not be dropped
    assert (state.reliability, state.durability, state.depth) == (
        ReliabilityPolicy.RELIABLE, DurabilityPolicy.VOLATILE, 100)
    latched = qos_for(T.SKILL_ACTIVE)
    assert (latched.reliability, latched.durability, latched.depth) == (
        ReliabilityPolicy.RELIABLE,
        DurabilityPolicy.TRANSIENT_LOCAL,
        1,
    )
    cmd = qos_for(T.PARAM_DELTA)
    assert (cmd.reliability, cmd.durability, cmd.depth) == (ReliabilityPolicy.RELIABLE, DurabilityPolicy.VOLATILE, 100)
    # a copy each time: mutating one must not leak into the table
    s.depth = 99
    assert qos_for(T.STATIC_IMAGE).depth == 5


def test_qos_unknown_topic() -> None:
    with pytest.raises(KeyError, match="/nope"):
        qos_for("/nope")


def test_offered_qos_for_rosbags() -> None:
    from rosbags.interfaces import QosDurability, QosReliability
    from rosbags.rosbag2.metadata import parse_qos

    (q,) = offered_qos(T.SCENE_LIGHTS)
    assert q.durability == QosDurability.TRANSIENT_LOCAL and q.reliability == QosReliability.RELIABLE
    text = offered_qos_yaml(T.SCENE_LIGHTS)
    assert "transient_local" in text and "reliable" in text
    # rosbags' own parser reads the string back to the same profile
    assert parse_qos(text) == [q]


# --------------------------------------------------------------------------- stamps


@given(stamps)
def test_stamp_round_trip(ns: int) -> None:
    t = cv.stamp_from_ns(ns)
    assert 0 <= t.nanosec < 1_000_000_000
    assert cv.ns_from_stamp(t) == ns


@pytest.mark.parametrize("bad", [-1, 1.5, True, "3", 2**31 * 10**9])
def test_stamp_rejects(bad: object) -> None:
    with pytest.raises(ValueError, match="stamp_ns"):
        cv.stamp_from_ns(bad)  # type: ignore[arg-type]


def test_stamp_accepts_numpy_int() -> None:
    assert cv.ns_from_stamp(cv.stamp_from_ns(np.int64(1_500_000_001))) == 1_500_000_001


# --------------------------------------------------------------------------- pose


@settings(max_examples=60, deadline=None)
@given(st.lists(finite, min_size=3, max_size=3), unit_quats(), stamps)
def test_pose_round_trip(position: list[float], quat: np.ndarray, ns: int) -> None:
    msg = cv.pose_to_msg(np.array(position), quat, ns)
    assert msg.header.frame_id == "panda_link0"
    assert cv.ns_from_stamp(msg.header.stamp) == ns
    p, q = cv.msg_to_pose(msg)
    np.testing.assert_array_equal(p, position)
    np.testing.assert_array_equal(q, quat)
    # and through CDR
    back = cv.from_cdr(cv.to_cdr(msg), "geometry_msgs/msg/PoseStamped")
    assert back == msg
    p2, q2 = cv.msg_to_pose(back)
    np.testing.assert_array_equal(p2, position)
    np.testing.assert_array_equal(q2, quat)


def test_pose_fields_are_xyzw_and_plain_floats() -> None:
    msg = cv.pose_to_msg(np.array([0.1, 0.2, 0.3]), np.array([0.0, 0.0, 0.0, 1.0]), 5, frame_id="world")
    assert msg.header.frame_id == "world"
    assert msg.pose.orientation.w == 1.0 and msg.pose.orientation.x == 0.0
    assert type(msg.pose.position.x) is float


@pytest.mark.parametrize(
    ("position", "quat", "match"),
    [
        ([0, 0, math.nan], [0, 0, 0, 1], "finite"),
        ([0, 0, 0], [0, 0, math.inf, 1], "finite"),
        ([0, 0], [0, 0, 0, 1], r"shape \(3,\)"),
        ([[0, 0, 0]], [0, 0, 0, 1], r"shape \(3,\)"),
        ([0, 0, 0], [0, 0, 1], r"shape \(4,\)"),
        ([0, 0, 0], [0, 0, 0, 0], "unit quaternion"),
        ([0, 0, 0], [0, 0, 0, 2], "unit quaternion"),
        (["a", 0, 0], [0, 0, 0, 1], "numeric"),
    ],
)
def test_pose_rejects(position: list, quat: list, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        cv.pose_to_msg(position, quat, 0)


def test_msg_to_pose_rejects_nan() -> None:
    msg = cv.pose_to_msg([0, 0, 0], [0, 0, 0, 1], 0)
    msg.pose.position.y = math.nan
    with pytest.raises(ValueError, match="finite"):
        cv.msg_to_pose(msg)



def test_a_pose_read_as_the_robots_is_refused_in_another_frame() -> None:
    from msgs_py import cdr

    msg = cv.pose_to_msg([0.3, 0, 0.2], [1, 0, 0, 0], 5, frame_id="world")
    cv.msg_to_pose(msg)  # no frame asked for: read as it is
    with pytest.raises(ValueError, match="pose in frame 'world', expected 'panda_link0'"):
        cv.base_frame_pose(msg)
    raw = cdr.pose_cdr([0.3, 0, 0.2], [1, 0, 0, 0], 5, "world")
    with pytest.raises(ValueError, match="pose in frame 'world', expected 'panda_link0'"):
        cdr.parse_pose_in(raw, cv.DEFAULT_FRAME)
    stamp, pos, quat = cdr.parse_pose_in(cdr.pose_cdr([0.3, 0, 0.2], [1, 0, 0, 0], 5, cv.DEFAULT_FRAME),
                                       cv.DEFAULT_FRAME)
    assert stamp == 5 and pos.tolist() == [0.3, 0, 0.2] and quat.tolist() == [1, 0, 0, 0]

# --------------------------------------------------------------------------- joint states


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 9).flatmap(lambda n: st.tuples(*(st.lists(finite, min_size=n, max_size=n),) * 3)), stamps)
def test_joint_state_round_trip(arrays: tuple[list[float], ...], ns: int) -> None:
    pos, vel, eff = (np.array(a) for a in arrays)
    names = [f"j{i}" for i in range(len(pos))]
    msg = cv.joint_state_to_msg(names, pos, vel, eff, stamp_ns=ns)
    for m in (msg, cv.from_cdr(cv.to_cdr(msg), type(msg))):
        n, p, v, e = cv.msg_to_joint_state(m)
        assert n == names
        np.testing.assert_array_equal(p, pos)
        np.testing.assert_array_equal(v, vel)
        np.testing.assert_array_equal(e, eff)
        assert cv.ns_from_stamp(m.header.stamp) == ns


def test_joint_state_without_velocity_effort() -> None:
    msg = cv.joint_state_to_msg(["a", "b"], [1.0, 2.0])
    assert len(msg.velocity) == 0 and len(msg.effort) == 0
    names, pos, vel, eff = cv.msg_to_joint_state(msg)
    assert names == ["a", "b"] and pos.tolist() == [1.0, 2.0]
    assert vel.shape == (0,) and eff.shape == (0,)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"names": ["a", "b"], "position": [1.0]}, r"joint position must have shape \(2,\)"),
        ({"names": ["a"], "position": [1.0], "velocity": [1.0, 2.0]}, r"joint velocity must have shape \(1,\)"),
        ({"names": ["a"], "position": [1.0], "effort": [math.nan]}, "joint effort must be finite"),
        ({"names": ["a", "a"], "position": [1.0, 2.0]}, "unique"),
        ({"names": "ab", "position": [1.0, 2.0]}, "single string"),
        ({"names": ["a"], "position": [math.inf]}, "finite"),
    ],
)
def test_joint_state_rejects(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        cv.joint_state_to_msg(**kwargs)


def test_msg_to_joint_state_rejects_length_mismatch() -> None:
    msg = cv.joint_state_to_msg(["a", "b"], [1.0, 2.0])
    msg.name = ["a", "b", "c"]
    with pytest.raises(ValueError, match=r"shape \(3,\)"):
        cv.msg_to_joint_state(msg)


# --------------------------------------------------------------------------- images


@settings(max_examples=30, deadline=None)
@given(hnp.arrays(np.uint8, st.tuples(st.integers(1, 16), st.integers(1, 16), st.just(3))), stamps)
def test_image_round_trip(rgb: np.ndarray, ns: int) -> None:
    msg = cv.image_to_msg(rgb, ns, "gripper_camera")
    h, w, _ = rgb.shape
    assert (msg.height, msg.width, msg.step, msg.encoding) == (h, w, 3 * w, "rgb8")
    for m in (msg, cv.from_cdr(cv.to_cdr(msg), "sensor_msgs/msg/Image")):
        out = cv.msg_to_image(m)
        assert out.dtype == np.uint8 and out.flags.writeable
        np.testing.assert_array_equal(out, rgb)
        assert m.header.frame_id == "gripper_camera"


def test_image_64x64_cdr_size_and_non_contiguous_input() -> None:
    rgb = np.arange(64 * 64 * 3, dtype=np.uint8).reshape(64, 64, 3)
    view = rgb[:, ::-1]  # not C-contiguous: tobytes must still lay it out row-major
    out = cv.msg_to_image(cv.image_to_msg(view, 0, "cam"))
    np.testing.assert_array_equal(out, view)
    assert len(cv.to_cdr(cv.image_to_msg(rgb, 0, "gripper_camera"))) > 64 * 64 * 3


def test_image_with_row_padding() -> None:
    rgb = np.random.default_rng(0).integers(0, 255, (4, 5, 3), dtype=np.uint8)
    msg = cv.image_to_msg(rgb, 0, "cam")
    padded = np.zeros((4, 16), dtype=np.uint8)
    padded[:, :15] = rgb.reshape(4, 15)
    msg.step = 16
    msg.data = padded.tobytes()
    np.testing.assert_array_equal(cv.msg_to_image(msg), rgb)


@pytest.mark.parametrize(
    ("arr", "match"),
    [
        (np.zeros((8, 8, 3), dtype=np.float32), "dtype float32"),
        (np.zeros((8, 8), dtype=np.uint8), r"shape \(8, 8\)"),
        (np.zeros((8, 8, 4), dtype=np.uint8), r"shape \(8, 8, 4\)"),
        (np.zeros((0, 8, 3), dtype=np.uint8), r"shape \(0, 8, 3\)"),
    ],
)
def test_image_rejects(arr: np.ndarray, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        cv.image_to_msg(arr, 0, "cam")


def test_image_rejects_list_and_bad_messages() -> None:
    with pytest.raises(ValueError, match="numpy array"):
        cv.image_to_msg([[[0, 0, 0]]], 0, "cam")  # type: ignore[arg-type]
    msg = cv.image_to_msg(np.zeros((2, 2, 3), dtype=np.uint8), 0, "cam")
    msg.encoding = "bgr8"
    with pytest.raises(ValueError, match="rgb8"):
        cv.msg_to_image(msg)
    msg.encoding = "rgb8"
    msg.data = bytes(5)
    with pytest.raises(ValueError, match="5 bytes"):
        cv.msg_to_image(msg)


# --------------------------------------------------------------------------- scalars, lights


@settings(deadline=None)  # the first to_cdr call builds the rosbags typestore
@given(finite)
def test_float64_round_trip(x: float) -> None:
    msg = cv.float64_to_msg(x)
    assert cv.msg_to_float64(msg) == x
    assert cv.msg_to_float64(cv.from_cdr(cv.to_cdr(msg), "std_msgs/msg/Float64")) == x


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, "x", None])
def test_float64_rejects(bad: object) -> None:
    with pytest.raises(ValueError, match="Float64"):
        cv.float64_to_msg(bad)  # type: ignore[arg-type]


@settings(deadline=None)  # the first to_cdr call builds the rosbags typestore
@given(stamps)
def test_clock_round_trip(ns: int) -> None:
    msg = cv.clock_to_msg(ns)
    assert cv.msg_to_clock(cv.from_cdr(cv.to_cdr(msg), "rosgraph_msgs/msg/Clock")) == ns


@settings(deadline=None)  # the first to_cdr call builds the rosbags typestore
@given(st.text(alphabet=st.characters(blacklist_characters="\x00", blacklist_categories=("Cs",))))
def test_string_round_trip(s: str) -> None:
    msg = cv.string_to_msg(s)
    assert cv.msg_to_string(cv.from_cdr(cv.to_cdr(msg), "std_msgs/msg/String")) == s


def test_string_rejects_non_str_and_nul() -> None:
    with pytest.raises(ValueError, match="str"):
        cv.string_to_msg(3)  # type: ignore[arg-type]
    # a NUL would silently truncate the string on the wire
    with pytest.raises(ValueError, match="NUL"):
        cv.string_to_msg("A\x00B")
    with pytest.raises(ValueError, match="UTF-8"):
        cv.string_to_msg("\ud800")
    with pytest.raises(ValueError, match="NUL"):
        cv.pose_to_msg([0, 0, 0], [0, 0, 0, 1], 0, frame_id="a\x00")


@pytest.mark.parametrize(("bulb", "led"), [(False, False), (True, False), (False, True), (True, True)])
def test_lights_round_trip(bulb: bool, led: bool) -> None:
    msg = cv.lights_to_msg(bulb, led, 7)
    assert list(msg.name) == ["lightbulb", "led"]
    assert list(msg.position) == [float(bulb), float(led)]
    assert cv.msg_to_lights(cv.from_cdr(cv.to_cdr(msg), T.TOPIC_TYPES[T.SCENE_LIGHTS])) == {
        "lightbulb": bulb,
        "led": led,
    }


def test_lights_by_name_and_missing_name() -> None:
    swapped = cv.joint_state_to_msg(["led", "lightbulb"], [1.0, 0.0])
    assert cv.msg_to_lights(swapped) == {"lightbulb": False, "led": True}
    with pytest.raises(ValueError, match="led"):
        cv.msg_to_lights(cv.joint_state_to_msg(["lightbulb"], [1.0]))


# --------------------------------------------------------------------------- CDR


def test_cdr_pose_size_and_errors() -> None:
    msg = cv.pose_to_msg([1, 2, 3], [0, 0, 0, 1], 1)
    data = cv.to_cdr(msg)
    assert isinstance(data, bytes) and len(data) == 84  # DESIGN.md: PoseStamped is 84 B
    with pytest.raises(ValueError, match="PoseStamped"):
        cv.from_cdr(data[:10], "geometry_msgs/msg/PoseStamped")
    with pytest.raises(ValueError, match="rclpy message"):
        cv.to_cdr("not a message")


def test_msg_to_accepts_rosbags_dataclasses() -> None:
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    rgb = np.random.default_rng(1).integers(0, 255, (3, 4, 3), dtype=np.uint8)
    img = store.deserialize_cdr(cv.to_cdr(cv.image_to_msg(rgb, 9, "cam")), "sensor_msgs/msg/Image")
    np.testing.assert_array_equal(cv.msg_to_image(img), rgb)
    pose = store.deserialize_cdr(cv.to_cdr(cv.pose_to_msg([1, 2, 3], [0, 1, 0, 0], 9)), "geometry_msgs/msg/PoseStamped")
    p, q = cv.msg_to_pose(pose)
    assert p.tolist() == [1, 2, 3] and q.tolist() == [0, 1, 0, 0]
    js = store.deserialize_cdr(cv.to_cdr(cv.lights_to_msg(True, False, 0)), "sensor_msgs/msg/JointState")
    assert cv.msg_to_lights(js) == {"lightbulb": True, "led": False}


def _contract_samples() -> list[tuple[str, object]]:
    from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension

    delta = Float64MultiArray()
    delta.layout.dim = [MultiArrayDimension(label="component", size=2, stride=6)]
    delta.data = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6]
    status = DiagnosticStatus(level=b"\x01", name="A", message="running", values=[KeyValue(key="step", value="3")])
    return [
        ("sensor_msgs/msg/JointState", cv.lights_to_msg(True, False, 0)),
        ("sensor_msgs/msg/JointState", cv.joint_state_to_msg([], [])),
        ("sensor_msgs/msg/JointState", cv.joint_state_to_msg(["a"], [1.0], [2.0], [3.0], 5)),
        ("std_msgs/msg/Float64MultiArray", Float64MultiArray()),
        ("std_msgs/msg/Float64MultiArray", delta),
        ("diagnostic_msgs/msg/DiagnosticStatus", status),
        ("diagnostic_msgs/msg/DiagnosticStatus", DiagnosticStatus()),
        ("geometry_msgs/msg/PoseStamped", cv.pose_to_msg([1, 2, 3], [0, 0, 0, 1], 5)),
        ("sensor_msgs/msg/Image", cv.image_to_msg(np.zeros((64, 64, 3), np.uint8), 1, "gripper_camera")),
        ("std_msgs/msg/String", cv.string_to_msg("")),
        ("std_msgs/msg/Float64", cv.float64_to_msg(0.5)),
        ("rosgraph_msgs/msg/Clock", cv.clock_to_msg(3)),
    ]


@pytest.mark.parametrize(("typename", "msg"), _contract_samples())
def test_to_cdr_is_exact_length_and_rosbags_reads_it(typename: str, msg: object) -> None:
    """rclpy's serialize_message overshoots (empty float64[]); to_cdr must not."""
    from rclpy.serialization import serialize_message
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    data = cv.to_cdr(msg)
    assert len(data) == 4 + store.get_msgdef(typename).getsize_cdr(0, msg, store)
    assert len(data) <= len(serialize_message(msg))
    store.deserialize_cdr(data, typename)  # strict about trailing bytes
    assert cv.from_cdr(data, typename) == msg


def test_to_cdr_lights_matches_dds_length() -> None:
    # 76 B is what a raw DDS subscription receives for this message (measured);
    # serialize_message alone returns 84 B with 8 uninitialised bytes at the end.
    assert len(cv.to_cdr(cv.lights_to_msg(True, False, 0))) == 76
