"""What the grid scenes' Gymnasium envs (stacking, assembly) share: argument checks, the
bounds of their flat state observations, the joint state of their image observations, and
the env loop itself (``GridEnv``)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sim_bridge.robot.grid_actions import act_on_grid, cell_limits
from sim_bridge.robot.panda import MAX_GRIPPER_WIDTH_M
from skillgraph.wire.intentions import N_ACTIONS

# Joint bounds of the observation: the Panda URDF's limits, padded ~0.07 rad where the
# position motors may overshoot them a little.
JOINT_LOW = np.array([-2.9671, -1.8326, -2.9671, -3.1416, -2.9671, -0.0873, -2.9671, 0.0, 0.0])
JOINT_HIGH = np.array([2.9671, 1.8326, 2.9671, 0.0, 2.9671, 3.8223, 2.9671, 0.04, 0.04])
POS_BOUND_M = 3.0  # positions are clipped to +-this: a part knocked to the floor stays in range
MAX_JOINT_SPEED = 20.0  # rad/s, m/s: velocities in the image-mode state are clipped to this
OBS_MODES = ("state", "image")


def check_env_args(obs_mode: str, render_mode: str | None, render_modes: list[str], max_steps) -> int:
    """ValueError naming the argument unless the env's common arguments are usable; the horizon."""
    if obs_mode not in OBS_MODES:
        raise ValueError(f"obs_mode must be one of {', '.join(OBS_MODES)}, got {obs_mode!r}")
    if render_mode is not None and render_mode not in render_modes:
        raise ValueError(f"render_mode must be one of {render_modes} or None, got {render_mode!r}")
    if isinstance(max_steps, bool) or int(max_steps) != max_steps or max_steps < 1:
        raise ValueError(f"max_steps must be an integer >= 1, got {max_steps!r}")
    return int(max_steps)


def state_bounds(layout: tuple[tuple[str, int], ...]) -> tuple[np.ndarray, np.ndarray]:
    """Low and high of a flat state observation, entry by entry of ``layout``: joint limits,
    the gripper's width, unit quaternions (``*quat_xyzw``), 0/1 cues (``*_flags``), differences of positions
    (``*minus*``: twice the position bound) and positions."""
    low, high = [], []
    for name, size in layout:
        if name == "joint_positions":
            lo, hi = JOINT_LOW, JOINT_HIGH
        elif name == "gripper_width":
            lo, hi = np.zeros(1), np.full(1, MAX_GRIPPER_WIDTH_M)
        elif name.endswith("quat_xyzw"):
            lo, hi = -np.ones(size), np.ones(size)
        elif name.endswith("_flags"):  # 0/1 cues
            lo, hi = np.zeros(size), np.ones(size)
        else:
            bound = 2 * POS_BOUND_M if "minus" in name else POS_BOUND_M
            lo, hi = np.full(size, -bound), np.full(size, bound)
        low.append(lo)
        high.append(hi)
    return np.concatenate(low).astype(np.float32), np.concatenate(high).astype(np.float32)


def joint_state_space() -> spaces.Box:
    """The ``state`` of an image observation: 9 joint positions and 9 joint velocities."""
    low = np.concatenate([JOINT_LOW, np.full(9, -MAX_JOINT_SPEED)]).astype(np.float32)
    high = np.concatenate([JOINT_HIGH, np.full(9, MAX_JOINT_SPEED)]).astype(np.float32)
    return spaces.Box(low, high, dtype=np.float32)


def joint_state(joints: np.ndarray, velocities: np.ndarray) -> np.ndarray:
    """An image observation's ``state``, clipped into ``joint_state_space``."""
    return np.concatenate([np.clip(joints, JOINT_LOW, JOINT_HIGH),
                           np.clip(velocities, -MAX_JOINT_SPEED, MAX_JOINT_SPEED)]).astype(np.float32)


