"""The Panda's URDF for viewers (``/robot_description``) and its link transforms (``/tf``).

RViz and Foxglove draw a robot from its URDF plus the transform of every link. The sim
bridge publishes the URDF on ``/robot_description`` (std_msgs/String, latched: what
robot_state_publisher publishes) and the joint positions on ``/joint_states``; on a full
ROS install ``robot_state_publisher`` turns those into ``/tf`` live. The Jazzy wheels on
PyPI lack ``tf2_msgs``, so the graph cannot publish ``/tf`` itself; for bags,
``skillgraph-bag tf`` computes it offline with :class:`PandaKinematics` (the same URDF in
a PyBullet client of its own) and writes it as ``tf2_msgs/msg/TFMessage``.

Mesh paths are ``file://`` URIs of the pybullet_data install on this machine (the URDF's
``package://meshes/...`` names a ROS package that does not exist here), so a viewer on the
same machine finds them. The root link is ``panda_link0``, the base frame of every pose.
"""

from __future__ import annotations

import functools
import os
import re
from dataclasses import dataclass

import numpy as np
import pybullet_data

from sim_bridge.robot.quiet import c_output_silenced

__all__ = ["LinkTransform", "PandaKinematics", "panda_urdf"]


@functools.lru_cache(maxsize=1)
def panda_urdf() -> str:
    """The Panda's URDF text with mesh paths as ``file://`` URIs of this machine's pybullet_data."""
    root = os.path.join(pybullet_data.getDataPath(), "franka_panda")
    with open(os.path.join(root, "panda.urdf")) as f:
        text = f.read()
    return re.sub(r"package://", "file://" + root + "/", text)


@dataclass(frozen=True)
class LinkTransform:
    """The pose of ``child`` in ``parent`` (one URDF joint), translation in m, quaternion x, y, z, w."""

    parent: str
    child: str
    translation: tuple[float, float, float]
    rotation_xyzw: tuple[float, float, float, float]


class PandaKinematics:
    """Forward kinematics of the Panda's URDF in a DIRECT PyBullet client of its own."""

    def __init__(self) -> None:
        with c_output_silenced(("stdout", "stderr")):
            import pybullet
            from pybullet_utils.bullet_client import BulletClient

            self._p = BulletClient(connection_mode=pybullet.DIRECT)
        self._p.setAdditionalSearchPath(pybullet_data.getDataPath())
        self._body = self._p.loadURDF("franka_panda/panda.urdf", useFixedBase=True)
        self._joint_index: dict[str, int] = {}
        self._edges: list[tuple[str, str, int, int]] = []  # (parent link, child link, parent index, child index)
        base = self._p.getBodyInfo(self._body)[0].decode()
        names = {-1: base}
        for j in range(self._p.getNumJoints(self._body)):
            info = self._p.getJointInfo(self._body, j)
            names[j] = info[12].decode()
            self._joint_index[info[1].decode()] = j
        for j in range(self._p.getNumJoints(self._body)):
            parent = self._p.getJointInfo(self._body, j)[16]
            self._edges.append((names[parent], names[j], parent, j))
        self.base_link = base
        self.links = tuple(names[j] for j in sorted(names))

    def close(self) -> None:
        self._p.disconnect()

    def _link_pose(self, index: int) -> tuple[np.ndarray, np.ndarray]:
        if index == -1:
            # PyBullet's base pose is its centre of mass: undo the inertial offset to get the link frame.
            com_pos, com_quat = self._p.getBasePositionAndOrientation(self._body)
            local_pos, local_quat = self._p.getDynamicsInfo(self._body, -1)[3:5]
            inv_pos, inv_quat = self._p.invertTransform(local_pos, local_quat)
            pos, quat = self._p.multiplyTransforms(com_pos, com_quat, inv_pos, inv_quat)
        else:
            state = self._p.getLinkState(self._body, index, computeForwardKinematics=True)
            pos, quat = state[4], state[5]  # the URDF link frame, not the centre of mass
        return np.asarray(pos), np.asarray(quat)

    def transforms(self, names: list[str] | tuple[str, ...], positions) -> list[LinkTransform]:
        """Parent-to-child transforms of every joint of the URDF for these joint positions.

        ``names``/``positions`` as in a sensor_msgs/JointState; names the URDF lacks are
        ignored, joints not named keep their last value (0 at first). The sim bridge's
        /joint_states names :data:`sim_bridge.robot.panda.JOINT_NAMES`.
        """
        for name, q in zip(names, positions):
            j = self._joint_index.get(name)
            if j is not None and np.isfinite(q):
                self._p.resetJointState(self._body, j, float(q))
        out = []
        for parent, child, pi, ci in self._edges:
            ppos, pquat = self._link_pose(pi)
            cpos, cquat = self._link_pose(ci)
            inv_pos, inv_quat = self._p.invertTransform(ppos.tolist(), pquat.tolist())
            pos, quat = self._p.multiplyTransforms(inv_pos, inv_quat, cpos.tolist(), cquat.tolist())
            out.append(LinkTransform(parent, child, tuple(float(v) for v in pos), tuple(float(v) for v in quat)))
        return out

