"""Gymnasium-Robotics' Franka Kitchen driven by Cartesian pose targets: the kitchen's world.

``KitchenWorld`` owns one ``KitchenEnv`` (``FrankaKitchen-v1``'s class, MuJoCo, 12.5 Hz control)
with all seven subtasks as goals, none removed when completed and no termination, so each
step's ``step_task_completions`` is the env's own completion test of the state now. A pose
target (robot base frame, as on the tabletop: position m, quaternion xyzw) becomes the env's
action -- 9 joint velocities -- through damped least squares on MuJoCo's Jacobian of the
``end_effector`` site; the gripper opening (m, both fingers) through the finger joints.
It knows nothing of ROS: the kitchen bridge node and the in-process rollouts both drive it.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco  # the package set MUJOCO_GL before this import
import numpy as np
from gymnasium_robotics.envs.franka_kitchen.kitchen_env import OBS_ELEMENT_GOALS, KitchenEnv

from sim_bridge.kitchen import frames as kf
from sim_bridge.kitchen.scene import CONTROL_DT_S, FLAG_NAMES, env_task
from skillgraph.errors import PoseTargetError

__all__ = ["ARM_START_RANGE_RAD", "ENV_TASKS", "GRIPPER_SIZE", "STATIC_SIZE", "STATIC_VIEW", "KitchenWorld",
           "optical_pose"]

ENV_TASKS = tuple(OBS_ELEMENT_GOALS)  # the env's names: "bottom burner", ...
ARM_START_RANGE_RAD = 0.10  # randomised starts: each arm joint uniform within this of the env's initial pose
MAX_STEP_M = 0.05  # a target further than this from the hand is approached this much a step
MAX_TURN_RAD = 0.25
DAMPING = 0.05  # damped least squares' lambda
POSTURE_GAIN = 0.0  # per control step, toward the initial posture, in the Jacobian's null space
VEL_SCALE = 2.0  # the env maps action [-1, 1] to +-2 rad/s (act_rng)
FINGER_MAX_M = 0.04  # each finger's travel
# The static camera (videos, reports): MuJoCo's free camera looking at the counter from behind the robot.
@dataclass(frozen=True)
class View:
    """A MuJoCo free camera: where it looks, from how far, from which direction (degrees)."""

    lookat: tuple[float, float, float]
    distance: float
    azimuth: float
    elevation: float


STATIC_VIEW = View(lookat=(-0.3, 0.45, 2.1), distance=2.0, azimuth=90.0, elevation=-30.0)
STATIC_SIZE = (320, 240)
# The gripper camera (the SAC-N-GMM refiner's image): a free camera carried by the hand -- behind the
# fingertips along the approach axis (the end-effector site's z) and beside them (its x), looking down
# that axis -- rendered 64 x 64 as the tabletop's. The env's MJCF has no camera on the hand; one that
# follows the site needs no change to the model the env's tests run on.
GRIPPER_SIZE = (64, 64)
GRIPPER_BACK_M, GRIPPER_SIDE_M, GRIPPER_LOOK_M = 0.12, 0.04, 0.25


class KitchenWorld:
    """The kitchen: step(pose target, gripper opening) -> the env's completions of this state."""

    def __init__(self, width: int = STATIC_SIZE[0], height: int = STATIC_SIZE[1]) -> None:
        self.env = KitchenEnv(tasks_to_complete=list(ENV_TASKS), terminate_on_tasks_completed=False,
                              remove_task_when_completed=False)
        self.model, self.data = self.env.model, self.env.data
        if abs(self.env.robot_env.dt - CONTROL_DT_S) > 1e-9:
            raise RuntimeError(f"FrankaKitchen's dt is {self.env.robot_env.dt}; the scene expects {CONTROL_DT_S}")
        self._ee = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SITE, "end_effector")
        self._base = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, "panda0_link0")
        self._jacp, self._jacr = np.zeros((3, self.model.nv)), np.zeros((3, self.model.nv))
        self._kp = self.model.actuator_gainprm[:9, 0].copy()  # position servos' stiffness
        self._posture = self.env.robot_env.init_qpos[:7].copy()
        self.size = (width, height)
        self._renderer: mujoco.Renderer | None = None
        self._gripper_renderer: mujoco.Renderer | None = None
        self.steps = 0
        self.completed: frozenset[str] = frozenset()
        self.ever_completed: list[str] = []  # in the order the env first saw each

    # -- reset and state ---------------------------------------------------------------------
    def reset(self, seed: int, arm_range_rad: float = ARM_START_RANGE_RAD) -> None:
        """The env's reset (seeded), then the arm moved to a random start around its initial pose."""
        self.env.reset(seed=seed)
        rng = np.random.default_rng(seed)
        q = self.data.qpos.copy()
        q[:7] += rng.uniform(-arm_range_rad, arm_range_rad, 7)
        self.env.robot_env.set_state(q, np.zeros_like(self.data.qvel))
        self.env.robot_env._get_obs()  # the env's velocity control starts from its last observed qpos
        mujoco.mj_fwdPosition(self.model, self.data)
        self.steps, self.completed, self.ever_completed = 0, frozenset(), []

    @property
    def sim_time_ns(self) -> int:
        return round(self.steps * CONTROL_DT_S * 1e9)

    @property
    def control_steps(self) -> int:
        return self.steps

    def flags(self) -> list[bool]:
        """FLAG_NAMES' completion flags of the state now (the env's test, as of the last step)."""
        return [env_task(f) in self.completed for f in FLAG_NAMES]

    def base_pose_world(self) -> tuple[np.ndarray, np.ndarray]:
        return self.data.xpos[self._base].copy(), kf.wxyz_to_xyzw(self.data.xquat[self._base])

    def ee_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """The hand's pose in the robot base frame: position (3,) m, quaternion (4,) xyzw."""
        quat = np.empty(4)
        mujoco.mju_mat2Quat(quat, self.data.site_xmat[self._ee])
        return kf.world_to_base(self.base_pose_world(), self.data.site_xpos[self._ee].copy(), kf.wxyz_to_xyzw(quat))

    def arm_joints(self) -> tuple[np.ndarray, np.ndarray]:
        """The nine robot joints' positions and velocities (7 arm, 2 fingers)."""
        return self.data.qpos[:9].copy(), self.data.qvel[:9].copy()

    def object_joints(self) -> np.ndarray:
        """qpos[9:]: knobs, burners, switch, cabinets, microwave, kettle (7: position + quaternion wxyz)."""
        return self.data.qpos[9:].copy()

    def gripper_opening_m(self) -> float:
        return float(self.data.qpos[7] + self.data.qpos[8])

    # -- one control step --------------------------------------------------------------------
    def action_for(self, position: np.ndarray, quat_xyzw: np.ndarray, gripper_m: float) -> np.ndarray:
        """The env's action (9 joint velocities, normalised) that moves the hand toward the pose."""
        base = self.base_pose_world()
        want_p, want_q = kf.base_to_world(base, np.asarray(position, float), np.asarray(quat_xyzw, float))
        have_p = self.data.site_xpos[self._ee]
        err_p = want_p - have_p
        if (n := np.linalg.norm(err_p)) > MAX_STEP_M:
            err_p *= MAX_STEP_M / n
        have_q = np.empty(4)
        mujoco.mju_mat2Quat(have_q, self.data.site_xmat[self._ee])
        err_r = kf.rotation_error(kf.xyzw_to_wxyz(want_q), have_q)
        if (a := np.linalg.norm(err_r)) > MAX_TURN_RAD:
            err_r *= MAX_TURN_RAD / a
        mujoco.mj_jacSite(self.model, self.data, self._jacp, self._jacr, self._ee)
        jac = np.vstack([self._jacp[:, :7], self._jacr[:, :7]])
        err = np.concatenate([err_p, err_r])
        pinv = jac.T @ np.linalg.inv(jac @ jac.T + DAMPING**2 * np.eye(6))
        dq = pinv @ err
        # In the null space, back toward the env's initial posture: else the elbow drifts into the
        # knobs and the light switch while the hand works below them.
        dq += (np.eye(7) - pinv @ jac) @ (POSTURE_GAIN * (self._posture - self.data.qpos[:7]))
        # The env's actuators are position servos: without the offset that holds gravity the
        # hand sags ~1 cm below every target.
        dq += self.data.qfrc_bias[:7] / self._kp[:7]
        finger = np.clip(gripper_m / 2.0, 0.0, FINGER_MAX_M) - self.data.qpos[7:9]
        vel = np.concatenate([dq, finger]) / CONTROL_DT_S
        return np.clip(vel / VEL_SCALE, -1.0, 1.0)

    def step(self, position: np.ndarray, quat_xyzw: np.ndarray, gripper_m: float) -> frozenset[str]:
        """One env step toward the pose target; the subtasks the env counts complete now."""
        if not (np.all(np.isfinite(position)) and np.all(np.isfinite(quat_xyzw)) and np.isfinite(gripper_m)):
            raise PoseTargetError(f"pose target must be finite, got {position}, {quat_xyzw}, gripper {gripper_m}")
        _, _, _, _, info = self.env.step(self.action_for(position, quat_xyzw, gripper_m))
        # mj_step leaves positions and Jacobians of the state before its last substep: recomputed,
        # the pose reported (and the TF from the joints) is the state's own.
        mujoco.mj_fwdPosition(self.model, self.data)
        self.steps += 1
        self.completed = frozenset(info["step_task_completions"])
        self.ever_completed += [t for t in info["step_task_completions"] if t not in self.ever_completed]
        return self.completed

    # -- images ------------------------------------------------------------------------------
    def image(self, camera: str | int | mujoco.MjvCamera = -1) -> np.ndarray:
        """An RGB image (H, W, 3) uint8 from one of the model's cameras (-1: the free camera)."""
        if self._renderer is None:
            self._renderer = self._new_renderer(self.size)
        self._renderer.update_scene(self.data, camera=camera)
        return self._renderer.render().copy()

    def static_image(self) -> np.ndarray:
        """The static camera's image (``STATIC_VIEW``)."""
        cam = mujoco.MjvCamera()
        cam.lookat[:] = STATIC_VIEW.lookat
        cam.distance, cam.azimuth, cam.elevation = STATIC_VIEW.distance, STATIC_VIEW.azimuth, STATIC_VIEW.elevation
        return self.image(cam)

    def _new_renderer(self, size: tuple[int, int]) -> mujoco.Renderer:
        renderer = mujoco.Renderer(self.model, size[1], size[0])
        # Headless EGL here is Mesa's software rasteriser: with the model's shadows and reflections a
        # frame of the kitchen (73K mesh vertices) took ~0.5 s at any size, without them ~50 ms.
        for flag in (mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_REFLECTION):
            renderer.scene.flags[flag] = False
        return renderer

    def gripper_view(self) -> mujoco.MjvCamera:
        """The gripper camera now: a free camera placed on the hand (``GRIPPER_*``)."""
        xmat = self.data.site_xmat[self._ee].reshape(3, 3)
        approach, side = xmat[:, 2], xmat[:, 0]
        position = self.data.site_xpos[self._ee] - GRIPPER_BACK_M * approach + GRIPPER_SIDE_M * side
        lookat = self.data.site_xpos[self._ee] + GRIPPER_LOOK_M * approach
        forward = lookat - position
        distance = float(np.linalg.norm(forward))
        forward /= distance
        cam = mujoco.MjvCamera()
        cam.lookat[:] = lookat
        cam.distance = distance
        cam.azimuth = float(np.degrees(np.arctan2(forward[1], forward[0])))
        cam.elevation = float(np.degrees(np.arcsin(np.clip(forward[2], -1.0, 1.0))))
        return cam

    def gripper_image(self) -> np.ndarray:
        """The gripper camera's image (64, 64, 3) uint8: what the SAC-N-GMM refiner sees."""
        if self._gripper_renderer is None:
            self._gripper_renderer = self._new_renderer(GRIPPER_SIZE)
        self._gripper_renderer.update_scene(self.data, camera=self.gripper_view())
        return self._gripper_renderer.render().copy()

    def static_camera_pose_world(self) -> tuple[np.ndarray, np.ndarray]:
        """The static camera's REP 103 optical frame in the world (position, xyzw): z along the view."""
        return optical_pose(STATIC_VIEW.lookat, STATIC_VIEW.distance, STATIC_VIEW.azimuth, STATIC_VIEW.elevation)

    def gripper_camera_pose_world(self) -> tuple[np.ndarray, np.ndarray]:
        """The gripper camera's REP 103 optical frame in the world now (a free camera: no roll)."""
        cam = self.gripper_view()
        return optical_pose(cam.lookat, cam.distance, cam.azimuth, cam.elevation)

    @property
    def static_fovy_deg(self) -> float:
        return float(self.model.vis.global_.fovy)

    def close(self) -> None:
        for renderer in (self._renderer, self._gripper_renderer):
            if renderer is not None:
                renderer.close()
        self._renderer = self._gripper_renderer = None
        self.env.close()

    def __enter__(self) -> KitchenWorld:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def optical_pose(lookat, distance: float, azimuth_deg: float, elevation_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """A MuJoCo free camera's REP 103 optical frame in the world (position, xyzw): z along the view,
    x to the image's right, y down (a free camera keeps the world's up)."""
    az, el = np.radians(azimuth_deg), np.radians(elevation_deg)
    forward = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    position = np.asarray(lookat, dtype=float) - distance * forward
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, np.array([right, down, forward]).T.ravel())
    return position, kf.wxyz_to_xyzw(quat)
