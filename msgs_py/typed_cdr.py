"""CDR bytes of the ``skillgraph_interfaces`` messages on the lockstep loop's critical path.

The sequencer's progress and the refiner's parameter delta go out and come in on every
control step or decision; building rclpy message objects for them costs tens of
microseconds each (see :mod:`msgs_py.cdr`, which does the same for the standard types).
:class:`CdrWriter` and :class:`CdrReader` pack and unpack XCDR1 little endian as
rmw_fastrtps does -- every primitive aligned to its size, counted from the end of the
4-byte encapsulation header -- so rclpy and rosbags decode these bytes to the same message
and these readers read rclpy's bytes (tests/unit/test_typed_cdr.py checks both ways).
Readers check the structure and raise :class:`msgs_py.convert.ConversionError`; values
(bounds, NaN) are the caller's to judge.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

import numpy as np

from msgs_py.convert import ConversionError, _check_ns

__all__ = ["CdrReader", "CdrWriter", "DeltaRecord", "ProgressRecord", "delta_cdr", "parse_delta_cdr",
           "parse_progress_cdr", "progress_cdr"]

_ENCAPSULATION = b"\x00\x01\x00\x00"  # CDR little endian, no options
_NS_PER_S = 1_000_000_000
_MAX_STRING = 1 << 16  # no string of these messages comes near; longer is garbage
_PRIMS = {"i32": struct.Struct("<i"), "u32": struct.Struct("<I"), "i64": struct.Struct("<q"),
          "f64": struct.Struct("<d")}


class CdrWriter:
    """Appends fields to one CDR message in declaration order."""

    def __init__(self) -> None:
        self.buf = bytearray(_ENCAPSULATION)

    def _align(self, n: int) -> None:
        self.buf += b"\x00" * (-(len(self.buf) - 4) % n)

    def prim(self, kind: str, value: float) -> None:
        packer = _PRIMS[kind]
        self._align(packer.size)
        self.buf += packer.pack(value)

    def boolean(self, value: bool) -> None:
        self.buf.append(1 if value else 0)

    def string(self, s: str) -> None:
        raw = s.encode("utf-8") + b"\x00"
        self.prim("u32", len(raw))
        self.buf += raw

    def time(self, ns: int) -> None:
        sec, nanosec = divmod(_check_ns(ns), _NS_PER_S)
        self.prim("i32", sec)
        self.prim("u32", nanosec)

    def header(self, ns: int, frame_id: str = "") -> None:
        self.time(ns)
        self.string(frame_id)

    def f64_seq(self, values: np.ndarray) -> None:
        flat = np.ascontiguousarray(values, dtype="<f8").ravel()
        self.prim("u32", flat.size)
        if flat.size:
            self._align(8)
            self.buf += flat.tobytes()

    def bytes(self) -> bytes:
        return bytes(self.buf)


class CdrReader:
    """Reads fields of one CDR message in declaration order; ConversionError on bad bytes."""

    def __init__(self, data: bytes | memoryview, what: str) -> None:
        self.data, self.what, self.off = data, what, 4
        if len(data) < 4:
            raise ConversionError(f"{what} CDR: {len(data)} bytes, not a message")

    def _align(self, n: int) -> None:
        self.off += -(self.off - 4) % n

    def prim(self, kind: str) -> int | float:
        packer = _PRIMS[kind]
        self._align(packer.size)
        try:
            (value,) = packer.unpack_from(self.data, self.off)
        except struct.error:
            raise ConversionError(f"{self.what} CDR: message ends at byte {len(self.data)}") from None
        self.off += packer.size
        return value

    def boolean(self) -> bool:
        if self.off >= len(self.data):
            raise ConversionError(f"{self.what} CDR: message ends at byte {len(self.data)}")
        value = self.data[self.off]
        self.off += 1
        if value > 1:
            raise ConversionError(f"{self.what} CDR: boolean byte {value} at {self.off - 1}")
        return value == 1

    def string(self) -> str:
        n = int(self.prim("u32"))
        end = self.off + n
        if n == 0 or n > _MAX_STRING or end > len(self.data) or self.data[end - 1] != 0:
            raise ConversionError(f"{self.what} CDR: bad string length {n} at byte {self.off - 4}")
        try:
            text = bytes(self.data[self.off:end - 1]).decode("utf-8")
        except UnicodeDecodeError as exc:
            raise ConversionError(f"{self.what} CDR: a string is not UTF-8: {exc}") from None
        self.off = end
        return text

    def time(self) -> int:
        sec, nanosec = int(self.prim("i32")), int(self.prim("u32"))
        if sec < 0 or nanosec >= _NS_PER_S:
            raise ConversionError(f"{self.what} CDR: invalid stamp sec={sec} nanosec={nanosec}")
        return sec * _NS_PER_S + nanosec

    def header(self) -> tuple[int, str]:
        return self.time(), self.string()

    def f64_seq(self) -> np.ndarray:
        n = int(self.prim("u32"))
        if not n:
            return np.zeros(0)
        self._align(8)
        if self.off + 8 * n > len(self.data):
            raise ConversionError(f"{self.what} CDR: {n} values in {len(self.data)} bytes")
        values = np.frombuffer(self.data, dtype="<f8", count=n, offset=self.off).astype(np.float64)
        self.off += 8 * n
        return values


# --------------------------------------------------------------------------- ParamDelta


@dataclass(frozen=True)
class DeltaRecord:
    """The fields of a ``skillgraph_interfaces/msg/ParamDelta``."""

    stamp_ns: int
    skill: str
    delta: np.ndarray
    n_components: int
    fields_per_component: int


def delta_cdr(d: DeltaRecord) -> bytes:
    w = CdrWriter()
    w.time(d.stamp_ns)
    w.string(d.skill)
    w.f64_seq(d.delta)
    w.prim("u32", d.n_components)
    w.prim("u32", d.fields_per_component)
    return w.bytes()


def parse_delta_cdr(data: bytes | memoryview) -> DeltaRecord:
    r = CdrReader(data, "ParamDelta")
    return DeltaRecord(r.time(), r.string(), r.f64_seq(), int(r.prim("u32")), int(r.prim("u32")))


# --------------------------------------------------------------------------- SequencerProgress


@dataclass(frozen=True)
class ProgressRecord:
    """The fields of a ``skillgraph_interfaces/msg/SequencerProgress`` (frame_id unused)."""

    stamp_ns: int
    task: str
    active_skill: str
    skill_index: int
    skill_count: int
    step: int
    state: str
    ended_skill: str
    ended_success: bool
    entering: bool


def progress_cdr(p: ProgressRecord) -> bytes:
    w = CdrWriter()
    w.header(p.stamp_ns)
    w.string(p.task)
    w.string(p.active_skill)
    w.prim("i32", p.skill_index)
    w.prim("u32", p.skill_count)
    w.prim("u32", p.step)
    w.string(p.state)
    w.string(p.ended_skill)
    w.boolean(p.ended_success)
    w.boolean(p.entering)
    return w.bytes()


def parse_progress_cdr(data: bytes | memoryview) -> ProgressRecord:
    r = CdrReader(data, "SequencerProgress")
    stamp, _ = r.header()
    return ProgressRecord(stamp, r.string(), r.string(), int(r.prim("i32")), int(r.prim("u32")),
                          int(r.prim("u32")), r.string(), r.string(), r.boolean(), r.boolean())
