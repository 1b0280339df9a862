"""A Panda over a table, driven on a grid of hand positions: what the stacking and the
assembly scenes share.

``GridPandaWorld`` owns one PyBullet client (DIRECT by default, GUI on request) with the
table, a floor far below (so a part knocked off the table comes to rest somewhere finite)
and the Panda with mirrored fingers and the gripper pointing down. A scene subclass adds
its own bodies and then calls ``_save_initial_state`` so that every reset starts from the
same physics state and an episode depends only on its seed.

The hand only ever visits cells of the grid ``grid_origin + step_m * (i, j, k)``; the arm
angles of a cell are solved once per process (``arm_solution``), so an action costs no IK.
"""

from __future__ import annotations

import contextlib
import functools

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

TABLE_TOP_Z_M = 0.0
TABLE_CENTER = (0.45, 0.0, -0.025)
TABLE_SIZE = (0.80, 0.90, 0.05)
FLOOR_Z_M = -0.75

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
# pure function of the position, see GridPandaWorld.arm_solution).
_IK_CACHE: dict[tuple[float, ...], np.ndarray] = {}


class GridPandaWorld:
    """Panda, table and floor in one PyBullet client; scenes subclass it."""

    def __init__(self, grid_origin, gui: bool = False, step_m: float = 0.03,
                 static_eye=(0.20, -0.55, 0.42), static_target=(0.50, 0.0, 0.05),
                 static_camera: cameras.CameraSpec = cameras.STATIC_CAMERA) -> None:
        self.grid_origin = np.asarray(grid_origin, dtype=float)
        self.step_m = float(step_m)
        self.static_eye, self.static_target = tuple(static_eye), tuple(static_target)
        self.static_camera = static_camera
        mode = pybullet.GUI if gui else pybullet.DIRECT
        with c_output_silenced():
            self._p = bullet_client.BulletClient(connection_mode=mode)
        p = self._p
        self._gui = gui
        # The hot loop calls PyBullet directly: bullet_client wraps every call in a new partial.
        self._step_simulation = functools.partial(pybullet.stepSimulation, physicsClientId=p._client)
        if gui:
            p.configureDebugVisualizer(p.COV_ENABLE_GUI, 0)
            p.resetDebugVisualizerCamera(1.0, 50, -35, [0.5, 0.0, 0.05])
        self._build_base()
        self._initial_state: int | None = None
        # IK runs in a scratch client holding only a Panda (see arm_solution).
        with c_output_silenced():
            self._ik_client = bullet_client.BulletClient(connection_mode=pybullet.DIRECT)
        self._ik_arm = PandaArm(self._ik_client)

    # -- construction -------------------------------------------------------------------
    def _build_base(self) -> None:
        """Physics settings, the Panda, the table and the floor, in an empty client."""
        p = self._p
        p.setTimeStep(PHYSICS_DT_S)
        p.setGravity(0, 0, -9.81)
        # Deterministic pair order: the same seed gives the same trajectory after restoreState.
        p.setPhysicsEngineParameter(numSolverIterations=50, deterministicOverlappingPairs=1)
        self.robot = PandaArm(p, detailed_meshes=self._gui)
        self._couple_fingers()
        self.table = self._static_box(TABLE_CENTER, TABLE_SIZE, (0.75, 0.65, 0.5, 1.0))
        self.floor = self._static_box((0.45, 0.0, FLOOR_Z_M - 0.05), (4.0, 4.0, 0.1), (0.4, 0.4, 0.4, 1.0))

    def _rebuild_base(self) -> None:
        """Empty the client (``resetSimulation``: a new broadphase and solver, nothing left of
        earlier episodes) and build the base again; the scene then adds its bodies."""
        self._p.resetSimulation()
        self._build_base()

    def _couple_fingers(self) -> None:
        """Gear the two fingers to mirror each other. Two independent finger motors pushing at
        their force limit leave a gripped part free to slide sideways with both fingers (a box
        swung 1 cm off-centre on every sideways move); mirrored fingers keep it centred."""
        p, body = self._p, self.robot.body
        c = p.createConstraint(body, FINGER_JOINTS[0], body, FINGER_JOINTS[1], jointType=p.JOINT_GEAR,
                               jointAxis=[1, 0, 0], parentFramePosition=[0, 0, 0], childFramePosition=[0, 0, 0])
        p.changeConstraint(c, gearRatio=-1, erp=0.1, maxForce=50)

    def _static_box(self, center, size, rgba, friction: float = 1.0) -> int:
        half = [s / 2.0 for s in size]
        col = self._p.createCollisionShape(self._p.GEOM_BOX, halfExtents=half)
        vis = self._p.createVisualShape(self._p.GEOM_BOX, halfExtents=half, rgbaColor=rgba)
        body = self._p.createMultiBody(0.0, col, vis, basePosition=center)
        self._p.changeDynamics(body, -1, lateralFriction=friction)
        return body

    def _save_initial_state(self) -> None:
        """Call once the scene's bodies exist: every reset restores this state first."""
        self._initial_state = self._p.saveState()

    # -- reset --------------------------------------------------------------------------
    def grid_position(self, cell) -> np.ndarray:
        """The base-frame position of an integer grid cell (i, j, k)."""
        return self.grid_origin + self.step_m * np.asarray(cell, dtype=float)

    def _restore_initial_state(self) -> None:
        """First step of every reset: the pristine physics of construction."""
        if self._initial_state is None:
            raise RuntimeError(f"{type(self).__name__} did not call _save_initial_state()")
        self._p.restoreState(self._initial_state)

    def _reset_robot(self, hand_cell, gripper_width_m: float) -> None:
        """Teleport the hand to ``hand_cell`` with the gripper at ``gripper_width_m`` and
        command it to stay there (the scene then settles)."""
        p = self._p
        q = self.arm_solution(self.grid_position(hand_cell))
        for joint, angle in zip(ARM_JOINTS, q, strict=True):
            p.resetJointState(self.robot.body, joint, float(angle), 0.0)
        half = float(np.clip(gripper_width_m, 0.0, MAX_GRIPPER_WIDTH_M)) / 2.0
        for joint in FINGER_JOINTS:
            p.resetJointState(self.robot.body, joint, half, 0.0)
        self._command(q, gripper_width_m)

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

    def settle(self, substeps: int) -> None:
        """Step the physics with the current motor targets (after a reset)."""
        step = self._step_simulation
        for _ in range(substeps):
            step()

    # -- state --------------------------------------------------------------------------
    def grasp_position(self) -> np.ndarray:
        return np.array(self._p.getLinkState(self.robot.body, EE_LINK, computeForwardKinematics=True)[4])

    def fingers_touch(self, body: int) -> bool:
        return any(self._p.getContactPoints(bodyA=self.robot.body, bodyB=body, linkIndexA=j) for j in FINGER_JOINTS)

    # -- cameras ------------------------------------------------------------------------
    def static_image(self) -> np.ndarray:
        """RGB from the scene's static camera (``static_camera`` size)."""
        view = self._p.computeViewMatrix(self.static_eye, self.static_target, (0.0, 0.0, 1.0))
        return cameras.render(self._p, self.static_camera, view)

    def close(self) -> None:
        for client in (self._p, self._ik_client):
            with contextlib.suppress(pybullet.error):  # already disconnected
                client.disconnect()
