"""Write SSP rollouts as a rosbag2 bag the trainer can learn from later (``--from-bags``).

The layout is ``skillgraph.sacngmm.rollout_bag``'s (read there): per decision the observation
(``/ee_pose`` + ``/gripper_camera/image_raw``), the published ``ParamDelta`` and a
``RefinerTransition``. Stamps are synthetic and strictly increasing (one
macro-step period per record), so every observation has its own log time and the
reader finds it by stamp; transitions are read back in the order they were written,
which is the order the online collector added them to its buffer.

ROS-free: the messages are rosbags' dataclasses, serialised with the shared Jazzy
typestore (``skillgraph.bags.typestore``); the CDR bytes are those the rclpy side
(``msgs_py.convert.to_cdr``) gives for the same messages (a test compares them).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from contextlib import ExitStack
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np

from skillgraph.bags.rosbag import BagWriter
from skillgraph.bags.typestore import typestore
from skillgraph.errors import SkillgraphError
from skillgraph.sacngmm.rollout_bag import ROLLOUT_TOPICS, transition_fields
from skillgraph.seeding import versions
from skillgraph.skills.refinement import N_FIELDS
from skillgraph.wire import topics as tn
from skillgraph.wire.delta import flat_delta
from skillgraph.wire.qos import offered_qos
from skillgraph.wire.topics import BASE_FRAME, GRIPPER_CAMERA_FRAME

__all__ = ["RECORD_PERIOD_NS", "RolloutBagWriter", "RolloutRecordError", "delta_msg", "image_msg", "pose_msg",
           "transition_msg"]

RECORD_PERIOD_NS = 16 * 1_000_000_000 // 30  # one macro-step (16 control steps at 30 Hz) per record
_NS_PER_S = 1_000_000_000
_QUAT_NORM_TOL = 1e-3  # as msgs_py.convert: absorbs float32 round-off from the sim


class RolloutRecordError(SkillgraphError, ValueError):
    """An observation that cannot be recorded (shape, dtype, NaN/inf, non-unit quaternion)."""


def _time(stamp_ns: int) -> Any:
    sec, nanosec = divmod(int(stamp_ns), _NS_PER_S)
    return typestore().types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec)


def _header(stamp_ns: int, frame_id: str) -> Any:
    return typestore().types["std_msgs/msg/Header"](stamp=_time(stamp_ns), frame_id=frame_id)


def pose_msg(ee_pose: np.ndarray, stamp_ns: int, frame_id: str = BASE_FRAME) -> Any:
    """geometry_msgs/PoseStamped (rosbags) from a pose (7,): position in metres, unit quaternion (x, y, z, w)."""
    pose = np.asarray(ee_pose, np.float64)
    if pose.shape != (7,) or not np.all(np.isfinite(pose)):
        raise RolloutRecordError(f"ee_pose must be 7 finite values (x, y, z, qx, qy, qz, qw), got {pose.tolist()}")
    norm = float(np.linalg.norm(pose[3:]))
    if abs(norm - 1.0) > _QUAT_NORM_TOL:
        raise RolloutRecordError(f"ee_pose quaternion {pose[3:].tolist()} is not unit (norm {norm:.6g})")
    ts = typestore().types
    x, y, z, qx, qy, qz, qw = (float(v) for v in pose)
    return ts["geometry_msgs/msg/PoseStamped"](
        header=_header(stamp_ns, frame_id),
        pose=ts["geometry_msgs/msg/Pose"](position=ts["geometry_msgs/msg/Point"](x=x, y=y, z=z),
                                          orientation=ts["geometry_msgs/msg/Quaternion"](x=qx, y=qy, z=qz, w=qw)))


def image_msg(rgb: np.ndarray, stamp_ns: int, frame_id: str = GRIPPER_CAMERA_FRAME) -> Any:
    """sensor_msgs/Image (rosbags; rgb8, row-major, step = 3 W) from an (H, W, 3) uint8 array."""
    if not isinstance(rgb, np.ndarray) or rgb.dtype != np.uint8 or rgb.ndim != 3 or rgb.shape[2] != 3 \
            or 0 in rgb.shape:
        raise RolloutRecordError(f"image must be an (H, W, 3) uint8 array, got "
                                 f"{getattr(rgb, 'dtype', type(rgb).__name__)} {getattr(rgb, 'shape', '')}")
    h, w, _ = rgb.shape
    return typestore().types["sensor_msgs/msg/Image"](
        header=_header(stamp_ns, frame_id), height=int(h), width=int(w), encoding="rgb8", is_bigendian=0,
        step=3 * int(w), data=np.ascontiguousarray(rgb).reshape(-1))


def delta_msg(skill_id: str, delta: np.ndarray, obs_stamp_ns: int) -> Any:
    """skillgraph_interfaces/ParamDelta (rosbags) of a flat delta (K * 10,) for ``skill_id``."""
    d = flat_delta(skill_id, delta)
    return typestore().types[tn.TOPIC_TYPES[tn.PARAM_DELTA]](
        stamp=_time(obs_stamp_ns), skill=skill_id, delta=d, n_components=d.size // N_FIELDS,
        fields_per_component=N_FIELDS)


def transition_msg(fields: Mapping[str, Any]) -> Any:
    """skillgraph_interfaces/RefinerTransition (rosbags) of one decision (``transition_fields``)."""
    f = dict(fields)
    obs, nxt = _time(f.pop("obs_stamp_ns")), _time(f.pop("next_obs_stamp_ns"))
    return typestore().types[tn.TOPIC_TYPES[tn.REFINER_TRANSITION]](obs_stamp=obs, next_obs_stamp=nxt, **f)


def _cdr(msg: Any) -> bytes:
    return bytes(typestore().serialize_cdr(msg, msg.__msgtype__))


class RolloutBagWriter:
    """``with RolloutBagWriter(path, meta) as w: s = w.observation(pose, image); ...; w.transition(...)``."""

    def __init__(self, path: str | Path, meta: Mapping[str, Any], overwrite: bool = False) -> None:
        self._bag = BagWriter(path, overwrite=overwrite, compress=True)
        self._meta = dict(meta)
        self._t = 0

    @property
    def path(self) -> Path:
        return self._bag.path

    def __enter__(self) -> RolloutBagWriter:
        with ExitStack() as undo:
            undo.enter_context(self._bag)  # closed again if the topics or metadata fail
            for topic in ROLLOUT_TOPICS:
                self._bag.add_topic(topic, tn.TOPIC_TYPES[topic], offered_qos=offered_qos(topic))
            for key, value in {**self._meta, "generator": "skillgraph-train (SSP rollouts)",
                               "versions": json.dumps(versions())}.items():
                self._bag.set_metadata(key, value if isinstance(value, str) else json.dumps(value))
            undo.pop_all()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        # BagWriter finishes the bag even after an error: the rollouts so far stay readable.
        self._bag.__exit__(exc_type, exc, tb)

    def _stamp(self) -> int:
        self._t += RECORD_PERIOD_NS
        return self._t

    def observation(self, ee_pose: np.ndarray, image: np.ndarray) -> int:
        """Record one observation (pose (7,) in the base frame, uint8 image (H, W, 3)); returns its stamp in ns."""
        t = self._stamp()
        self._bag.write(tn.EE_POSE, t, _cdr(pose_msg(ee_pose, t)))
        self._bag.write(tn.GRIPPER_IMAGE, t, _cdr(image_msg(image, t)))
        return t

    def transition(self, *, delta: np.ndarray, **values: Any) -> None:
        """Record the delta taken in the observation at ``obs_stamp_ns`` and what followed
        (keywords: those of ``skillgraph.sacngmm.rollout_bag.transition_fields``)."""
        t = self._stamp()
        vals = transition_fields(**values)
        self._bag.write(tn.PARAM_DELTA, t, _cdr(delta_msg(values["skill"], delta, values["obs_stamp_ns"])))
        self._bag.write(tn.REFINER_TRANSITION, t, _cdr(transition_msg(vals)))
