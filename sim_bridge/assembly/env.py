"""Gymnasium environment of the gear-assembly task: put every spacer and gear on its shaft.

Actions: the stacking task's eight (``Discrete(8)``, ``skillgraph.wire.intentions.ACTIONS``):
six moves of the hand's target by one ``step_m`` grid cell, clamped to the workspace
(``WORKSPACE_LOW_M``..``WORKSPACE_HIGH_M``: the part region and the base plate, grasp point
15 mm to 13.5 cm above the table), open and close. No yaw: the rings are octagons whose bores
clear the shafts by 4 mm, so they go on at any yaw. Every action runs
``SUBSTEPS_PER_ACTION`` physics steps (1/15 s).

Observations:

* ``obs_mode="state"`` (default): a float32 vector laid out as ``STATE_LAYOUT``;
* ``obs_mode="image"``: ``Dict(state=<9 joint positions + 9 joint velocities>,
  images=uint8 (1, 96, 96, 3))``, a view of the table from across it.

Rewards: ``info["rewards"]`` holds every sparse 0/1 reward in ``rewards.INTENTIONS`` order
(lift, near and placed for each part, then assemble); the returned reward is the main one.
``info["success"]`` is the assembly reward as bool, ``info["placed"]`` the parts placed now.
Episodes have a fixed horizon (``terminated`` always False, ``truncated`` at ``max_steps``).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sim_bridge.assembly.parts import PART_NAMES, PARTS
from sim_bridge.assembly.rewards import (
    INTENTIONS,
    MAIN_INDEX,
    AssemblyConfigError,
    AssemblyRewardConfig,
    AssemblyState,
    PartState,
    all_rewards,
    assembly_condition,
)
from sim_bridge.assembly.world import GRID_ORIGIN, AssemblyWorld
from sim_bridge.robot import cameras
from sim_bridge.robot.grid_actions import act_on_grid, cell_limits
from sim_bridge.robot.grid_env import check_env_args, joint_state, joint_state_space, state_bounds
from sim_bridge.robot.grid_world import TABLE_CENTER, TABLE_SIZE, TABLE_TOP_Z_M
from sim_bridge.robot.panda import MAX_GRIPPER_WIDTH_M
from skillgraph.wire.intentions import N_ACTIONS

_PART_FIELDS: tuple[tuple[str, int], ...] = (
    ("position", 3),
    ("quat_xyzw", 4),
    ("minus_grasp", 3),  # part centre - grasp point
    ("seat_minus", 3),  # where its centre sits when placed - where it is
)
STATE_LAYOUT: tuple[tuple[str, int], ...] = (
    ("joint_positions", 9),
    ("grasp_position", 3),
    ("gripper_width", 1),
) + tuple((f"{part}_{field}", n) for part in PART_NAMES for field, n in _PART_FIELDS)
STATE_SIZE = sum(n for _, n in STATE_LAYOUT)
IMAGE_STATE_SIZE = 18
Observation = np.ndarray | dict[str, np.ndarray]

SUBSTEPS_PER_ACTION = 16
START_CELL = np.array([1, 0, 3])  # over the middle of the part region, at travel height
WORKSPACE_LOW_M = np.array([0.38, -0.18, 0.015])
WORKSPACE_HIGH_M = np.array([0.62, 0.18, 0.135])
# Where a seated part's centre is: over its shaft, half its height above its seat.
SEAT_CENTRES = {n: np.array([*PARTS[n].shaft_xy, PARTS[n].seat_z_m + PARTS[n].height_m / 2.0])
                for n in PART_NAMES}
IMAGE_CAMERA = cameras.CameraSpec(96, 96, fov_deg=50.0)


class AssemblyEnv(gym.Env):
    """Assemble three spacers and three gears on their shafts (see the module docstring)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 15}
    # What SAC-Q reads from the env: the order of info["rewards"] and its main task.
    intentions: tuple[str, ...] = INTENTIONS
    main_intention = INTENTIONS[MAIN_INDEX]
    part_names: tuple[str, ...] = PART_NAMES  # what info["placed"] lists

    def __init__(self, obs_mode: str = "state", max_steps: int = 300, step_m: float = 0.03,
                 reward_config: AssemblyRewardConfig | None = None, render_mode: str | None = None,
                 gui: bool = False) -> None:
        super().__init__()
        max_steps = check_env_args(obs_mode, render_mode, self.metadata["render_modes"], max_steps)
        if step_m != 0.03:
            # The scene is laid out on 3 cm cells: shafts and part cells sit on them.
            raise ValueError(f"the assembly scene is laid out for step_m=0.03 m, got {step_m!r}")
        self.reward_config = reward_config if reward_config is not None else AssemblyRewardConfig()
        if not isinstance(self.reward_config, AssemblyRewardConfig):
            raise AssemblyConfigError(f"reward_config must be an AssemblyRewardConfig, got "
                                      f"{type(reward_config).__name__}")
        self.obs_mode = obs_mode
        self.max_steps = int(max_steps)
        self.step_m = float(step_m)
        self.render_mode = render_mode
        self.world = AssemblyWorld(gui=gui, step_m=self.step_m)
        self.cell_low, self.cell_high = cell_limits(WORKSPACE_LOW_M, WORKSPACE_HIGH_M, GRID_ORIGIN, self.step_m)
        low, high = state_bounds(STATE_LAYOUT)
        self._state_low, self._state_high = low, high
        if obs_mode == "state":
            self.observation_space = spaces.Box(low, high, dtype=np.float32)
        else:
            self.observation_space = spaces.Dict({
                "state": joint_state_space(),
                "images": spaces.Box(0, 255, (1, IMAGE_CAMERA.height, IMAGE_CAMERA.width, 3), np.uint8),
            })
        self.action_space = spaces.Discrete(N_ACTIONS)
        self._cell: np.ndarray | None = None
        self._gripper_target_m = MAX_GRIPPER_WIDTH_M
        self._stable = 0
        self._steps = 0

    # -- observation / rewards ----------------------------------------------------------
    def _read(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, AssemblyState]:
        w = self.world
        joints, velocities, _ = w.robot.joint_state()
        grasp = w.grasp_position()
        touched = w.touched_parts()
        parts = {}
        for name in PART_NAMES:
            body = w.parts[name]
            s = w.body_state(body)
            parts[name] = PartState(s.position, s.quat_xyzw, float(np.linalg.norm(s.linear_velocity)),
                                    body in touched)
        return joints, velocities, grasp, AssemblyState(parts)

    def _observation(self, joints, velocities, grasp, s: AssemblyState) -> Observation:
        if self.obs_mode == "image":
            return {"state": joint_state(joints, velocities),
                    "images": self.world.observation_image(IMAGE_CAMERA)[None]}
        chunks = [joints, grasp, [float(joints[7] + joints[8])]]
        for name in PART_NAMES:
            p = s.parts[name]
            chunks += [p.position, p.quat_xyzw, p.position - grasp, SEAT_CENTRES[name] - p.position]
        return np.clip(np.concatenate(chunks).astype(np.float32), self._state_low, self._state_high)

    def _info(self, rewards: np.ndarray, s: AssemblyState) -> dict[str, Any]:
        half = np.array(TABLE_SIZE[:2]) / 2.0
        off = [n for n, p in s.parts.items()
               if p.position[2] < TABLE_TOP_Z_M - 0.01 or np.any(np.abs(p.position[:2] - TABLE_CENTER[:2]) > half)]
        n = len(PART_NAMES)
        placed = [name for i, name in enumerate(PART_NAMES) if rewards[2 * n + i] > 0]
        assert self._cell is not None  # after a reset
        return {"rewards": rewards, "success": bool(rewards[MAIN_INDEX] > 0), "placed": placed,
                "steps": self._steps, "stable_steps": self._stable, "parts_off_table": off,
                "hand_cell": tuple(int(c) for c in self._cell)}

    # -- gymnasium API ------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[Observation, dict[str, Any]]:
        """Hand at ``START_CELL`` with the gripper open, the six parts dropped at random cells.
        The scene depends only on the env's RNG, so on ``seed`` (``options`` is not used)."""
        super().reset(seed=seed)
        self._cell = np.clip(START_CELL, self.cell_low, self.cell_high).copy()
        self._gripper_target_m = MAX_GRIPPER_WIDTH_M
        self.world.reset(self.np_random, self._cell, self._gripper_target_m)
        self._stable = 0
        self._steps = 0
        joints, velocities, grasp, s = self._read()
        rewards = all_rewards(s, self.reward_config, self._stable)
        return self._observation(joints, velocities, grasp, s), self._info(rewards, s)

    def step(self, action: int) -> tuple[Observation, float, bool, bool, dict[str, Any]]:
        """One discrete action (IntentionError unless an integer 0..7), then SUBSTEPS_PER_ACTION
        physics steps; returns the assembly reward, terminated=False, truncated at max_steps."""
        if self._cell is None:
            raise RuntimeError("call reset() before step()")
        self._gripper_target_m = act_on_grid(self.world, action, self._cell, self._gripper_target_m,
                                             self.cell_low, self.cell_high, SUBSTEPS_PER_ACTION)
        self._steps += 1
        joints, velocities, grasp, s = self._read()
        self._stable = self._stable + 1 if assembly_condition(s, self.reward_config) else 0
        rewards = all_rewards(s, self.reward_config, self._stable)
        truncated = self._steps >= self.max_steps
        obs = self._observation(joints, velocities, grasp, s)
        return obs, float(rewards[MAIN_INDEX]), False, truncated, self._info(rewards, s)

    def render(self) -> np.ndarray | None:
        """The static 320x240 RGB view when ``render_mode="rgb_array"``, else None."""
        if self.render_mode == "rgb_array":
            return self.world.static_image()
        return None

    def close(self) -> None:
        self.world.close()


__all__ = ["AssemblyEnv", "INTENTIONS", "STATE_LAYOUT", "STATE_SIZE"]
