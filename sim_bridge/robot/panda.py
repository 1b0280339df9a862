"""Franka Panda (from pybullet_data) with a Cartesian pose-target controller.

The controller solves IK for the grasp-target frame (between the fingertips) with
PyBullet's null-space solver pulled toward a rest posture, then drives the arm
joints with position control for the substeps of one control step.
"""

from __future__ import annotations

import logging
import os
import re
import tempfile
from dataclasses import dataclass

import numpy as np
import pybullet_data

from sim_bridge.robot.frames import DOWN_QUAT_XYZW  # noqa: F401 (re-exported: the controller's default)
from skillgraph.errors import PoseTargetError

log = logging.getLogger(__name__)

ARM_JOINTS = (0, 1, 2, 3, 4, 5, 6)
FINGER_JOINTS = (9, 10)
EE_LINK = 11  # panda_grasptarget: the point between the fingertips
HAND_LINK = 8
ARM_JOINT_NAMES = tuple(f"panda_joint{i}" for i in range(1, 8))
FINGER_JOINT_NAMES = ("panda_finger_joint1", "panda_finger_joint2")
JOINT_NAMES = ARM_JOINT_NAMES + FINGER_JOINT_NAMES

# Null-space rest posture: elbow up, gripper pointing down in front of the robot.
REST_POSTURE = np.array([0.0, -0.35, 0.0, -2.3, 0.0, 1.95, 0.785])
ARM_FORCES_N = np.array([87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0]) * 2.0
FINGER_FORCE_N = 40.0
MAX_GRIPPER_WIDTH_M = 0.08

# Workspace box for pose targets (base frame). Targets outside are clamped with a warning:
# the box keeps the hand over the table and out of the robot's own base.
WORKSPACE_LOW_M = np.array([0.15, -0.60, 0.005])
WORKSPACE_HIGH_M = np.array([0.80, 0.60, 0.65])
QUAT_NORM_TOLERANCE = 1e-3  # |q| further than this from 1 is renormalised with a warning


@dataclass(frozen=True)
class PoseTarget:
    """A validated pose target: position (m) and unit quaternion (x, y, z, w)."""

    position: np.ndarray
    quat_xyzw: np.ndarray
    clamped: bool = False
    renormalised: bool = False


def validate_pose_target(position, quat_xyzw, where: str = "pose target", warn: bool = True) -> PoseTarget:
    """Check a pose target; raise PoseTargetError or return a clamped/normalised copy.

    * NaN/inf anywhere, wrong shapes or a quaternion of (near) zero norm: PoseTargetError.
    * A quaternion whose norm is off 1 by more than QUAT_NORM_TOLERANCE: renormalised, warned.
    * A position outside [WORKSPACE_LOW_M, WORKSPACE_HIGH_M]: clamped onto the box, warned.

    ``warn=False`` leaves the warning to the caller (the world rate-limits it).
    """
    pos = np.asarray(position, dtype=float)
    quat = np.asarray(quat_xyzw, dtype=float)
    if pos.shape != (3,):
        raise PoseTargetError(f"{where}: position must have shape (3,), got {pos.shape}")
    if quat.shape != (4,):
        raise PoseTargetError(f"{where}: quaternion must have shape (4,) in (x, y, z, w) order, got {quat.shape}")
    if not np.all(np.isfinite(pos)):
        raise PoseTargetError(f"{where}: position has NaN/inf: {pos.tolist()}")
    if not np.all(np.isfinite(quat)):
        raise PoseTargetError(f"{where}: quaternion has NaN/inf: {quat.tolist()}")
    norm = float(np.linalg.norm(quat))
    if norm < 1e-6:
        raise PoseTargetError(f"{where}: quaternion has zero norm: {quat.tolist()}")
    renormalised = abs(norm - 1.0) > QUAT_NORM_TOLERANCE
    if renormalised and warn:
        log.warning("%s: quaternion norm %.6f is not 1, renormalised", where, norm)
    quat = quat / norm
    clamped_pos = np.clip(pos, WORKSPACE_LOW_M, WORKSPACE_HIGH_M)
    clamped = bool(np.any(clamped_pos != pos))
    if clamped and warn:
        log.warning("%s: position %s outside the workspace box, clamped to %s", where, pos.round(4).tolist(),
                    clamped_pos.round(4).tolist())
    return PoseTarget(clamped_pos, quat, clamped, renormalised)


def _load_low_poly_panda(client, base_position, flags) -> int:
    """Load the Panda with its collision meshes as visuals.

    The shipped visual meshes are ~10 MB of triangles; the TinyRenderer's cost grows
    with them (a 64x64 gripper image took ~15 ms). The collision meshes look the same
    from a 64x64 camera and render several times faster.
    """
    root = os.path.join(pybullet_data.getDataPath(), "franka_panda")
    with open(os.path.join(root, "panda.urdf")) as f:
        text = f.read()
    text = text.replace("package://meshes/visual/", "package://meshes/collision/")
    text = re.sub(r"package://", root + "/", text)
    fd, path = tempfile.mkstemp(suffix=".urdf", prefix="skillgraph_panda_")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
        return client.loadURDF(path, basePosition=base_position, useFixedBase=True, flags=flags)
    finally:
        os.unlink(path)


