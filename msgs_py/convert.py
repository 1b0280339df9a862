"""Conversions between numpy arrays and the standard rclpy messages of the contract.

Conventions: positions in metres, quaternions in (x, y, z, w) order (the order of
``geometry_msgs/Quaternion``), stamps as integer nanoseconds of simulated time.
Every converter validates what it is given and raises :class:`ConversionError`
(a ``ValueError``) naming the offending shape, dtype, length or value; nothing
non-finite ever reaches the wire.

The ``msg_to_*`` functions read by attribute only, so they also accept the message
dataclasses that ``rosbags`` deserialises from bags.

CDR helpers (:func:`to_cdr`, :func:`from_cdr`) use ``rclpy.serialization`` and work
without ``rclpy.init()``.
"""

from __future__ import annotations

import array
import functools
import logging
import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Image, JointState
from std_msgs.msg import Float64, String

from msgs_py.topics import LIGHT_NAMES, msg_class
from skillgraph.bags.typestore import typestore
from skillgraph.errors import SkillgraphError
from skillgraph.wire.topics import BASE_FRAME

__all__ = [
    "ConversionError",
    "clock_to_msg",
    "float64_to_msg",
    "from_cdr",
    "image_to_msg",
    "joint_state_to_msg",
    "lights_to_msg",
    "msg_to_clock",
    "msg_to_float64",
    "msg_to_image",
    "msg_to_joint_state",
    "msg_to_lights",
    "msg_to_pose",
    "msg_to_string",
    "ns_from_stamp",
    "pose_to_msg",
    "stamp_from_ns",
    "string_to_msg",
    "to_cdr",
]

logger = logging.getLogger(__name__)

_NS_PER_S = 1_000_000_000
# builtin_interfaces/Time.sec is an int32; the message layer does not check, so we do.
_MAX_STAMP_NS = (2**31 - 1) * _NS_PER_S + _NS_PER_S - 1
# Quaternions on the wire must be unit; this absorbs float32 round-off from the sim.
_QUAT_NORM_TOL = 1e-3
DEFAULT_FRAME = BASE_FRAME


class ConversionError(SkillgraphError, ValueError):
    """A value that cannot be converted to or from a message (shape, dtype, NaN/inf, range)."""


# --------------------------------------------------------------------------- helpers


