"""The box-stacking scene of SAC-Q: a Panda over a table with a red and a green cube.

``StackWorld`` owns one PyBullet client (DIRECT by default, GUI on request) and knows
nothing of Gymnasium; ``stack_env.StackEnv`` drives it with discrete actions.

* Table top at z = 0 (the robot base stands on it), a floor far below so a box knocked
  off the table comes to rest somewhere finite.
* Two 5 cm cubes (0.1 kg, friction 1.0) dropped from a few millimetres onto cells of the
  hand's action grid in a 0.18 m x 0.24 m region in front of the robot, with a small
  jitter, at least ``MIN_SEPARATION_M`` apart, then settled. Cells of the grid, because a
  policy that moves the hand in fixed steps can then centre the gripper on a box.
* The Panda (low-poly meshes) with the gripper pointing down and open above the region.
* Cameras: a static 200x200 view for ``render()`` and a stereo "head" pair (64x64,
  6 cm apart, above the far side of the table looking at the robot), rendered only when
  asked for.

Each reset restores the physics state saved after construction before placing the
boxes, so an episode depends only on its seed, not on the episodes before it.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from sim_bridge.robot.quiet import c_output_silenced

with c_output_silenced(("stdout", "stderr")):
    import pybullet
    from pybullet_utils import bullet_client

from sim_bridge.robot import cameras
from sim_bridge.robot.panda import (
    ARM_FORCES_N,
    ARM_JOINTS,
    DOWN_QUAT_XYZW,
    EE_LINK,
    FINGER_FORCE_N,
    FINGER_JOINTS,
    MAX_GRIPPER_WIDTH_M,
    PandaArm,
)
from sim_bridge.robot.timing import PHYSICS_DT_S
from sim_bridge.stacking.rewards import BOX_SIZE_M

TABLE_TOP_Z_M = 0.0
TABLE_CENTER = (0.45, 0.0, -0.025)
TABLE_SIZE = (0.80, 0.90, 0.05)
FLOOR_Z_M = -0.75

BOX_MASS_KG = 0.1
BOX_FRICTION = 1.0
RED_RGBA = (0.85, 0.15, 0.12, 1.0)
GREEN_RGBA = (0.15, 0.70, 0.20, 1.0)

# The hand's action grid: cell (i, j, k) is GRID_ORIGIN + step * (i, j, k). The grasp point
# at k = 0 sits 5 mm below the centre of a box on the table: fingertips ~8 mm above the top.
GRID_ORIGIN = np.array([0.50, 0.0, 0.02])
# Boxes are dropped on grid cells inside this x, y region (m): 0.41..0.59 x -0.12..0.12 for
# 3 cm steps, i.e. 7 x 9 cells.
BOX_REGION_LOW_M = np.array([0.40, -0.125])
BOX_REGION_HIGH_M = np.array([0.60, 0.125])
MIN_SEPARATION_M = 0.10
BOX_JITTER_M = 0.004  # uniform +- around the cell centre
BOX_YAW_JITTER_RAD = 0.08
DROP_HEIGHT_M = 0.003
SETTLE_SUBSTEPS = 24
_ARM_FORCES = ARM_FORCES_N.tolist()
# Stiffer than PyBullet's default position gain (0.1): a 3 cm move settles to ~1 mm within
# 16 substeps instead of ~32, so an action needs fewer physics steps (0.4 oscillates).
ARM_POSITION_GAIN = 0.3
_ARM_GAINS = [ARM_POSITION_GAIN] * len(ARM_JOINTS)
# Likewise for the fingers: open <-> closed within one action (16 substeps), not three.
FINGER_POSITION_GAIN = 0.3
_FINGER_GAINS = [FINGER_POSITION_GAIN] * len(FINGER_JOINTS)
_FINGER_FORCES = [FINGER_FORCE_N] * len(FINGER_JOINTS)
# Grid position -> arm joint angles, shared by every world of the process (the solve is a
# pure function of the position, see StackWorld.arm_solution).
_IK_CACHE: dict[tuple[float, ...], np.ndarray] = {}

# The "head" faces the robot from across the table: from behind the robot (where the HSR's
# head is) the Panda's own arm hides the cubes.
HEAD_CAMERA = cameras.CameraSpec(64, 64, fov_deg=42.0)
_HEAD_EYE = np.array([1.00, 0.0, 0.55])
_HEAD_TARGET = np.array([0.50, 0.0, 0.04])
_HEAD_BASELINE_M = 0.06
_STATIC_EYE = (0.20, -0.55, 0.42)
_STATIC_TARGET = (0.50, 0.0, 0.05)


@dataclass(frozen=True)
class BoxState:
    position: np.ndarray
    quat_xyzw: np.ndarray
    linear_velocity: np.ndarray


class StackWorld:
    """Panda, table, red and green cube in one PyBullet client."""

    def __init__(self, gui: bool = False, step_m: float = 0.03, box_size_m: float = BOX_SIZE_M) -> None:
        self.step_m = float(step_m)
        self.box_size_m = float(box_size_m)
        mode = pybullet.GUI if gui else pybullet.DIRECT
        with c_output_silenced():
            self._p = bullet_client.BulletClient(connection_mode=mode)
        p = self._p
        # The hot loop calls PyBullet directly: bullet_client wraps every call in a new partial.
        self._step_simulation = functools.partial(pybullet.stepSimulation, physicsClientId=p._client)
        p.setTimeStep(PHYSICS_DT_S)
        p.setGravity(0, 0, -9.81)
        # Deterministic pair order: the same seed gives the same trajectory after restoreState.
        p.setPhysicsEngineParameter(numSolverIterations=50, deterministicOverlappingPairs=1)
        if gui:
            p.configureDebugVisualizer(p.COV_ENABLE_GUI, 0)
            p.resetDebugVisualizerCamera(1.0, 50, -35, [0.5, 0.0, 0.05])
        self.robot = PandaArm(p, detailed_meshes=gui)
        self._couple_fingers()
        self.table = self._static_box(TABLE_CENTER, TABLE_SIZE, (0.75, 0.65, 0.5, 1.0))
        self.floor = self._static_box((0.45, 0.0, FLOOR_Z_M - 0.05), (4.0, 4.0, 0.1), (0.4, 0.4, 0.4, 1.0))
        self.red = self._cube(RED_RGBA, (0.45, -0.1, 0.3))
        self.green = self._cube(GREEN_RGBA, (0.45, 0.1, 0.3))
        self._initial_state = p.saveState()
        # IK runs in a scratch client holding only a Panda (see arm_solution).
        with c_output_silenced():
            self._ik_client = bullet_client.BulletClient(connection_mode=pybullet.DIRECT)
        self._ik_arm = PandaArm(self._ik_client)

    # -- construction -------------------------------------------------------------------
    def _couple_fingers(self) -> None:
        """Gear the two fingers to mirror each other. Two independent finger motors pushing at
        their force limit leave a gripped box free to slide sideways with both fingers (it
        swung 1 cm off-centre on every sideways move); mirrored fingers keep it centred."""
        p, body = self._p, self.robot.body
        c = p.createConstraint(body, FINGER_JOINTS[0], body, FINGER_JOINTS[1], jointType=p.JOINT_GEAR,
                               jointAxis=[1, 0, 0], parentFramePosition=[0, 0, 0], childFramePosition=[0, 0, 0])
        p.changeConstraint(c, gearRatio=-1, erp=0.1, maxForce=50)

    def _static_box(self, center, size, rgba) -> int:
        half = [s / 2.0 for s in size]
        col = self._p.createCollisionShape(self._p.GEOM_BOX, halfExtents=half)
        vis = self._p.createVisualShape(self._p.GEOM_BOX, halfExtents=half, rgbaColor=rgba)
        body = self._p.createMultiBody(0.0, col, vis, basePosition=center)
        self._p.changeDynamics(body, -1, lateralFriction=1.0)
        return body

    def _cube(self, rgba, position) -> int:
        half = [self.box_size_m / 2.0] * 3
        col = self._p.createCollisionShape(self._p.GEOM_BOX, halfExtents=half)
        vis = self._p.createVisualShape(self._p.GEOM_BOX, halfExtents=half, rgbaColor=rgba)
        # Maximal coordinates (a plain rigid body): resting contacts cost half of what a
        # one-link multibody's do, which is most of the physics time of this scene.
        body = self._p.createMultiBody(BOX_MASS_KG, col, vis, basePosition=position, useMaximalCoordinates=True)
        # No rolling/spinning friction: those constraint rows doubled the cost of a physics step.
        self._p.changeDynamics(body, -1, lateralFriction=BOX_FRICTION, restitution=0.0)
        return body

    # -- reset --------------------------------------------------------------------------
    def grid_position(self, cell) -> np.ndarray:
        """The base-frame position of an integer grid cell (i, j, k)."""
        return GRID_ORIGIN + self.step_m * np.asarray(cell, dtype=float)

    def sample_box_cells(self, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """Two distinct (i, j) cells at least MIN_SEPARATION_M apart."""
        lo = np.ceil((BOX_REGION_LOW_M - GRID_ORIGIN[:2]) / self.step_m - 1e-9).astype(int)
        hi = np.floor((BOX_REGION_HIGH_M - GRID_ORIGIN[:2]) / self.step_m + 1e-9).astype(int)
        cells = np.array([(i, j) for i in range(lo[0], hi[0] + 1) for j in range(lo[1], hi[1] + 1)])
        while True:  # most pairs qualify (~85 % for 3 cm steps): a draw or two
            a, b = rng.choice(len(cells), size=2, replace=False)
            if np.linalg.norm(cells[a] - cells[b]) * self.step_m >= MIN_SEPARATION_M:
                return cells[a], cells[b]

    def reset(self, rng: np.random.Generator, hand_cell, gripper_width_m: float = MAX_GRIPPER_WIDTH_M) -> None:
        """Restore the pristine physics, put the hand at ``hand_cell``, drop both boxes, settle."""
        p = self._p
        p.restoreState(self._initial_state)
        green_cell, red_cell = self.sample_box_cells(rng)
        for body, cell in ((self.green, green_cell), (self.red, red_cell)):
            xy = self.grid_position((*cell, 0))[:2] + rng.uniform(-BOX_JITTER_M, BOX_JITTER_M, 2)
            yaw = rng.uniform(-BOX_YAW_JITTER_RAD, BOX_YAW_JITTER_RAD)
            pos = [float(xy[0]), float(xy[1]), TABLE_TOP_Z_M + self.box_size_m / 2.0 + DROP_HEIGHT_M]
            p.resetBasePositionAndOrientation(body, pos, p.getQuaternionFromEuler([0.0, 0.0, yaw]))
            p.resetBaseVelocity(body, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
        q = self.arm_solution(self.grid_position(hand_cell))
        for joint, angle in zip(ARM_JOINTS, q):
            p.resetJointState(self.robot.body, joint, float(angle), 0.0)
        half = float(np.clip(gripper_width_m, 0.0, MAX_GRIPPER_WIDTH_M)) / 2.0
        for joint in FINGER_JOINTS:
            p.resetJointState(self.robot.body, joint, half, 0.0)
        self._command(q, gripper_width_m)
        for _ in range(SETTLE_SUBSTEPS):
            p.stepSimulation()

    # -- stepping -----------------------------------------------------------------------
    def arm_solution(self, position) -> np.ndarray:
        """Arm joint angles putting the grasp point at ``position`` with the gripper down.

        Solved in a scratch client from the rest posture (6 teleport-and-solve rounds; the
        null-space pull leaves 1-2 mm that more rounds do not remove) and cached for the
        process: the answer depends on the position only, never on where the arm happens
        to be, so a cached and a fresh solve agree and trajectories stay reproducible. The hand
        only visits grid cells (about 1100 for 3 cm steps, ~2 ms each the first time), so an
        action costs no IK once its cell is known."""
        key = tuple(np.round(np.asarray(position, dtype=float), 9))
        q = _IK_CACHE.get(key)
        if q is None:
            self._ik_arm.reset_to_pose(np.array(key), DOWN_QUAT_XYZW, 0.0, iterations=6, tolerance_m=1e-4)
            q = self._ik_arm.joint_state()[0][:7].copy()
            q.flags.writeable = False
            _IK_CACHE[key] = q
        return q

    def _command(self, q: np.ndarray, gripper_width_m: float) -> None:
        self._p.setJointMotorControlArray(
            self.robot.body, ARM_JOINTS, self._p.POSITION_CONTROL, targetPositions=q.tolist(),
            forces=_ARM_FORCES, positionGains=_ARM_GAINS,
        )
        width = float(np.clip(gripper_width_m, 0.0, MAX_GRIPPER_WIDTH_M))
        self.robot.gripper_width_m = width
        self._p.setJointMotorControlArray(
            self.robot.body, FINGER_JOINTS, self._p.POSITION_CONTROL, targetPositions=[width / 2.0] * 2,
            forces=_FINGER_FORCES, positionGains=_FINGER_GAINS,
        )

    def step(self, target_position, gripper_width_m: float, substeps: int) -> None:
        """Drive the grasp point toward ``target_position`` (gripper down) and the fingers toward
        ``gripper_width_m`` for ``substeps`` physics steps of 1/240 s."""
        self._command(self.arm_solution(target_position), gripper_width_m)
        step = self._step_simulation
        for _ in range(substeps):
            step()

    # -- state --------------------------------------------------------------------------
    def box_state(self, body: int) -> BoxState:
        pos, quat = self._p.getBasePositionAndOrientation(body)
        lin, _ = self._p.getBaseVelocity(body)
        return BoxState(np.array(pos), np.array(quat), np.array(lin))

    def grasp_position(self) -> np.ndarray:
        return np.array(self._p.getLinkState(self.robot.body, EE_LINK, computeForwardKinematics=True)[4])

    def fingers_touch(self, body: int) -> bool:
        return any(self._p.getContactPoints(bodyA=self.robot.body, bodyB=body, linkIndexA=j) for j in FINGER_JOINTS)

    # -- cameras ------------------------------------------------------------------------
    def head_images(self) -> np.ndarray:
        """The stereo head pair, (2, 64, 64, 3) uint8: left eye first."""
        forward = _HEAD_TARGET - _HEAD_EYE
        left = np.cross([0.0, 0.0, 1.0], forward)
        left /= np.linalg.norm(left)
        out = np.empty((2, HEAD_CAMERA.height, HEAD_CAMERA.width, 3), dtype=np.uint8)
        for n, side in enumerate((1.0, -1.0)):
            eye = _HEAD_EYE + side * 0.5 * _HEAD_BASELINE_M * left
            view = self._p.computeViewMatrix(eye.tolist(), (eye + forward).tolist(), [0.0, 0.0, 1.0])
            out[n] = cameras.render(self._p, HEAD_CAMERA, view)
        return out

    def static_image(self) -> np.ndarray:
        """200x200 RGB from beside the table."""
        view = self._p.computeViewMatrix(_STATIC_EYE, _STATIC_TARGET, (0.0, 0.0, 1.0))
        return cameras.render(self._p, cameras.STATIC_CAMERA, view)

    def close(self) -> None:
        for client in (self._p, self._ik_client):
            try:
                client.disconnect()
            except pybullet.error:  # already disconnected
                pass