class PandaArm:
    """The arm inside one PyBullet client: IK, joint control, state readout."""

    def __init__(self, client, base_position=(0.0, 0.0, 0.0), detailed_meshes: bool = False) -> None:
        self._p = client
        self._p.setAdditionalSearchPath(pybullet_data.getDataPath())
        flags = self._p.URDF_USE_SELF_COLLISION_EXCLUDE_ALL_PARENTS
        if detailed_meshes:
            self.body = self._p.loadURDF("franka_panda/panda.urdf", basePosition=base_position,
                                         useFixedBase=True, flags=flags)
        else:
            self.body = _load_low_poly_panda(self._p, base_position, flags)
        infos = [self._p.getJointInfo(self.body, j) for j in ARM_JOINTS + FINGER_JOINTS]
        self._lower = np.array([i[8] for i in infos])
        self._upper = np.array([i[9] for i in infos])
        self._ranges = self._upper - self._lower
        self._rest_full = np.concatenate([REST_POSTURE, [0.0, 0.0]])
        for j in FINGER_JOINTS:
            # Grippy fingertips so hooked and pushed handles do not slip out.
            self._p.changeDynamics(self.body, j, lateralFriction=1.5)
        self.gripper_width_m = 0.0

    # -- state --------------------------------------------------------------------------
    def ee_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Grasp-target position (m) and orientation (x, y, z, w) in the base frame."""
        st = self._p.getLinkState(self.body, EE_LINK, computeForwardKinematics=True)
        return np.array(st[4]), np.array(st[5])

    def hand_pose(self) -> tuple[np.ndarray, np.ndarray]:
        st = self._p.getLinkState(self.body, HAND_LINK, computeForwardKinematics=True)
        return np.array(st[4]), np.array(st[5])

    def joint_state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Positions (rad, m for fingers), velocities, applied torques of the 9 joints."""
        states = self._p.getJointStates(self.body, ARM_JOINTS + FINGER_JOINTS)
        pos = np.array([s[0] for s in states])
        vel = np.array([s[1] for s in states])
        eff = np.array([s[3] for s in states])
        return pos, vel, eff

    # -- commands -----------------------------------------------------------------------
    def solve_ik(self, position: np.ndarray, quat_xyzw: np.ndarray) -> np.ndarray:
        q = self._p.calculateInverseKinematics(
            self.body, EE_LINK, position.tolist(), quat_xyzw.tolist(),
            lowerLimits=self._lower.tolist(), upperLimits=self._upper.tolist(),
            jointRanges=self._ranges.tolist(), restPoses=self._rest_full.tolist(),
            maxNumIterations=30, residualThreshold=1e-4,
        )
        return np.clip(np.array(q[:7]), self._lower[:7], self._upper[:7])

    def command(self, target: PoseTarget, gripper_width_m: float) -> None:
        """Set joint targets for the coming substeps from a validated pose target."""
        q = self.solve_ik(target.position, target.quat_xyzw)
        self._p.setJointMotorControlArray(
            self.body, ARM_JOINTS, self._p.POSITION_CONTROL, targetPositions=q.tolist(),
            forces=ARM_FORCES_N.tolist(),
        )
        self.set_gripper(gripper_width_m)

    def set_gripper(self, width_m: float) -> None:
        self.gripper_width_m = float(np.clip(width_m, 0.0, MAX_GRIPPER_WIDTH_M))
        half = self.gripper_width_m / 2.0
        self._p.setJointMotorControlArray(
            self.body, FINGER_JOINTS, self._p.POSITION_CONTROL, targetPositions=[half, half],
            forces=[FINGER_FORCE_N, FINGER_FORCE_N],
        )

    def reset_to_pose(self, position: np.ndarray, quat_xyzw: np.ndarray, gripper_width_m: float,
                      iterations: int = 12, tolerance_m: float = 1e-3) -> float:
        """Teleport the arm so the grasp target sits at the pose; return the residual (m)."""
        half = float(np.clip(gripper_width_m, 0.0, MAX_GRIPPER_WIDTH_M)) / 2.0
        for j in FINGER_JOINTS:  # first: the null-space IK sees the fingers too
            self._p.resetJointState(self.body, j, half, 0.0)
        q = REST_POSTURE.copy()
        err = np.inf
        for _ in range(iterations):
            for j, qj in zip(ARM_JOINTS, q, strict=True):
                self._p.resetJointState(self.body, j, float(qj), 0.0)
            pos, _ = self.ee_pose()
            err = float(np.linalg.norm(pos - position))
            if err < tolerance_m:
                break
            q = self.solve_ik(position, quat_xyzw)
        # Hold the reset posture until the first command arrives.
        q_now = self.joint_state()[0][:7]
        self._p.setJointMotorControlArray(
            self.body, ARM_JOINTS, self._p.POSITION_CONTROL, targetPositions=q_now.tolist(),
            forces=ARM_FORCES_N.tolist(),
        )
        self.set_gripper(gripper_width_m)
        return err
