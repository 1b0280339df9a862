"""The Panda's URDF for viewers (``/robot_description``), with its two cameras.

RViz and Foxglove draw a robot from its URDF plus the transform of every link. The sim
bridge publishes this URDF on ``/robot_description`` (std_msgs/String, latched: what
robot_state_publisher publishes) and, computed from it (:mod:`skillgraph.bags.tf`), the
transforms of its moving joints on ``/tf`` every control step and of its fixed joints on
``/tf_static`` once; ``skillgraph-bag tf`` computes the same offline for a bag without them.

Each camera is two links: ``<camera>_link`` (REP 103 body frame: x forward, y left, z up),
fixed where the sim renders from (:mod:`sim_bridge.robot.cameras`), and under it
``<camera>_optical_frame`` (z forward, x right, y down), the frame id of the camera's
images and CameraInfo. The gripper camera hangs from ``panda_hand``, the static camera
from ``panda_link0``.

Meshes are ``package://skillgraph/meshes/panda/...`` URIs: the package installs the
pybullet_data meshes the sim loads there (``setup.py``: ``share/skillgraph/meshes/panda``),
and ROS tools resolve ``package://`` through the ament index. PyBullet loads its own copy
of the URDF (:mod:`sim_bridge.robot.panda`), not this text. The root link is
``panda_link0``, the base frame of every pose.
"""

from __future__ import annotations

import functools
import math
import os
import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pybullet_data

from sim_bridge.robot.cameras import (
    GRIPPER_CAMERA,
    TABLETOP_STATIC_CAMERA,
    CameraSpec,
    gripper_camera_in_hand,
    static_camera_in_base,
)
from skillgraph.wire.topics import BASE_FRAME, GRIPPER_CAMERA_FRAME, STATIC_CAMERA_FRAME

__all__ = ["CAMERAS", "Camera", "MESH_SHARE", "MESH_URI", "OPTICAL_RPY", "mesh_source", "mesh_uris", "package_file",
           "panda_urdf"]

# Where setup.py installs the meshes, under share/skillgraph, and the URI prefix naming them.
MESH_SHARE = "meshes/panda"
MESH_URI = f"package://skillgraph/{MESH_SHARE}/"
# The optical frame in its camera link (REP 103): z forward = link x, x right = -link y, y down = -link z.
OPTICAL_RPY = (-math.pi / 2, 0.0, -math.pi / 2)


@dataclass(frozen=True)
class Camera:
    """One of the robot's cameras: its links, what it renders (the tabletop world's spec) and
    its pose in ``parent`` (position, optical rotation)."""

    link: str
    parent: str
    optical_frame: str
    spec: CameraSpec
    pose: Callable[[], tuple[np.ndarray, np.ndarray]]


CAMERAS = (Camera("gripper_camera_link", "panda_hand", GRIPPER_CAMERA_FRAME, GRIPPER_CAMERA, gripper_camera_in_hand),
           Camera("static_camera_link", BASE_FRAME, STATIC_CAMERA_FRAME, TABLETOP_STATIC_CAMERA,
                  static_camera_in_base))
_PANDA_DIR = Path(pybullet_data.getDataPath()) / "franka_panda"


def _rpy_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """URDF rpy (fixed axes x, y, z): Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr, cp, sp, cy, sy = (math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch),
                              math.cos(yaw), math.sin(yaw))
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def _matrix_rpy(r: np.ndarray) -> tuple[float, float, float]:
    """The URDF rpy of a rotation matrix (roll 0 at gimbal lock, pitch +-pi/2)."""
    sp = float(np.clip(-r[2, 0], -1.0, 1.0))
    if abs(sp) < 1.0 - 1e-12:
        return math.atan2(r[2, 1], r[2, 2]), math.asin(sp), math.atan2(r[1, 0], r[0, 0])
    return 0.0, math.copysign(math.pi / 2, sp), math.atan2(-r[0, 1], r[1, 1])


def _numbers(values) -> str:
    # Rounding noise (1e-17 of a zero roll) would read as a real angle.
    return " ".join(repr(float(v) if abs(v) > 1e-15 else 0.0) for v in values)


def _fixed_joint(name: str, parent: str, child: str, xyz, rpy) -> str:
    return (f'  <link name="{child}"/>\n  <joint name="{name}" type="fixed">\n    <parent link="{parent}"/>\n'
            f'    <child link="{child}"/>\n    <origin xyz="{_numbers(xyz)}" rpy="{_numbers(rpy)}"/>\n  </joint>\n')


def _camera_links() -> str:
    out = []
    to_optical = _rpy_matrix(*OPTICAL_RPY)
    for cam in CAMERAS:
        position, optical_rotation = cam.pose()
        name = cam.link.removesuffix("_link")
        out.append(_fixed_joint(f"{name}_joint", cam.parent, cam.link, position,
                                _matrix_rpy(optical_rotation @ to_optical.T)))
        out.append(_fixed_joint(f"{name}_optical_joint", cam.link, cam.optical_frame, (0.0, 0.0, 0.0), OPTICAL_RPY))
    return "".join(out)


@functools.lru_cache(maxsize=1)
def panda_urdf() -> str:
    """The Panda's URDF text: meshes as ``package://skillgraph/...`` URIs, the cameras' links added."""
    text = (_PANDA_DIR / "panda.urdf").read_text()
    text = text.replace("package://meshes/", MESH_URI)
    end = text.rindex("</robot>")
    return text[:end] + _camera_links() + text[end:]


def mesh_uris(urdf: str) -> list[str]:
    """Every mesh ``filename`` a URDF names, in order."""
    return re.findall(r'<mesh\s+filename="([^"]+)"', urdf)


def mesh_source(uri: str) -> Path | None:
    """The pybullet_data file a ``package://skillgraph/meshes/panda/...`` URI was installed from
    (the same bytes), or None for another URI: for a viewer on a machine with no install."""
    if not uri.startswith(MESH_URI):
        return None
    rest = uri[len(MESH_URI):]
    if not rest or ".." in rest.split("/") or os.path.isabs(rest):
        return None
    path = _PANDA_DIR / (rest if rest == "LICENSE.txt" else f"meshes/{rest}")
    return path if path.is_file() else None


def package_file(uri: str) -> Path | None:
    """The file a ``package://<pkg>/<path>`` URI names: in ``<pkg>``'s share folder of the first
    prefix on ``AMENT_PREFIX_PATH`` whose ament index has ``<pkg>`` (as ROS tools resolve it);
    with no such prefix, for this package's meshes, the pybullet_data file they are installed
    from (a checkout with no install). None for anything else, a path leaving the share folder
    among it."""
    m = re.fullmatch(r"package://([A-Za-z0-9_]+)/(.+)", uri)
    if m is None or ".." in m[2].split("/") or m[2].startswith("/"):
        return None
    for prefix in filter(None, os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)):
        if (Path(prefix) / "share" / "ament_index" / "resource_index" / "packages" / m[1]).is_file():
            path = Path(prefix) / "share" / m[1] / m[2]
            return path if path.is_file() else None
    return mesh_source(uri)
