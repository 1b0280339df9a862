"""The hand-packed TFMessage and CameraInfo CDR (``msgs_py.frames_cdr``) are the bytes rclpy writes.

Byte for byte but for alignment padding (Fast CDR leaves what was in its buffer there, the
packers write zeros); rclpy reads the packed bytes back as the very message it built, and
rosbags (what bags and Foxglove read with) decodes them to the same values.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from geometry_msgs.msg import TransformStamped
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import CameraInfo
from tf2_msgs.msg import TFMessage

from msgs_py.convert import ConversionError
from msgs_py.frames_cdr import CameraInfoPacker, TfPacker
from skillgraph.bags.typestore import typestore

STAMP_NS = 1_234_567_890_123
# Frame names of every length mod 4 and 8, so every padding case of the layout comes up.
EDGES = [("panda_link0", "panda_link1"), ("a", "bc"), ("abc", "d"), ("", "e" * 7), ("base", "static_camera_link")]


def _same_but_padding(ours: bytes, theirs: bytes) -> bool:
    return len(ours) == len(theirs) and all(o == 0 for o, r in zip(ours, theirs, strict=True) if o != r)


def _values(n: int) -> list[tuple[float, ...]]:
    rng = np.random.default_rng(3)
    out = []
    for _ in range(n):
        q = rng.normal(size=4)
        out.append((*rng.normal(size=3).tolist(), *(q / np.linalg.norm(q)).tolist()))
    return out


def _tf_message(edges, values) -> TFMessage:
    msg = TFMessage()
    for (parent, child), v in zip(edges, values, strict=True):
        t = TransformStamped()
        t.header.stamp.sec, t.header.stamp.nanosec = divmod(STAMP_NS, 1_000_000_000)
        t.header.frame_id, t.child_frame_id = parent, child
        tr, r = t.transform.translation, t.transform.rotation
        tr.x, tr.y, tr.z, r.x, r.y, r.z, r.w = v
        msg.transforms.append(t)
    return msg


@pytest.mark.parametrize("n", [0, 1, 2, len(EDGES)])
def test_a_packed_tf_message_is_the_one_rclpy_serialises(n: int) -> None:
    edges, values = EDGES[:n], _values(n)
    ours, msg = TfPacker(edges).pack(STAMP_NS, values), _tf_message(EDGES[:n], values)
    assert _same_but_padding(ours, serialize_message(msg))
    assert deserialize_message(ours, TFMessage) == msg
    decoded = typestore().deserialize_cdr(ours, "tf2_msgs/msg/TFMessage")
    assert [(t.header.frame_id, t.child_frame_id) for t in decoded.transforms] == edges
    for t, v in zip(decoded.transforms, values, strict=True):
        tr, r = t.transform.translation, t.transform.rotation
        assert (tr.x, tr.y, tr.z, r.x, r.y, r.z, r.w) == v
        assert (t.header.stamp.sec, t.header.stamp.nanosec) == divmod(STAMP_NS, 1_000_000_000)


def test_the_tf_packer_refuses_what_is_no_transform() -> None:
    packer = TfPacker(EDGES[:2])
    good = _values(2)
    with pytest.raises(ConversionError, match="2 transforms of 7"):
        packer.pack(STAMP_NS, good[:1])
    with pytest.raises(ConversionError, match="2 transforms of 7"):
        packer.pack(STAMP_NS, [good[0], good[1][:6]])
    with pytest.raises(ConversionError, match="finite"):
        packer.pack(STAMP_NS, [good[0], (math.nan, *good[1][1:])])
    with pytest.raises(ConversionError, match="stamp_ns"):
        packer.pack(-1, good)


def test_a_packed_camera_info_is_the_one_rclpy_serialises() -> None:
    packer = CameraInfoPacker("gripper_camera_optical_frame", 64, 48, 41.7, 41.7, 31.5, 23.5)
    msg = CameraInfo()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(STAMP_NS, 1_000_000_000)
    msg.header.frame_id = "gripper_camera_optical_frame"
    msg.width, msg.height, msg.distortion_model, msg.d = 64, 48, "plumb_bob", [0.0] * 5
    msg.k = [41.7, 0.0, 31.5, 0.0, 41.7, 23.5, 0.0, 0.0, 1.0]
    msg.r = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    msg.p = [41.7, 0.0, 31.5, 0.0, 0.0, 41.7, 23.5, 0.0, 0.0, 0.0, 1.0, 0.0]
    for stamp in (0, STAMP_NS):  # only the stamp changes: the rest is packed once
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
        ours = packer.pack(stamp)
        assert _same_but_padding(ours, serialize_message(msg))
        assert deserialize_message(ours, CameraInfo) == msg
    decoded = typestore().deserialize_cdr(ours, "sensor_msgs/msg/CameraInfo")
    assert decoded.header.frame_id == "gripper_camera_optical_frame" and (decoded.width, decoded.height) == (64, 48)
    assert decoded.k.tolist() == list(msg.k) and decoded.p.tolist() == list(msg.p)


def test_the_camera_info_packer_refuses_bad_intrinsics() -> None:
    with pytest.raises(ConversionError, match="intrinsics"):
        CameraInfoPacker("c", 64, 64, 0.0, 1.0, 31.5, 31.5)
    with pytest.raises(ConversionError, match="intrinsics"):
        CameraInfoPacker("c", 64, 64, math.inf, 1.0, 31.5, 31.5)
    with pytest.raises(ConversionError, match="stamp_ns"):
        CameraInfoPacker("c", 64, 64, 40.0, 40.0, 31.5, 31.5).pack(True)
