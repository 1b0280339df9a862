"""The CALVIN-like tabletop world: Panda + desk, 240 Hz physics, 30 Hz control.

``TabletopWorld`` owns one PyBullet client (DIRECT by default, GUI on request) and
knows nothing of ROS: the sim-bridge node and the Gymnasium env both drive it.
"""

from __future__ import annotations

import contextlib
import logging
import os
import tempfile
from dataclasses import dataclass

import numpy as np

from sim_bridge.robot.quiet import c_output_silenced

with c_output_silenced(("stdout", "stderr")):
    import pybullet
    from pybullet_utils import bullet_client

from sim_bridge.robot import cameras
from sim_bridge.robot.panda import DOWN_QUAT_XYZW, PandaArm, PoseTarget, validate_pose_target
from sim_bridge.tabletop.desk_urdf import LIGHT_OFF_RGBA, LIGHT_ON_RGBA, build_desk_urdf
from sim_bridge.tabletop.layout import (
    CONTROL_DT_S,
    LAYOUT,
    LIGHTS,
    PHYSICS_DT_S,
    SCENE_JOINTS,
    SUBSTEPS,
    TabletopLayout,
)
from sim_bridge.tabletop.scene_state import SceneState, scene_limits, with_lights  # noqa: F401 - re-exported
from skillgraph.errors import PoseTargetError, SceneStateError

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class StepResult:
    """What one control step did."""

    target: PoseTarget  # the pose target actually executed (after clamp/normalise)
    led_toggled: bool