def _vector(value: Any, length: int, what: str) -> np.ndarray:
    """A finite float64 vector of exactly ``length`` entries, or ConversionError."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ConversionError(f"{what} must be numeric, got {value!r}") from exc
    if arr.shape != (length,):
        raise ConversionError(f"{what} must have shape ({length},), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ConversionError(f"{what} must be finite, got {arr.tolist()}")
    return arr


def _check_quat(q: np.ndarray, what: str) -> None:
    norm = float(np.linalg.norm(q))
    if abs(norm - 1.0) > _QUAT_NORM_TOL:
        raise ConversionError(
            f"{what} must be a unit quaternion (x, y, z, w), got {q.tolist()} with norm {norm:.6g}"
        )


def _check_ns(ns: Any, what: str = "stamp_ns") -> int:
    # bool is an int subclass; a True stamp is certainly a bug.
    if isinstance(ns, bool) or not isinstance(ns, (int, np.integer)):
        raise ConversionError(f"{what} must be an integer number of nanoseconds, got {ns!r}")
    ns = int(ns)
    if not 0 <= ns <= _MAX_STAMP_NS:
        raise ConversionError(f"{what} must be in [0, {_MAX_STAMP_NS}] ns, got {ns}")
    return ns


def _float_array(values: np.ndarray) -> array.array:
    # array.frombytes is the fastest way to fill a float64[] field (no per-element checks).
    out = array.array("d")
    out.frombytes(np.ascontiguousarray(values, dtype=np.float64).tobytes())
    return out


def _text(s: Any, what: str) -> str:
    if not isinstance(s, str):
        raise ConversionError(f"{what} must be a str, got {type(s).__name__} {s!r}")
    # ROS strings are NUL-terminated on the wire: anything after a NUL would be lost.
    if "\x00" in s:
        raise ConversionError(f"{what} must not contain NUL characters, got {s!r}")
    try:
        s.encode("utf-8")  # ROS strings are UTF-8; lone surrogates would fail at serialisation
    except UnicodeEncodeError as exc:
        raise ConversionError(f"{what} is not encodable as UTF-8: {s!r}") from exc
    return s


def _names(names: Sequence[str], what: str) -> list[str]:
    if isinstance(names, str):
        raise ConversionError(f"{what} must be a sequence of strings, not the single string {names!r}")
    out = list(names)
    bad = [n for n in out if not isinstance(n, str) or "\x00" in n]
    if bad:
        raise ConversionError(f"{what} must all be strings without NUL, got {bad!r}")
    if len(set(out)) != len(out):
        raise ConversionError(f"{what} must be unique, got {out!r}")
    return out


# --------------------------------------------------------------------------- stamps


def stamp_from_ns(ns: int) -> Time:
    """builtin_interfaces/Time from integer nanoseconds (0 <= ns < 2**31 s)."""
    ns = _check_ns(ns)
    sec, nanosec = divmod(ns, _NS_PER_S)
    return Time(sec=sec, nanosec=nanosec)


def ns_from_stamp(t: Any) -> int:
    """Integer nanoseconds from a builtin_interfaces/Time (``sec``, ``nanosec``)."""
    sec, nanosec = int(t.sec), int(t.nanosec)
    if sec < 0 or not 0 <= nanosec < _NS_PER_S:
        raise ConversionError(f"invalid stamp sec={sec} nanosec={nanosec}")
    return sec * _NS_PER_S + nanosec


# --------------------------------------------------------------------------- pose


def pose_to_msg(
    position: Any,
    quat_xyzw: Any,
    stamp_ns: int,
    frame_id: str = DEFAULT_FRAME,
) -> PoseStamped:
    """PoseStamped from a position (3,) in metres and a unit quaternion (4,) in (x, y, z, w)."""
    p = _vector(position, 3, "position")
    q = _vector(quat_xyzw, 4, "quat_xyzw")
    _check_quat(q, "quat_xyzw")
    msg = PoseStamped()
    msg.header.stamp = stamp_from_ns(stamp_ns)
    msg.header.frame_id = _text(frame_id, "frame_id")
    # float(): the message layer keeps numpy scalars as-is, which serialise fine but
    # compare and print oddly.
    pos, ori = msg.pose.position, msg.pose.orientation
    pos.x, pos.y, pos.z = float(p[0]), float(p[1]), float(p[2])
    ori.x, ori.y, ori.z, ori.w = float(q[0]), float(q[1]), float(q[2]), float(q[3])
    return msg


def msg_to_pose(msg: Any, frame_id: str | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(position (3,) m, quaternion (4,) x, y, z, w) from a PoseStamped (or a bare Pose); with
    ``frame_id``, a PoseStamped in another frame is refused."""
    if frame_id is not None and msg.header.frame_id != frame_id:
        raise ConversionError(f"pose in frame {msg.header.frame_id!r}, expected {frame_id!r}")
    pose = getattr(msg, "pose", msg)
    pos, ori = pose.position, pose.orientation
    p = _vector([pos.x, pos.y, pos.z], 3, "pose position")
    q = _vector([ori.x, ori.y, ori.z, ori.w], 4, "pose orientation")
    _check_quat(q, "pose orientation")
    return p, q


def base_frame_pose(msg: Any) -> tuple[np.ndarray, np.ndarray]:
    """``msg_to_pose`` of a PoseStamped that must be in the robot's base frame."""
    return msg_to_pose(msg, DEFAULT_FRAME)


# --------------------------------------------------------------------------- joint states


def joint_state_to_msg(
    names: Sequence[str],
    position: Any,
    velocity: Any = None,
    effort: Any = None,
    stamp_ns: int = 0,
) -> JointState:
    """JointState; position (J,) rad or m, velocity/effort (J,) or None (sent empty, per ROS)."""
    names_l = _names(names, "joint names")
    n = len(names_l)
    msg = JointState()
    msg.header.stamp = stamp_from_ns(stamp_ns)
    msg.name = names_l
    msg.position = _float_array(_vector(position, n, "joint position"))
    if velocity is not None:
        msg.velocity = _float_array(_vector(velocity, n, "joint velocity"))
    if effort is not None:
        msg.effort = _float_array(_vector(effort, n, "joint effort"))
    return msg


