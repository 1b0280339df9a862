"""CDR bytes of tf2_msgs/TFMessage and sensor_msgs/CameraInfo: the sim bridge's frames.

The sim bridge publishes ``/tf`` every control step and a CameraInfo with every image, on
the lockstep loop's critical path; as :mod:`msgs_py.cdr` does for the state messages, these
pack the ROS 2 CDR bytes (XCDR1, little endian, as rmw_fastrtps writes them, padding zero)
with ``struct`` instead of building rclpy message objects. A publisher's frame names never
change, so its messages' layout is fixed but for the stamp and the numbers: :class:`TfPacker`
and :class:`CameraInfoPacker` work it out once. rclpy and rosbags decode these bytes to the
message rclpy itself builds (tests/unit/test_frames_cdr.py).
"""

from __future__ import annotations

import itertools
import math
import struct
from collections.abc import Sequence

from msgs_py.convert import ConversionError, _check_ns
from msgs_py.typed_cdr import CdrWriter

__all__ = ["CameraInfoPacker", "TfPacker"]

_ENCAPSULATION = b"\x00\x01\x00\x00"  # CDR little endian, no options
_NS_PER_S = 1_000_000_000
_STAMP = struct.Struct("<iI")


def _string(s: str) -> bytes:
    raw = s.encode("utf-8") + b"\x00"
    return struct.pack("<I", len(raw)) + raw


class TfPacker:
    """tf2_msgs/TFMessage CDR of one TransformStamped per (parent, child) edge, all with one stamp."""

    def __init__(self, edges: Sequence[tuple[str, str]]) -> None:
        self.edges = tuple(edges)
        fmt, off = ["<I"], 4  # the sequence length; ``off`` counts from the CDR body's start
        self._blocks = []
        for parent, child in self.edges:
            frame, child_frame = _string(parent), _string(child)
            for size, field in ((4, "iI"), (4, f"{len(frame)}s"), (4, f"{len(child_frame)}s"), (8, "7d")):
                pad = -off % size
                fmt.append("x" * pad + field)
                off += pad + struct.calcsize("<" + field)
            self._blocks.append((frame, child_frame))
        self._struct = struct.Struct("".join(fmt))

    def pack(self, stamp_ns: int, values: Sequence[Sequence[float]]) -> bytes:
        """The message stamped ``stamp_ns``: ``values[i]`` is edge i's translation x, y, z and
        rotation quaternion x, y, z, w (finite; ConversionError otherwise)."""
        sec, nanosec = divmod(_check_ns(stamp_ns), _NS_PER_S)
        if len(values) != len(self._blocks) or any(len(v) != 7 for v in values):
            raise ConversionError(f"TFMessage: {len(self._blocks)} transforms of 7 numbers expected, got "
                                  f"{[len(v) for v in values]}")
        if not all(map(math.isfinite, itertools.chain.from_iterable(values))):
            raise ConversionError(f"TFMessage: transforms must be finite, got {[list(v) for v in values]}")
        args: list[object] = [len(self._blocks)]
        for (frame, child_frame), v in zip(self._blocks, values, strict=True):
            args += (sec, nanosec, frame, child_frame, *v)
        return _ENCAPSULATION + self._struct.pack(*args)


class CameraInfoPacker:
    """sensor_msgs/CameraInfo CDR of an undistorted pinhole camera (``plumb_bob``, D all zero,
    R identity, P = [K | 0]) in ``frame_id``; only the stamp changes from message to message."""

    def __init__(self, frame_id: str, width: int, height: int, fx: float, fy: float, cx: float, cy: float) -> None:
        values = (fx, fy, cx, cy)
        if not all(math.isfinite(v) for v in values) or fx <= 0 or fy <= 0 or width <= 0 or height <= 0:
            raise ConversionError(f"camera info: bad intrinsics {values} for {width}x{height}")
        self.k = (fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0)
        self.p = (fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0)
        w = CdrWriter()
        w.header(0, frame_id)
        for size in (height, width):
            w.prim("u32", size)
        w.string("plumb_bob")
        w.prim("u32", 5)  # d: 5 zeros, the plumb_bob model's length
        for value in (0.0,) * 5 + self.k + (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0) + self.p:
            w.prim("f64", value)
        for _ in range(6):  # binning x, y; roi x_offset, y_offset, height, width: all 0
            w.prim("u32", 0)
        w.boolean(False)  # roi.do_rectify
        # Everything after the stamp: the stamp is 8 bytes at the body's start, so the rest
        # keeps its alignment whatever the stamp.
        self._tail = w.bytes()[4 + _STAMP.size:]

    def pack(self, stamp_ns: int) -> bytes:
        """The message stamped ``stamp_ns``."""
        return _ENCAPSULATION + _STAMP.pack(*divmod(_check_ns(stamp_ns), _NS_PER_S)) + self._tail
