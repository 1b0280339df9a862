"""A URDF's link transforms from joint positions (:class:`UrdfKinematics`), and ``/tf`` for a
bag from its ``/joint_states`` (:func:`add_tf`) -- no ROS used here.

Foxglove and RViz place a URDF's links from ``/tf`` and ``/tf_static``. The live sim bridge
publishes both through :class:`UrdfKinematics` (``ros_nodes.runtime.frames``); for a bag
recorded without them, :func:`add_tf` writes a copy with every message as it was, plus what
the sim bridge would have published: one ``tf2_msgs/msg/TFMessage`` on ``/tf`` per
``/joint_states`` message (the moving joints of the bag's own ``/robot_description``:
revolute, continuous, prismatic, as robot_state_publisher computes them) and one on
``/tf_static`` (its fixed joints). A viewer then draws the robot as it moved.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, cast

import numpy as np
from rosbags.highlevel import AnyReader
from rosbags.interfaces import ConnectionExtRosbag2

from skillgraph.bags.rosbag import BagWriter, bag_custom_data, check_bag_chunks
from skillgraph.bags.typestore import typestore
from skillgraph.errors import BagError, SkillgraphError
from skillgraph.wire import topics as tn
from skillgraph.wire.qos import offered_qos

if TYPE_CHECKING:
    from rosbags.typesys.store import Msg, Typestore
    from rosbags.typesys.stores.ros2_jazzy import sensor_msgs__msg__JointState as JointState
    from rosbags.typesys.stores.ros2_jazzy import std_msgs__msg__String as String

__all__ = ["TF_TYPE", "LinkTransform", "UrdfKinematics", "Values", "add_tf", "tf_message_cdr"]

TF_TYPE = "tf2_msgs/msg/TFMessage"


@dataclass(frozen=True)
class LinkTransform:
    """The pose of ``child`` in ``parent`` (one URDF joint), translation in m, quaternion x, y, z, w."""

    parent: str
    child: str
    translation: tuple[float, float, float]
    rotation_xyzw: tuple[float, float, float, float]


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    x1, y1, z1, w1 = a
    x2, y2, z2, w2 = b
    return np.array([w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2, w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
                     w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2, w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2])


def _rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    u, w = q[:3], q[3]
    return v + 2.0 * np.cross(u, np.cross(u, v) + w * v)


def _rpy_quat(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """URDF rpy (fixed axes x, y, z): R = Rz(yaw) Ry(pitch) Rx(roll), as x, y, z, w."""
    cr, sr, cp, sp, cy, sy = (np.cos(roll / 2), np.sin(roll / 2), np.cos(pitch / 2), np.sin(pitch / 2),
                              np.cos(yaw / 2), np.sin(yaw / 2))
    return np.array([sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
                     cr * cp * sy - sr * sp * cy, cr * cp * cy + sr * sp * sy])


def _floats(text: str | None, n: int, default: float, where: str) -> np.ndarray:
    if text is None:
        return np.full(n, default)
    try:
        values = np.array([float(v) for v in text.split()])
    except ValueError:
        raise BagError(f"robot description: {where} {text!r} is not {n} numbers") from None
    if values.shape != (n,) or not np.all(np.isfinite(values)):
        raise BagError(f"robot description: {where} {text!r} is not {n} finite numbers")
    return values


@dataclass(frozen=True)
class _Joint:
    name: str
    kind: str
    parent: str
    child: str
    xyz: np.ndarray
    quat: np.ndarray
    axis: np.ndarray


Values = tuple[float, float, float, float, float, float, float]  # translation x, y, z; rotation x, y, z, w


class UrdfKinematics:
    """Parent-to-child transforms of a URDF's joints for given joint positions.

    The split robot_state_publisher makes: a ``fixed`` joint's transform never changes
    (:meth:`static_transforms`, for ``/tf_static``); the moving joints' (revolute, continuous,
    prismatic: :meth:`moving_transforms`, for ``/tf``) follow the joint positions. The live
    sim bridge and ``skillgraph-bag tf`` both compute through this class, so they agree.
    """

    def __init__(self, urdf: str) -> None:
        try:
            root = ET.fromstring(urdf)
        except ET.ParseError as exc:
            raise BagError(f"robot description is not valid URDF XML: {exc}") from None
        self.joints: list[_Joint] = []
        for j in root.iter("joint"):
            name, kind = j.get("name", "?"), j.get("type", "")
            if kind not in ("revolute", "continuous", "prismatic", "fixed"):
                raise BagError(f"robot description: joint {name} has type {kind!r}, not revolute, continuous, "
                               "prismatic or fixed")
            parent, child = j.find("parent"), j.find("child")
            if parent is None or child is None:
                raise BagError(f"robot description: joint {name} lacks its parent or child link")
            origin, axis = j.find("origin"), j.find("axis")
            xyz = _floats(origin.get("xyz") if origin is not None else None, 3, 0.0, f"joint {name} origin xyz")
            rpy = _floats(origin.get("rpy") if origin is not None else None, 3, 0.0, f"joint {name} origin rpy")
            ax = _floats(axis.get("xyz") if axis is not None else "1 0 0", 3, 0.0, f"joint {name} axis")
            norm = np.linalg.norm(ax)
            if kind != "fixed" and norm == 0:
                raise BagError(f"robot description: joint {name} has a zero axis")
            self.joints.append(_Joint(name, kind, parent.get("link", ""), child.get("link", ""), xyz,
                                      _rpy_quat(*rpy), ax / (norm or 1.0)))
        self.moving = [j for j in self.joints if j.kind != "fixed"]
        self.fixed = [j for j in self.joints if j.kind == "fixed"]
        # Plain floats per moving joint: the sim bridge computes these every control step, and
        # numpy's per-call overhead on 3- and 4-vectors would cost more than the arithmetic.
        self._terms = [(j.kind == "prismatic", *(float(v) for v in j.xyz), *(float(v) for v in j.quat),
                        *(float(v) for v in (_rotate(j.quat, j.axis) if j.kind == "prismatic" else j.axis)))
                       for j in self.moving]
        self._q = [0.0] * len(self.moving)  # the moving joints' last positions
        self._slots: dict[tuple[str, ...], list[int]] = {}

    def static_transforms(self) -> list[LinkTransform]:
        """The fixed joints' transforms, in URDF order."""
        return [LinkTransform(j.parent, j.child, (float(j.xyz[0]), float(j.xyz[1]), float(j.xyz[2])),
                              (float(j.quat[0]), float(j.quat[1]), float(j.quat[2]), float(j.quat[3])))
                for j in self.fixed]

    def moving_values(self, names: Iterable[str], positions: Iterable[float]) -> list[Values]:
        """The moving joints' transforms as 7 floats each, in the order of :attr:`moving`;
        joints not named keep their last value (0 at first), as does a non-finite position."""
        self._set(names, positions)
        out = []
        for (prismatic, tx, ty, tz, ox, oy, oz, ow, ax, ay, az), q in zip(self._terms, self._q, strict=True):
            if prismatic:  # the rotated axis times q (rotation is linear)
                out.append((tx + ax * q, ty + ay * q, tz + az * q, ox, oy, oz, ow))
                continue
            s, c = math.sin(q / 2), math.cos(q / 2)
            bx, by, bz = ax * s, ay * s, az * s
            out.append((tx, ty, tz, ow * bx + ox * c + oy * bz - oz * by, ow * by - ox * bz + oy * c + oz * bx,
                        ow * bz + ox * by - oy * bx + oz * c, ow * c - ox * bx - oy * by - oz * bz))
        return out

    def moving_transforms(self, names: Iterable[str], positions: Iterable[float]) -> list[LinkTransform]:
        """:meth:`moving_values` as LinkTransforms."""
        return [LinkTransform(j.parent, j.child, v[:3], v[3:])
                for j, v in zip(self.moving, self.moving_values(names, positions), strict=True)]

    def transforms(self, names: Iterable[str], positions: Iterable[float]) -> list[LinkTransform]:
        """Every joint's transform, fixed ones included, in URDF order."""
        by_child = {t.child: t for t in [*self.static_transforms(), *self.moving_transforms(names, positions)]}
        return [by_child[j.child] for j in self.joints]

    def _set(self, names: Iterable[str], positions: Iterable[float]) -> None:
        names = tuple(names)
        slots = self._slots.get(names)
        if slots is None:  # where each name's position goes, once per name list (a publisher's is fixed)
            if len(self._slots) >= 64:  # a stranger's ever-new name lists do not grow this without bound
                self._slots.clear()
            index = {j.name: i for i, j in enumerate(self.moving)}
            slots = self._slots.setdefault(names, [index.get(n, -1) for n in names])
        values = positions.tolist() if isinstance(positions, np.ndarray) else list(positions)
        # strict=False: a JointState may leave ``position`` empty (only velocities or efforts)
        for i, value in zip(slots, values, strict=False):
            if i >= 0 and math.isfinite(value):
                self._q[i] = float(value)