def msg_to_joint_state(msg: Any) -> tuple[list[str], np.ndarray, np.ndarray, np.ndarray]:
    """(names, position (J,), velocity (J,) or (0,), effort (J,) or (0,)) from a JointState.

    Velocity and effort come back empty when the message left them empty.
    """
    names = _names(msg.name, "joint names")
    n = len(names)
    pos = _vector(np.asarray(msg.position, dtype=np.float64), n, "joint position")
    out = [pos]
    for field in ("velocity", "effort"):
        vals = np.asarray(getattr(msg, field), dtype=np.float64)
        out.append(np.zeros(0) if vals.size == 0 else _vector(vals, n, f"joint {field}"))
    return names, out[0], out[1], out[2]


# --------------------------------------------------------------------------- images


def image_to_msg(rgb: np.ndarray, stamp_ns: int, frame_id: str) -> Image:
    """sensor_msgs/Image (rgb8, row-major, step = 3 W) from an (H, W, 3) uint8 array."""
    if not isinstance(rgb, np.ndarray):
        raise ConversionError(f"image must be a numpy array, got {type(rgb).__name__}")
    if rgb.dtype != np.uint8:
        raise ConversionError(f"image must have dtype uint8, got dtype {rgb.dtype} (shape {rgb.shape})")
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.shape[0] == 0 or rgb.shape[1] == 0:
        raise ConversionError(f"image must have shape (H, W, 3), got shape {rgb.shape}")
    h, w, _ = rgb.shape
    msg = Image()
    msg.header.stamp = stamp_from_ns(stamp_ns)
    msg.header.frame_id = _text(frame_id, "frame_id")
    msg.height, msg.width = int(h), int(w)
    msg.encoding = "rgb8"
    msg.is_bigendian = 0
    msg.step = 3 * int(w)
    # bytes, not the ndarray: assigning an array to .data is ~100x slower (DESIGN.md).
    msg.data = rgb.tobytes()
    return msg


def msg_to_image(msg: Any) -> np.ndarray:
    """(H, W, 3) uint8 writable array from an rgb8 sensor_msgs/Image (row padding dropped)."""
    if msg.encoding != "rgb8":
        raise ConversionError(f"image encoding must be 'rgb8', got {msg.encoding!r}")
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    if h <= 0 or w <= 0 or step < 3 * w:
        raise ConversionError(f"invalid image geometry height={h} width={w} step={step}")
    buf = np.frombuffer(msg.data, dtype=np.uint8)
    if buf.size != h * step:
        raise ConversionError(
            f"image data has {buf.size} bytes, expected height*step = {h}*{step} = {h * step}"
        )
    # copy(): frombuffer is read-only and would alias the message's buffer.
    return buf.reshape(h, step)[:, : 3 * w].reshape(h, w, 3).copy()


# --------------------------------------------------------------------------- scalars


def float64_to_msg(x: float) -> Float64:
    """std_msgs/Float64 from a finite number."""
    try:
        v = float(x)
    except (TypeError, ValueError) as exc:
        raise ConversionError(f"Float64 value must be a number, got {x!r}") from exc
    if not math.isfinite(v):
        raise ConversionError(f"Float64 value must be finite, got {v}")
    return Float64(data=v)


def msg_to_float64(msg: Any) -> float:
    """The finite float carried by a std_msgs/Float64."""
    v = float(msg.data)
    if not math.isfinite(v):
        raise ConversionError(f"Float64 message carries a non-finite value {v}")
    return v


def clock_to_msg(ns: int) -> Clock:
    """rosgraph_msgs/Clock at ``ns`` nanoseconds of simulated time."""
    return Clock(clock=stamp_from_ns(ns))


def msg_to_clock(msg: Any) -> int:
    """Nanoseconds of simulated time from a rosgraph_msgs/Clock."""
    return ns_from_stamp(msg.clock)