def expert_steps_option(options: dict | None) -> int:
    """The ``expert_steps`` of a reset's options (0 when absent); ValueError naming what is wrong."""
    unknown = sorted(set(options or {}) - {"expert_steps"})
    if unknown:
        raise ValueError(f"reset options: unknown {', '.join(map(repr, unknown))} (known: 'expert_steps')")
    k = (options or {}).get("expert_steps", 0)
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 0:
        raise ValueError(f"reset options: expert_steps must be an integer >= 0, got {k!r}")
    return int(k)


SUBSTEPS_PER_ACTION = 16  # two 30 Hz control steps of 8 physics steps at 240 Hz: 1/15 s an action


class GridEnv(gym.Env):
    """The loop both grid scenes share: the hand's target on integer cells, the gripper's
    target width, the stable-step counter of the main task and the fixed horizon.

    A scene sets ``self.world`` and calls ``_init_grid``, and supplies ``_start_cell``,
    ``_read`` (joints, velocities and its state), ``_state_vector``, ``_images``,
    ``_condition`` (the main task holds now), ``_rewards`` and ``_info``."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 15}
    supports_expert_resets = True  # reset(options={"expert_steps": k}), see reset
    intentions: tuple[str, ...]  # the order of info["rewards"] and of SAC-Q's heads
    main_intention: str
    world: Any

    def _init_grid(self, obs_mode: str, max_steps: int, step_m: float, render_mode: str | None,
                   workspace_m: tuple[np.ndarray, np.ndarray], grid_origin: np.ndarray,
                   state_layout: tuple[tuple[str, int], ...], image_shape: tuple[int, ...],
                   cue_layout: tuple[tuple[str, int], ...] = ()) -> None:
        """``cue_layout``: 0/1 cues the scene appends to its state (``_append_cues``), () for none."""
        self.obs_mode = obs_mode
        self.max_steps = int(max_steps)
        self.step_m = float(step_m)
        self.render_mode = render_mode
        self.cell_low, self.cell_high = cell_limits(workspace_m[0], workspace_m[1], grid_origin, self.step_m)
        self._state_low, self._state_high = state_bounds(state_layout + cue_layout)
        self._recorded_size = sum(n for _, n in state_layout)  # what a bag holds: the state without cues
        self._cued = bool(cue_layout)
        if obs_mode == "state":
            self.observation_space = spaces.Box(self._state_low, self._state_high, dtype=np.float32)
        else:
            self.observation_space = spaces.Dict({"state": joint_state_space(),
                                                  "images": spaces.Box(0, 255, image_shape, np.uint8)})
        self.action_space = spaces.Discrete(N_ACTIONS)
        self._main_index = self.intentions.index(self.main_intention)
        self._cell: np.ndarray | None = None  # hand target, integer grid cell
        self._gripper_target_m = MAX_GRIPPER_WIDTH_M
        self._stable = 0
        self._steps = 0

    # -- what a scene supplies ------------------------------------------------------------
    def _start_cell(self) -> np.ndarray:
        raise NotImplementedError

    def _after_world_reset(self) -> None:
        """Anything a scene records at the start of an episode (before the first reading)."""

    def _read(self) -> tuple[np.ndarray, np.ndarray, Any]:
        raise NotImplementedError

    def _state_vector(self, joints: np.ndarray, state: Any) -> list[Any]:
        raise NotImplementedError

    def _images(self) -> np.ndarray:
        raise NotImplementedError

    def _condition(self, state: Any) -> bool:
        raise NotImplementedError

    def _rewards(self, state: Any, flat: np.ndarray) -> np.ndarray:
        """Every intention's reward for ``state``, whose state observation is ``flat``."""
        raise NotImplementedError

    def _info(self, rewards: np.ndarray, state: Any) -> dict[str, Any]:
        raise NotImplementedError

    def _expert(self) -> Callable[[np.ndarray], int]:
        """A fresh scripted expert of the scene: flat state observation -> action."""
        raise NotImplementedError

    # -- the shared loop ------------------------------------------------------------------
    def _observation(self, joints: np.ndarray, velocities: np.ndarray,
                     flat: np.ndarray) -> np.ndarray | dict[str, np.ndarray]:
        if self.obs_mode == "image":
            return {"state": joint_state(joints, velocities), "images": self._images()}
        return flat

    def _append_cues(self, state: np.ndarray) -> np.ndarray:
        """State observations (..., recorded size) with the scene's cues appended (cued scenes only)."""
        raise NotImplementedError

    def _flat_state(self, joints: np.ndarray, state: Any) -> np.ndarray:
        """The state observation (whatever ``obs_mode``): what the scene's expert reads."""
        vec = np.concatenate(self._state_vector(joints, state)).astype(np.float32)
        n = self._recorded_size
        vec = np.clip(vec, self._state_low[:n], self._state_high[:n])
        return self._append_cues(vec) if self._cued else vec

    def observation_of_recorded(self, obs: np.ndarray) -> np.ndarray:
        """This env's state observations from recorded ones (the state every bag holds): the
        cues appended when the env has them, computed as the live env computes them."""
        obs = np.asarray(obs, np.float32)
        return self._append_cues(obs) if self._cued and obs.shape[-1] == self._recorded_size else obs

    def _hand_cell(self) -> tuple[int, ...]:
        assert self._cell is not None  # after a reset
        return tuple(int(c) for c in self._cell)

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[Any, dict[str, Any]]:
        """Start an episode: the hand at the scene's start cell with the gripper open, the
        scene's objects dropped at random. The scene depends only on the env's RNG, so on
        ``seed``. ``options={"expert_steps": k}`` then lets the scene's scripted expert act
        k times (not counted in the horizon): a start along the expert's trajectory."""
        expert_steps = expert_steps_option(options)
        super().reset(seed=seed)
        self._cell = self._start_cell()
        self._gripper_target_m = MAX_GRIPPER_WIDTH_M
        self.world.reset(self.np_random, self._cell, self._gripper_target_m)
        self._after_world_reset()
        self._stable = 0
        joints, velocities, state = self._read()
        if expert_steps:
            expert = self._expert()
            for _ in range(expert_steps):
                joints, velocities, state = self._advance(expert(self._flat_state(joints, state)))
        self._steps = 0
        flat = self._flat_state(joints, state)  # once per reading: the rewards read it too
        rewards = self._rewards(state, flat)
        return self._observation(joints, velocities, flat), self._info(rewards, state)

    def _advance(self, action: int) -> tuple[np.ndarray, np.ndarray, Any]:
        """Act once on the grid, run the physics, count the main task's stable steps; the reading."""
        assert self._cell is not None  # after a reset
        self._gripper_target_m = act_on_grid(self.world, action, self._cell, self._gripper_target_m,
                                             self.cell_low, self.cell_high, SUBSTEPS_PER_ACTION)
        joints, velocities, state = self._read()
        self._stable = self._stable + 1 if self._condition(state) else 0
        return joints, velocities, state

    def step(self, action: int) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        """One discrete action (IntentionError unless an integer 0..7), then SUBSTEPS_PER_ACTION
        physics steps; returns the main reward, terminated=False, truncated at max_steps."""
        if self._cell is None:
            raise RuntimeError("call reset() before step()")
        joints, velocities, state = self._advance(action)
        self._steps += 1
        flat = self._flat_state(joints, state)  # once per reading: the rewards read it too
        rewards = self._rewards(state, flat)
        truncated = self._steps >= self.max_steps
        obs = self._observation(joints, velocities, flat)
        return obs, float(rewards[self._main_index]), False, truncated, self._info(rewards, state)

    def render(self) -> np.ndarray | None:
        """The scene's static RGB view when ``render_mode="rgb_array"``, else None."""
        if self.render_mode == "rgb_array":
            return self.world.static_image()
        return None

    def close(self) -> None:
        self.world.close()