class TabletopWorld:
    """Panda on a table with a drawer, a sliding door, a switch + lightbulb and a button + LED."""

    def __init__(self, gui: bool = False, layout: TabletopLayout = LAYOUT) -> None:
        self.layout = layout
        mode = pybullet.GUI if gui else pybullet.DIRECT
        with c_output_silenced():
            self._p = bullet_client.BulletClient(connection_mode=mode)
        self._p.setTimeStep(PHYSICS_DT_S)
        self._p.setGravity(0, 0, -9.81)
        self._p.setPhysicsEngineParameter(numSolverIterations=50)
        if gui:
            self._p.configureDebugVisualizer(self._p.COV_ENABLE_GUI, 0)
            self._p.resetDebugVisualizerCamera(1.3, 60, -30, [0.45, 0.0, 0.1])
        self.robot = PandaArm(self._p, detailed_meshes=gui)
        self.desk = self._load_desk()
        self._joint_index = {
            self._p.getJointInfo(self.desk, j)[1].decode(): j for j in range(self._p.getNumJoints(self.desk))
        }
        self._light_link = {name: self._joint_index[name] for name in LIGHTS}
        self._led_on = False
        self._button_armed = True
        self._drawn_lights: dict[str, bool] = {}
        self.control_steps = 0
        self.adjusted_targets = {"clamped": 0, "renormalised": 0}
        self._apply_joint_friction()

    # -- construction -------------------------------------------------------------------
    def _load_desk(self) -> int:
        fd, path = tempfile.mkstemp(suffix=".urdf", prefix="skillgraph_desk_")
        try:
            with os.fdopen(fd, "w") as f:
                f.write(build_desk_urdf(self.layout))
            return self._p.loadURDF(path, useFixedBase=True)
        finally:
            os.unlink(path)

    def _apply_joint_friction(self) -> None:
        # A velocity motor with target 0 and a small force acts as Coulomb friction: the
        # drawer, door and lever stay where the robot leaves them.
        lay = self.layout
        friction = {"drawer": lay.drawer.friction_n, "slider": lay.slider.friction_n, "switch": lay.switch.friction_nm}
        for name, force in friction.items():
            self._p.setJointMotorControl2(self.desk, self._joint_index[name], self._p.VELOCITY_CONTROL,
                                          targetVelocity=0.0, force=force)
        # The button is a spring: a weak position motor pulls the cap back up.
        self._p.setJointMotorControl2(self.desk, self._joint_index["button"], self._p.POSITION_CONTROL,
                                      targetPosition=0.0, force=lay.button.spring_force_n, positionGain=0.05)

    # -- state --------------------------------------------------------------------------
    @property
    def sim_time_ns(self) -> int:
        """Simulated time since reset, in nanoseconds (control steps x 1/30 s)."""
        return int(round(self.control_steps * CONTROL_DT_S * 1e9))

    def scene_state(self) -> SceneState:
        states = self._p.getJointStates(self.desk, [self._joint_index[n] for n in SCENE_JOINTS])
        values = {n: float(s[0]) for n, s in zip(SCENE_JOINTS, states, strict=True)}
        return SceneState(**values, lightbulb=values["switch"] > self.layout.switch.on_threshold_rad,
                          led=self._led_on)

    def ee_pose(self) -> tuple[np.ndarray, np.ndarray]:
        return self.robot.ee_pose()

    def joint_state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self.robot.joint_state()

    def set_scene_state(self, state: SceneState) -> None:
        """Teleport the desk articulations (and the LED's latch) to ``state``."""
        limits = scene_limits(self.layout)
        for name in SCENE_JOINTS:
            value = getattr(state, name)
            lo, hi = limits[name]
            if not np.isfinite(value) or value < lo - 1e-9 or value > hi + 1e-9:
                raise SceneStateError(f"scene state {name}={value!r} outside its range [{lo}, {hi}]")
            self._p.resetJointState(self.desk, self._joint_index[name], float(value), 0.0)
        self._led_on = bool(state.led)
        self._button_armed = state.button > self.layout.button.release_threshold_m

    # -- reset / step -------------------------------------------------------------------
    def reset(self, ee_position, ee_quat_xyzw=DOWN_QUAT_XYZW, scene: SceneState | None = None,
              gripper_width_m: float = 0.0) -> None:
        """Put the arm at an EE pose (teleport via IK) and the desk in ``scene``."""
        target = validate_pose_target(ee_position, ee_quat_xyzw, where="reset pose")
        self.set_scene_state(scene or SceneState())
        residual = self.robot.reset_to_pose(target.position, target.quat_xyzw, gripper_width_m)
        if residual > 0.01:
            log.warning("reset: IK left the EE %.3f m from the requested start %s", residual,
                        target.position.round(3).tolist())
        self._apply_joint_friction()
        self.control_steps = 0
        self.adjusted_targets = {"clamped": 0, "renormalised": 0}

    def step(self, position, quat_xyzw, gripper_width_m: float) -> StepResult:
        """One 30 Hz control step: validate the target, IK, 8 physics substeps, update the LED."""
        target = validate_pose_target(position, quat_xyzw, warn=False)
        self._warn_adjusted(target, position, quat_xyzw)
        if not np.isfinite(gripper_width_m):
            raise PoseTargetError(f"gripper width must be finite, got {gripper_width_m!r}")
        self.robot.command(target, gripper_width_m)
        for _ in range(SUBSTEPS):
            self._p.stepSimulation()
        self.control_steps += 1
        return StepResult(target, self._update_led())

    def _warn_adjusted(self, target: PoseTarget, position, quat_xyzw) -> None:
        """Warn on a clamped or renormalised target: the first time, then every 30th (a skill
        pushing against the workspace edge would otherwise log every step)."""
        for kind, hit in (("clamped", target.clamped), ("renormalised", target.renormalised)):
            if not hit:
                continue
            self.adjusted_targets[kind] += 1
            n = self.adjusted_targets[kind]
            if n == 1 or n % 30 == 0:
                detail = (f"position {np.round(position, 4).tolist()} outside the workspace box, clamped to "
                          f"{target.position.round(4).tolist()}" if kind == "clamped"
                          else f"quaternion norm {np.linalg.norm(quat_xyzw):.6f} is not 1, renormalised")
                log.warning("pose target: %s (%d %s targets since reset)", detail, n, kind)

    def _update_led(self) -> bool:
        button = self._p.getJointState(self.desk, self._joint_index["button"])[0]
        b = self.layout.button
        if self._button_armed and button < b.press_threshold_m:
            self._button_armed = False
            self._led_on = not self._led_on
            return True
        if not self._button_armed and button > b.release_threshold_m:
            self._button_armed = True
        return False

    # -- rendering (only when asked for) -------------------------------------------------
    def _draw_lights(self) -> None:
        state = self.scene_state()
        for name in LIGHTS:
            on = bool(getattr(state, name))
            if self._drawn_lights.get(name) != on:
                rgba = LIGHT_ON_RGBA[name] if on else LIGHT_OFF_RGBA[name]
                self._p.changeVisualShape(self.desk, self._light_link[name], rgbaColor=rgba)
                self._drawn_lights[name] = on

    def gripper_image(self) -> np.ndarray:
        """64x64 RGB from the camera on the hand, (H, W, 3) uint8."""
        self._draw_lights()
        pos, quat = self.robot.hand_pose()
        return cameras.render(self._p, cameras.GRIPPER_CAMERA, cameras.gripper_view(self._p, pos, quat))

    def static_image(self) -> np.ndarray:
        """320x240 RGB from the static camera, to the robot's right, across the desk."""
        self._draw_lights()
        return cameras.render(self._p, cameras.TABLETOP_STATIC_CAMERA, cameras.static_view(self._p))

    def close(self) -> None:
        with contextlib.suppress(pybullet.error):  # already disconnected
            self._p.disconnect()

    def __enter__(self) -> TabletopWorld:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
