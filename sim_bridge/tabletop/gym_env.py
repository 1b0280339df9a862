"""Gymnasium environment over the tabletop: one skill per episode, relative Cartesian actions.

Observation (Dict): ``ee_position`` (3, m), ``ee_quat_xyzw`` (4), ``gripper_width`` (1, m)
and, with ``with_image=True``, ``gripper_image`` (64, 64, 3) uint8 from the hand camera.

Action (Box [-1, 1]^7): position change (x, y, z) scaled by ``max_step_m``, rotation
change (axis-angle in the base frame) scaled by ``max_rot_rad``, and the gripper
(-1 closed ... +1 open). Both are applied relative to the *measured* EE pose, as in
CALVIN's relative actions.

Reward: ``success_reward`` on the step the skill's detector fires, else 0.
``terminated`` on success; ``truncated`` at ``max_steps`` — kept apart, so learners
bootstrap through truncation and not through success.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sim_bridge.robot.cameras import GRIPPER_CAMERA
from sim_bridge.robot.panda import MAX_GRIPPER_WIDTH_M
from sim_bridge.tabletop.scene_state import SceneState
from sim_bridge.tabletop.skill_rollout import reset_for
from sim_bridge.tabletop.skills import SSP_REGION, StartRegion, is_success, perturb_quat
from sim_bridge.tabletop.world import TabletopWorld
from skillgraph.seeding import check_seed, make_rng
from skillgraph.skill_ids import SKILL_IDS, canonical_skill_id


def choose_episode(options: dict | None, np_random: np.random.Generator,
                   fixed_skill: str | None) -> tuple[str, int]:
    """The skill and the seed of the next episode: ``options["skill"]`` / ``["episode_seed"]``
    when given, else the env's fixed skill, else a random one; the seed then fixes the start
    exactly as ``skill_rollout.reset_for`` (and so ``skillgraph-eval``) uses it."""
    options = options or {}
    episode_seed = check_seed(options["episode_seed"], "options['episode_seed']") if "episode_seed" in options \
        else int(np_random.integers(0, 2**63 - 1))
    if "skill" in options:
        return canonical_skill_id(options["skill"]), episode_seed
    if fixed_skill is not None:
        return fixed_skill, episode_seed
    return SKILL_IDS[int(make_rng(episode_seed).integers(len(SKILL_IDS)))], episode_seed


class TabletopSkillEnv(gym.Env):
    """One skill per episode from a Stochastic Skill Pretraining start (see module docstring)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(self, skill: str | None = "A", max_steps: int = 128, with_image: bool = False,
                 render_mode: str | None = None, region: StartRegion = SSP_REGION,
                 max_step_m: float = 0.02, max_rot_rad: float = 0.10, success_reward: float = 1.0,
                 gui: bool = False) -> None:
        super().__init__()
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        if int(max_steps) < 1:
            raise ValueError(f"max_steps must be >= 1, got {max_steps!r}")
        if not np.isfinite(success_reward):
            raise ValueError(f"success_reward must be finite, got {success_reward!r}")
        self.fixed_skill = None if skill is None else canonical_skill_id(skill)
        self.max_steps = int(max_steps)
        self.with_image = bool(with_image)
        self.render_mode = render_mode
        self.region = region
        self.max_step_m = float(max_step_m)
        self.max_rot_rad = float(max_rot_rad)
        self.success_reward = float(success_reward)
        self.world = TabletopWorld(gui=gui)
        obs: dict[str, spaces.Space[Any]] = {
            "ee_position": spaces.Box(-2.0, 2.0, (3,), np.float32),
            "ee_quat_xyzw": spaces.Box(-1.0, 1.0, (4,), np.float32),
            "gripper_width": spaces.Box(0.0, MAX_GRIPPER_WIDTH_M, (1,), np.float32),
        }
        if self.with_image:
            shape = (GRIPPER_CAMERA.height, GRIPPER_CAMERA.width, 3)
            obs["gripper_image"] = spaces.Box(0, 255, shape, np.uint8)
        self.observation_space = spaces.Dict(obs)
        self.action_space = spaces.Box(-1.0, 1.0, (7,), np.float32)
        self.skill: str | None = None
        self._start_scene: SceneState | None = None
        self._steps = 0

    def _obs(self) -> dict[str, np.ndarray]:
        pos, quat = self.world.ee_pose()
        joints = self.world.joint_state()[0]
        out = {
            "ee_position": pos.astype(np.float32),
            "ee_quat_xyzw": np.clip(quat, -1.0, 1.0).astype(np.float32),
            "gripper_width": np.clip([joints[7] + joints[8]], 0.0, MAX_GRIPPER_WIDTH_M).astype(np.float32),
        }
        if self.with_image:
            out["gripper_image"] = self.world.gripper_image()
        return out

    def _info(self, success: bool) -> dict[str, Any]:
        return {"skill": self.skill, "success": success, "scene": self.world.scene_state().as_dict(),
                "steps": self._steps}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.skill, episode_seed = choose_episode(options, self.np_random, self.fixed_skill)
        self._start_scene = reset_for(self.world, [self.skill], episode_seed, self.region)
        self._steps = 0
        info = self._info(False)
        info["episode_seed"] = episode_seed
        return self._obs(), info

    def step(self, action):
        if self.skill is None:
            raise RuntimeError("call reset() before step()")
        a = np.asarray(action, dtype=float)
        if a.shape != (7,):
            raise ValueError(f"action must have shape (7,), got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"action has NaN/inf: {a.tolist()}")
        a = np.clip(a, -1.0, 1.0)
        pos, quat = self.world.ee_pose()
        target_pos = pos + a[:3] * self.max_step_m
        target_quat = perturb_quat(quat, a[3:6] * self.max_rot_rad)
        width = (a[6] + 1.0) / 2.0 * MAX_GRIPPER_WIDTH_M
        self.world.step(target_pos, target_quat, width)
        self._steps += 1
        success = is_success(self.skill, self._start_scene, self.world.scene_state())
        reward = self.success_reward if success else 0.0
        truncated = (not success) and self._steps >= self.max_steps
        return self._obs(), reward, success, truncated, self._info(success)

    def render(self):
        if self.render_mode == "rgb_array":
            return self.world.static_image()
        return None

    def close(self) -> None:
        self.world.close()
