"""Gripper camera (on the hand) and static camera, rendered only when asked for.

Besides rendering: where each camera sits as a REP 103 optical frame (z forward, x right, y
down; :func:`gripper_camera_in_hand`, :func:`static_camera_in_base`, from the very constants the
views are built from) and its pinhole intrinsics (:meth:`CameraSpec.pinhole`), which the
robot description and the cameras' CameraInfo publish.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class CameraSpec:
    width: int
    height: int
    fov_deg: float
    near_m: float = 0.01
    far_m: float = 2.0

    def pinhole(self) -> tuple[float, float, float, float]:
        """(fx, fy, cx, cy) in pixels of the rendered image (pixel (0, 0)'s centre at 0, 0, as
        ROS and OpenCV count): ``fov_deg`` is the vertical field of view
        (``computeProjectionMatrixFOV``), pixels are square. The principal point is where
        :func:`render` draws a point on the optical axis: (W/2, H/2 - 1), half a pixel right of
        and above the ideal centre ((W-1)/2, (H-1)/2) -- TinyRenderer's rasterisation, measured
        (tests/unit/test_urdf_frames.py renders points and projects them with these)."""
        f = self.height / 2.0 / math.tan(math.radians(self.fov_deg) / 2.0)
        return f, f, self.width / 2.0, self.height / 2.0 - 1.0


GRIPPER_CAMERA = CameraSpec(64, 64, fov_deg=75.0)
STATIC_CAMERA = CameraSpec(200, 200, fov_deg=55.0)
# The tabletop's static camera is for people (videos, reports), not for learning: wider, and
# from the robot's right so that the drawer, button, lever, slider and the lights all show
# (from behind the robot, as before, the arm hid the desk for most of a task).
TABLETOP_STATIC_CAMERA = CameraSpec(320, 240, fov_deg=55.0)

# Gripper camera pose in the hand frame: beside the fingers, looking along the fingers (+z),
# the image's up along the hand's +x.
_GRIPPER_EYE_IN_HAND = np.array([0.06, 0.0, 0.01])
_GRIPPER_FORWARD_IN_HAND = np.array([0.0, 0.0, 1.0])
_GRIPPER_UP_IN_HAND = np.array([1.0, 0.0, 0.0])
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
    target = eye + rot @ (0.25 * _GRIPPER_FORWARD_IN_HAND)
    up = rot @ _GRIPPER_UP_IN_HAND
    return client.computeViewMatrix(eye.tolist(), target.tolist(), up.tolist())


def static_view(client) -> list[float]:
    return client.computeViewMatrix(_STATIC_EYE, _STATIC_TARGET, (0.0, 0.0, 1.0))


def optical_rotation(forward, up) -> np.ndarray:
    """The REP 103 optical frame of a camera looking along ``forward`` with ``up`` up in its image,
    as ``computeViewMatrix`` (gluLookAt) builds the view: columns x right, y down, z forward."""
    f = np.asarray(forward, dtype=float) / np.linalg.norm(forward)
    right = np.cross(f, np.asarray(up, dtype=float))
    right /= np.linalg.norm(right)
    return np.column_stack([right, -np.cross(right, f), f])


def gripper_camera_in_hand() -> tuple[np.ndarray, np.ndarray]:
    """(position, optical rotation) of the gripper camera in the ``panda_hand`` frame."""
    return _GRIPPER_EYE_IN_HAND.copy(), optical_rotation(_GRIPPER_FORWARD_IN_HAND, _GRIPPER_UP_IN_HAND)


def static_camera_in_base() -> tuple[np.ndarray, np.ndarray]:
    """(position, optical rotation) of the tabletop's static camera in the robot base frame
    (``panda_link0``, which the tabletop puts at the world origin)."""
    eye = np.array(_STATIC_EYE)
    return eye, optical_rotation(np.array(_STATIC_TARGET) - eye, (0.0, 0.0, 1.0))