def string_to_msg(s: str) -> String:
    """std_msgs/String."""
    return String(data=_text(s, "String value"))


def msg_to_string(msg: Any) -> str:
    """The text of a std_msgs/String."""
    return str(msg.data)


# --------------------------------------------------------------------------- lights


def lights_to_msg(lightbulb: bool, led: bool, stamp_ns: int) -> JointState:
    """/scene/lights JointState: names ('lightbulb', 'led'), positions 1.0 on / 0.0 off."""
    return joint_state_to_msg(
        LIGHT_NAMES, [1.0 if lightbulb else 0.0, 1.0 if led else 0.0], stamp_ns=stamp_ns
    )


def msg_to_lights(msg: Any) -> dict[str, bool]:
    """{'lightbulb': on, 'led': on} from a /scene/lights JointState (looked up by name)."""
    names, pos, _, _ = msg_to_joint_state(msg)
    missing = [n for n in LIGHT_NAMES if n not in names]
    if missing:
        raise ConversionError(f"lights message lacks {missing!r}; it has names {names!r}")
    # > 0.5: the contract sends exactly 0.0/1.0; the threshold only guards round-off.
    return {n: bool(pos[names.index(n)] > 0.5) for n in LIGHT_NAMES}


# --------------------------------------------------------------------------- CDR


@functools.cache
def _cdr_size_fn(cls: type) -> tuple[Any, Any] | None:
    """(rosbags CDR size function, typestore) for an rclpy message class; None if rosbags lacks it.

    The size functions rosbags generates read fields by attribute, so they accept rclpy
    messages as well as rosbags dataclasses.
    """
    typename = f"{cls.__module__.split('.', 1)[0]}/msg/{cls.__name__}"
    store = typestore()
    try:
        msgdef = store.get_msgdef(typename)
    except Exception:  # noqa: BLE001 - any failure just means "cannot trim"
        logger.debug("no rosbags type for %s; CDR of it is not trimmed", typename)
        return None
    return msgdef.getsize_cdr, store


def to_cdr(msg: Any) -> bytes:
    """ROS 2 CDR bytes of an rclpy message (what rosbag2 stores; no rclpy.init needed).

    ``rclpy.serialization.serialize_message`` returns a buffer of Fast CDR's *estimated*
    size, which overshoots for empty float64[] sequences (a JointState without
    velocity/effort, an empty Float64MultiArray) and leaves uninitialised bytes at the
    end. rosbags rejects such messages ("CDR message size mismatch"), so the bytes are
    cut to the exact length, computed by rosbags' size function (~1 us), which is also
    the length a DDS subscriber receives. Padding bytes inside the message are still
    whatever Fast CDR left there; CDR readers ignore them.
    """
    from rclpy.serialization import serialize_message

    if not hasattr(type(msg), "_TYPE_SUPPORT"):
        raise ConversionError(f"to_cdr needs an rclpy message, got {type(msg).__name__}")
    raw = bytes(serialize_message(msg))
    cls: type = type(msg)  # msg is Any: type[Any] is not Hashable to mypy, a plain type is
    sizer = _cdr_size_fn(cls)
    if sizer is not None:
        getsize, store = sizer
        try:
            exact = 4 + int(getsize(0, msg, store))  # 4: the CDR encapsulation header
        except Exception:  # noqa: BLE001 - the size walk duck-types rclpy fields; never fatal
            logger.debug("cannot size %s for trimming", type(msg).__name__, exc_info=True)
        else:
            if exact < len(raw):
                raw = raw[:exact]
    return raw


def from_cdr(data: bytes, msg_type: type | str) -> Any:
    """Deserialise CDR bytes to an rclpy message; ``msg_type`` is a class or 'pkg/msg/Name'."""
    from rclpy.serialization import deserialize_message

    cls = msg_class(msg_type) if isinstance(msg_type, str) else msg_type
    try:
        return deserialize_message(bytes(data), cls)
    except RuntimeError as exc:  # rclpy raises RMWError (a RuntimeError) on malformed bytes
        raise ConversionError(
            f"cannot deserialise {len(data)} bytes as {getattr(cls, '__name__', cls)}: {exc}"
        ) from exc