def _tf_message(store: Typestore, transforms: Iterable[LinkTransform], stamp: Msg) -> object:
    Header = store.types["std_msgs/msg/Header"]
    Transform = store.types["geometry_msgs/msg/Transform"]
    TransformStamped = store.types["geometry_msgs/msg/TransformStamped"]
    Vector3 = store.types["geometry_msgs/msg/Vector3"]
    Quaternion = store.types["geometry_msgs/msg/Quaternion"]
    TFMessage = store.types[TF_TYPE]
    return TFMessage(transforms=[
        TransformStamped(header=Header(stamp=stamp, frame_id=t.parent), child_frame_id=t.child,
                         transform=Transform(translation=Vector3(*t.translation),
                                             rotation=Quaternion(*t.rotation_xyzw)))
        for t in transforms])


def tf_message_cdr(store: Typestore, transforms: list[LinkTransform], sec: int, nanosec: int) -> bytes:
    """One ``tf2_msgs/msg/TFMessage`` of ``transforms`` stamped (sec, nanosec), CDR-encoded
    (what a live viewer gets: ``ros_nodes.foxglove_node``)."""
    stamp = store.types["builtin_interfaces/msg/Time"](sec=int(sec), nanosec=int(nanosec))
    return bytes(store.serialize_cdr(_tf_message(store, transforms, stamp), TF_TYPE))


