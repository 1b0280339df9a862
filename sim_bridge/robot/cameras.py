"""Gripper camera (on the hand) and static camera, rendered only when asked for."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class CameraSpec:
    width: int
    height: int
    fov_deg: float
    near_m: float = 0.01
    far_m: float = 2.0


GRIPPER_CAMERA = CameraSpec(64, 64, fov_deg=75.0)
STATIC_CAMERA = CameraSpec(200, 200, fov_deg=55.0)
# The tabletop's static camera is for people (videos, reports), not for learning: wider, and
# from the robot's right so that the drawer, button, lever, slider and the lights all show
# (from behind the robot, as before, the arm hid the desk for most of a task).
TABLETOP_STATIC_CAMERA = CameraSpec(320, 240, fov_deg=55.0)

# Gripper camera pose in the hand frame: beside the fingers, looking along the fingers (+z).
_GRIPPER_EYE_IN_HAND = np.array([0.06, 0.0, 0.01])
_STATIC_EYE = (0.30, -1.05, 1.05)  # above, to the robot's right, looking across the desk
_STATIC_TARGET = (0.52, 0.08, 0.10)


def _rotation(client, quat_xyzw) -> np.ndarray:
    return np.array(client.getMatrixFromQuaternion(list(quat_xyzw))).reshape(3, 3)


def render(client, spec: CameraSpec, view: list[float]) -> np.ndarray:
    """Render with the TinyRenderer (works headless); returns (H, W, 3) uint8 RGB."""
    proj = client.computeProjectionMatrixFOV(spec.fov_deg, spec.width / spec.height, spec.near_m, spec.far_m)
    _, _, rgba, _, _ = client.getCameraImage(
        spec.width, spec.height, viewMatrix=view, projectionMatrix=proj,
        renderer=client.ER_TINY_RENDERER, flags=client.ER_NO_SEGMENTATION_MASK,
    )
    return np.asarray(rgba, dtype=np.uint8).reshape(spec.height, spec.width, 4)[:, :, :3].copy()


def gripper_view(client, hand_position, hand_quat_xyzw) -> list[float]:
    rot = _rotation(client, hand_quat_xyzw)
    eye = np.asarray(hand_position) + rot @ _GRIPPER_EYE_IN_HAND
    target = eye + rot @ np.array([0.0, 0.0, 0.25])
    up = rot @ np.array([1.0, 0.0, 0.0])
    return client.computeViewMatrix(eye.tolist(), target.tolist(), up.tolist())


def static_view(client) -> list[float]:
    return client.computeViewMatrix(_STATIC_EYE, _STATIC_TARGET, (0.0, 0.0, 1.0))
