"""Write SSP rollouts as a rosbag2 bag the trainer can learn from later (``--from-bags``).

The layout is ``skillgraph.sacngmm.rollout_bag``'s (read there): per decision the observation
(``/ee_pose`` + ``/gripper_camera/image_raw``), the published delta and a
``/refiner/transition`` status. Stamps are synthetic and strictly increasing (one
macro-step period per record), so every observation has its own log time and the
reader finds it by stamp; transitions are read back in the order they were written,
which is the order the online collector added them to its buffer.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from msgs_py import convert, qos, skill_msgs
from msgs_py import topics as T
from skillgraph.bags.rosbag import BagWriter
from skillgraph.sacngmm.rollout_bag import ROLLOUT_TOPICS, TRANSITION_NAME, transition_values
from skillgraph.seeding import versions
from skillgraph.wire.topics import BASE_FRAME, GRIPPER_CAMERA_FRAME as CAMERA_FRAME

RECORD_PERIOD_NS = 16 * 1_000_000_000 // 30  # one macro-step of simulated time per record


class RolloutBagWriter:
    """``with RolloutBagWriter(path, meta) as w: s = w.observation(obs); ...; w.transition(...)``."""

    def __init__(self, path: str | Path, meta: Mapping[str, Any], overwrite: bool = False) -> None:
        self._bag = BagWriter(path, overwrite=overwrite, compress=True)
        self._meta = dict(meta)
        self._t = 0

    @property
    def path(self) -> Path:
        return self._bag.path

    def __enter__(self) -> "RolloutBagWriter":
        self._bag.open()
        for topic in ROLLOUT_TOPICS:
            self._bag.add_topic(topic, T.TOPIC_TYPES[topic], offered_qos=qos.offered_qos(topic))
        for key, value in {**self._meta, "generator": "skillgraph-train (SSP rollouts)",
                           "versions": json.dumps(versions())}.items():
            self._bag.set_metadata(key, value if isinstance(value, str) else json.dumps(value))
        return self

    def __exit__(self, *exc: object) -> None:
        self._bag.close()

    def _stamp(self) -> int:
        self._t += RECORD_PERIOD_NS
        return self._t

    def observation(self, ee_pose: np.ndarray, image: np.ndarray) -> int:
        """Record one observation (float32 pose (7,), uint8 image); returns its stamp."""
        t = self._stamp()
        pose = np.asarray(ee_pose, np.float64)
        self._bag.write(T.EE_POSE, t, convert.to_cdr(convert.pose_to_msg(pose[:3], pose[3:], t, BASE_FRAME)))
        self._bag.write(T.GRIPPER_IMAGE, t, convert.to_cdr(convert.image_to_msg(image, t, CAMERA_FRAME)))
        return t

    def transition(self, *, delta: np.ndarray, **values: Any) -> None:
        """Record the delta taken in the observation at ``obs_stamp_ns`` and what followed
        (keywords: those of ``skillgraph.sacngmm.rollout_bag.transition_values``)."""
        t = self._stamp()
        vals = transition_values(**values)
        self._bag.write(T.PARAM_DELTA, t, convert.to_cdr(
            skill_msgs.delta_to_msg(values["skill"], delta, values["obs_stamp_ns"])))
        status = skill_msgs.status_to_msg(TRANSITION_NAME, skill_msgs.STATUS_OK, "decision", vals)
        self._bag.write(T.REFINER_TRANSITION, t, convert.to_cdr(status))
