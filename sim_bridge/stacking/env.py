"""Gymnasium environment of SAC-Q's box-stacking task: put the green cube on the red one.

Actions (``Discrete(8)``, the order of ``skillgraph.wire.intentions.ACTIONS``): 0 forward (+x),
1 backward (-x), 2 left (+y), 3 right (-y), 4 up (+z), 5 down (-z) move the hand's *target*
one ``step_m`` cell on a grid (the target accumulates, clamped to the workspace box
``WORKSPACE_LOW_M``..``WORKSPACE_HIGH_M``: over the box region, the grasp point never lower
than 5 mm under a resting cube's centre, so the fingertips never reach the table); 6 open
and 7 close set the gripper's target width (0.08 m, 0 m). Every action then runs the same
``SUBSTEPS_PER_ACTION`` physics steps, so an action always takes 1/15 s of simulated time.

Observations:

* ``obs_mode="state"`` (default): a float32 vector laid out as ``STATE_LAYOUT``;
* ``obs_mode="image"``: ``Dict(state=<9 joint positions + 9 joint velocities>,
  images=uint8 (2, 64, 64, 3))``, the stereo "head" pair (left eye first).

Rewards: ``info["rewards"]`` holds every sparse 0/1 reward (float32, ``INTENTIONS``
order: reach, move, lift, hover, stack; with ``place_intentions``, registered as
``skillgraph/StackPlace-v0``, also place_over_red and release_on_red before stack;
``skillgraph/StackApproach-v0`` adds low_over_red between them; ``...Cues-v0`` appends
the 0/1 cues of ``observation.CUE_LAYOUT`` to the state observation)
after every step, for SAC-Q's scheduled intentions; the
returned ``reward`` is the main one (stack). ``info["success"]`` is the stack reward as bool.

Episodes have a fixed horizon: ``terminated`` is always False (SAC-Q switches intentions
within an episode, so the main task's success must not end it), ``truncated`` is True at
``max_steps``. A box pushed off the table does not end the episode either: the rewards that
need it just stay 0 (it cannot come back) and ``info["box_off_table"]`` says so.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from sim_bridge.robot.grid_env import SUBSTEPS_PER_ACTION, GridEnv, check_env_args
from sim_bridge.stacking.observation import CUE_LAYOUT, STATE_LAYOUT, STATE_SIZE, rewards_from_observation, with_cues
from sim_bridge.stacking.rewards import (
    PLACE_INTENTIONS,
    PLACE_REWARDS,
    StackConfigError,
    StackRewardConfig,
    StackState,
    all_rewards,
    stack_condition,
)
from sim_bridge.stacking.world import GRID_ORIGIN, HEAD_CAMERA, TABLE_CENTER, TABLE_SIZE, TABLE_TOP_Z_M, StackWorld
from skillgraph.wire.intentions import INTENTIONS

IMAGE_STATE_SIZE = 18  # joint positions + velocities in obs_mode "image"
Observation = np.ndarray | dict[str, np.ndarray]

# The hand starts over the middle of the box region, its grasp point 9 cm above grasp height
# (fingertips 4.7 cm above the cubes' tops): three "down" actions from a grasp.
START_POSITION_M = np.array([0.50, 0.0, 0.11])
# Hand-target workspace (m): the box region plus one 3 cm cell each side, grasp point from
# grasp height (k = 0) to 12 cm above it. For 3 cm steps that is 9 x 11 x 5 cells, x 0.38..0.62,
# y -0.15..0.15, z 0.02..0.14: small, so random exploration meets the cubes (see grid_actions.cell_limits).
WORKSPACE_LOW_M = np.array([0.38, -0.15, 0.02])
WORKSPACE_HIGH_M = np.array([0.62, 0.15, 0.14])

def place_intention_names(place_intentions: bool | tuple[str, ...]) -> tuple[str, ...]:
    """The observation-read intentions an env adds: True for ``PLACE_INTENTIONS``, or names of ``PLACE_REWARDS``."""
    if place_intentions is True:
        return PLACE_INTENTIONS
    if place_intentions is False:
        return ()
    names = tuple(place_intentions)
    unknown = [n for n in names if n not in PLACE_REWARDS]
    if unknown or len(set(names)) != len(names):
        raise StackConfigError(f"place_intentions {names}: each must be one of {', '.join(PLACE_REWARDS)}, once")
    return names


class StackEnv(GridEnv):
    """Stack the green cube on the red one with 8 discrete actions (see the module docstring)."""

    intentions: tuple[str, ...] = INTENTIONS
    main_intention = "stack"
    recorded_intentions: tuple[str, ...] = INTENTIONS  # what the graph's bags record

    def __init__(self, obs_mode: str = "state", max_steps: int = 120, step_m: float = 0.03,
                 reward_config: StackRewardConfig | None = None, render_mode: str | None = None,
                 gui: bool = False, place_intentions: bool | tuple[str, ...] = False,
                 predicates: bool = False) -> None:
        super().__init__()
        self._place = place_intention_names(place_intentions)
        if self._place:  # before the main task, which stays last
            self.intentions = (*INTENTIONS[:-1], *self._place, INTENTIONS[-1])
        max_steps = check_env_args(obs_mode, render_mode, self.metadata["render_modes"], max_steps)
        if not np.isfinite(step_m) or not 0.005 <= step_m <= 0.06:
            raise ValueError(f"step_m must be in [0.005, 0.06] m, got {step_m!r}")
        self.reward_config = reward_config if reward_config is not None else StackRewardConfig()
        if not isinstance(self.reward_config, StackRewardConfig):
            raise StackConfigError(f"reward_config must be a StackRewardConfig, got {type(reward_config).__name__}")
        if self.reward_config.table_top_z_m != TABLE_TOP_Z_M:
            raise StackConfigError(f"reward_config.table_top_z_m={self.reward_config.table_top_z_m} but the "
                                   f"scene's table top is at {TABLE_TOP_Z_M} m")
        if not 0.02 <= self.reward_config.box_size_m <= 0.07:
            raise StackConfigError(f"reward_config.box_size_m must be in [0.02, 0.07] m for the Panda's "
                                   f"0.08 m gripper, got {self.reward_config.box_size_m}")
        self.world = StackWorld(gui=gui, step_m=float(step_m), box_size_m=self.reward_config.box_size_m)
        self.predicates = bool(predicates)
        self._init_grid(obs_mode, max_steps, step_m, render_mode, (WORKSPACE_LOW_M, WORKSPACE_HIGH_M), GRID_ORIGIN,
                        STATE_LAYOUT, (2, HEAD_CAMERA.height, HEAD_CAMERA.width, 3),
                        CUE_LAYOUT if self.predicates else ())
        self.start_cell = np.clip(np.round((START_POSITION_M - GRID_ORIGIN) / self.step_m).astype(int),
                                  self.cell_low, self.cell_high)
        self._green_start = np.zeros(3)

    def _start_cell(self) -> np.ndarray:
        return self.start_cell.copy()

    def _expert(self) -> Callable[[np.ndarray], int]:
        from sim_bridge.stacking.expert import StackExpert

        return StackExpert(step_m=self.step_m, box_size_m=self.reward_config.box_size_m).act

    def _after_world_reset(self) -> None:
        self._green_start = self.world.box_state(self.world.green).position

    def _read(self) -> tuple[np.ndarray, np.ndarray, StackState]:
        w = self.world
        joints, velocities, _ = w.robot.joint_state()
        grasp = w.grasp_position()
        green, red = w.box_state(w.green), w.box_state(w.red)
        state = StackState(
            grasp_position=grasp, gripper_width_m=float(joints[7] + joints[8]),
            fingers_touch_green=w.fingers_touch(w.green),
            green_position=green.position, green_quat_xyzw=green.quat_xyzw,
            red_position=red.position, red_quat_xyzw=red.quat_xyzw,
            green_initial_position=self._green_start,
            green_speed_m_s=float(np.linalg.norm(green.linear_velocity)),
            red_speed_m_s=float(np.linalg.norm(red.linear_velocity)),
        )
        return joints, velocities, state

    def _state_vector(self, joints: np.ndarray, s: StackState) -> list[Any]:
        return [joints, s.grasp_position, [s.gripper_width_m], s.green_position, s.green_quat_xyzw,
                s.red_position, s.green_position - s.grasp_position, s.red_position - s.green_position]

    def _append_cues(self, state: np.ndarray) -> np.ndarray:
        return with_cues(state, self.reward_config)

    def _images(self) -> np.ndarray:
        return self.world.head_images()

    def _condition(self, s: StackState) -> bool:
        return stack_condition(s, self.reward_config)

    def _rewards(self, s: StackState, flat: np.ndarray) -> np.ndarray:
        full = all_rewards(s, self.reward_config, self._stable)
        if not self._place:
            return full
        return self.task_rewards(full, flat)  # the place rewards read the observation, as from a bag

    def task_rewards(self, full: np.ndarray, obs: np.ndarray | None = None) -> np.ndarray:
        """This env's rewards from the ``INTENTIONS`` ones (last axis) and the state observations
        they came with (the one after each action): what a recorded episode is worth here."""
        if not self._place:
            return full
        if obs is None:
            raise ValueError("the place intentions are read from the observations: task_rewards needs them")
        place = rewards_from_observation(obs, self._place, self.reward_config)
        full = np.asarray(full)
        return np.concatenate([full[..., :-1], place, full[..., -1:]], axis=-1).astype(np.float32)

    def _info(self, rewards: np.ndarray, s: StackState) -> dict[str, Any]:
        off = bool(min(s.green_position[2], s.red_position[2]) < TABLE_TOP_Z_M - 0.01
                   or np.any(np.abs(np.array([s.green_position[:2], s.red_position[:2]]) - TABLE_CENTER[:2])
                             > np.array(TABLE_SIZE[:2]) / 2.0))
        return {"rewards": rewards, "success": bool(rewards[self._main_index] > 0),
                "steps": self._steps, "stable_steps": self._stable, "box_off_table": off,
                "hand_cell": self._hand_cell()}


__all__ = ["SUBSTEPS_PER_ACTION", "StackEnv", "STATE_LAYOUT", "STATE_SIZE"]