def add_tf(src: str | Path, dst: str | Path, *, overwrite: bool = False) -> int:
    """Write ``dst``: the bag ``src`` with ``/tf`` and ``/tf_static`` computed from its ``/joint_states``.

    What the live sim bridge publishes: per ``/joint_states`` message one ``/tf`` of the
    URDF's moving joints, stamped as the joint state and logged at its log time; before the
    first, one ``/tf_static`` of its fixed joints (the cameras' among them), stamped and
    logged as that first joint state. Returns the number of ``/tf`` messages written.
    BagError names the bag when it cannot be read, has no ``/joint_states``, or already holds
    a ``/tf`` or ``/tf_static`` topic (a recording of the live ones).
    """
    src, dst = Path(src), Path(dst)
    if src.resolve() == dst.resolve():
        raise BagError(f"{dst}: the output must be a new bag, not the input")
    store = typestore()
    n_tf = 0
    check_bag_chunks(src)  # before rosbags decompresses a chunk whole
    try:
        with AnyReader([src]) as reader:
            topics = {c.topic: c for c in reader.connections}
            if tn.JOINT_STATES not in topics:
                raise BagError(f"bag {src} has no {tn.JOINT_STATES}: nothing to compute /tf from")
            for topic in (tn.TF, tn.TF_STATIC):
                if topic in topics:
                    raise BagError(f"bag {src} already has {topic}")
            if tn.ROBOT_DESCRIPTION not in topics:
                raise BagError(f"bag {src} has no {tn.ROBOT_DESCRIPTION}: no URDF to compute /tf with")
            desc = [cast("String", reader.deserialize(raw, c.msgtype)).data
                    for c, _, raw in reader.messages(connections=[topics[tn.ROBOT_DESCRIPTION]])]
            kin = UrdfKinematics(desc[-1])
            with BagWriter(dst, overwrite=overwrite, compress=True) as out:
                for c in reader.connections:
                    if c.topic not in out.topics:
                        # rosbag2's ext; a ROS 1 bag's has no QoS: its AttributeError is a BagError below
                        out.add_topic(c.topic, c.msgtype, cast(ConnectionExtRosbag2, c.ext).offered_qos_profiles)
                out.add_topic(tn.TF, TF_TYPE, offered_qos(tn.TF))
                out.add_topic(tn.TF_STATIC, TF_TYPE, offered_qos(tn.TF_STATIC))
                for conn, log_ns, raw in reader.messages():
                    out.write(conn.topic, log_ns, raw)
                    if conn.topic != tn.JOINT_STATES:
                        continue
                    js = cast("JointState", reader.deserialize(raw, conn.msgtype))
                    if n_tf == 0:
                        static = _tf_message(store, kin.static_transforms(), js.header.stamp)
                        out.write(tn.TF_STATIC, log_ns, store.serialize_cdr(static, TF_TYPE))
                    tf = _tf_message(store, kin.moving_transforms(list(js.name), js.position), js.header.stamp)
                    out.write(tn.TF, log_ns, store.serialize_cdr(tf, TF_TYPE))
                    n_tf += 1
                for key, value in bag_custom_data(src).items():
                    out.set_metadata(key, value)
    except SkillgraphError:  # BagError, an existing output
        raise
    except Exception as exc:  # noqa: BLE001 - any reader failure is reported with the bag's name
        raise BagError(f"cannot read bag {src}: {type(exc).__name__}: {exc}") from exc
    return n_tf
