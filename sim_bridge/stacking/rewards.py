"""Sparse 0/1 rewards of the box-stacking scene (SAC-Q's intentions), free of PyBullet.

The five rewards come in ``skillgraph.wire.intentions.INTENTIONS`` order (the report's four plus hover):

* ``reach``: the grasp point (between the fingertips) is within ``reach_m`` of the green
  box's centre;
* ``move``: the green box's centre has moved more than ``move_m`` horizontally from where
  it came to rest after the reset;
* ``lift``: the green box's lowest corner is more than ``lift_m`` above the table top;
* ``hover``: lifted, and held over the red box (centres within ``hover_xy_m``
  horizontally, green bottom more than ``hover_gap_m`` above red top);
* ``place_over_red`` and ``release_on_red`` (optional, ``PLACE_INTENTIONS``, not among
  ``INTENTIONS``): green lifted with its centre within ``place_xy_m`` of red's horizontally
  (a region of about 5 x 5 grid cells: the wide stepping stone before hover, SAC-X's
  place-wide); green resting on red (the stack's tolerances) with the gripper open, the
  instant of letting go (no stable streak). Both read only what the observation holds
  (``rewards_from_observation``), so recorded episodes get them too;
* ``stack`` (the main task): the green box rests on the red one (centres within
  ``stack_xy_m`` horizontally, green bottom within ``stack_z_m`` of red top), the gripper
  has let go (width above ``released_width_m`` and no finger touching green), both boxes
  are nearly still (speeds below ``max_box_speed_m_s``), and all that has held for
  ``stable_steps`` consecutive actions. The env keeps the counter
  (``stack_condition`` tells it whether to count up or reset); ``stack_reward`` reads it.

Positions in metres in the robot base frame (z up, the table top at ``table_top_z_m``),
quaternions (x, y, z, w) as PyBullet returns them, speeds in m/s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim_bridge.robot.reward_config import check_reward_config
from skillgraph.errors import SkillgraphError
from skillgraph.wire.intentions import INTENTIONS

BOX_SIZE_M = 0.05  # edge of both cubes; the Panda's fingers open to 0.08 m


class StackConfigError(SkillgraphError, ValueError):
    """A reward threshold or scene parameter of the stacking task that is not usable."""


@dataclass(frozen=True)
class StackRewardConfig:
    """Thresholds of the sparse rewards (metres, m/s, actions)."""

    reach_m: float = 0.04
    move_m: float = 0.05
    lift_m: float = 0.04  # below the cube's 5 cm, so a green cube stacked on red counts as lifted
    stack_xy_m: float = 0.02
    stack_z_m: float = 0.01
    hover_xy_m: float = 0.03  # hover: green held over red within this (looser than stacking)
    hover_gap_m: float = 0.005  # ... with its bottom at least this far above red's top
    released_width_m: float = 0.06  # the gripper counts as open above this width (box: 0.05)
    place_xy_m: float = 0.065  # place_over_red: green's centre within this of red's (2 cells and a bit)
    low_gap_m: float = 0.035  # low_over_red: green's bottom at most this above red's top (one step and a bit)
    max_box_speed_m_s: float = 0.05
    stable_steps: int = 2
    box_size_m: float = BOX_SIZE_M
    table_top_z_m: float = 0.0  # a height, not a threshold: any finite value

    def __post_init__(self) -> None:
        check_reward_config(self, StackConfigError, signed=("table_top_z_m",), positive=("box_size_m",))


@dataclass(frozen=True)
class StackState:
    """What the rewards read from the scene after one action."""

    grasp_position: np.ndarray  # (3,) grasp point between the fingertips
    gripper_width_m: float  # measured finger opening
    fingers_touch_green: bool  # either finger in contact with the green box
    green_position: np.ndarray  # (3,) box centre
    green_quat_xyzw: np.ndarray  # (4,)
    red_position: np.ndarray  # (3,)
    red_quat_xyzw: np.ndarray  # (4,)
    green_initial_position: np.ndarray  # (3,) green's centre after the reset settled
    green_speed_m_s: float  # linear speed of the box centre
    red_speed_m_s: float


def _half_height(quat_xyzw: np.ndarray, box_size_m: float) -> float:
    """Vertical half-extent of a cube with orientation ``quat_xyzw`` (box_size/2 when upright)."""
    x, y, z, w = (float(v) for v in quat_xyzw)
    n = x * x + y * y + z * z + w * w
    s = 2.0 / n if n > 0 else 0.0
    # Third row of the rotation matrix: how much each box axis points up.
    r20, r21, r22 = s * (x * z - w * y), s * (y * z + w * x), 1.0 - s * (x * x + y * y)
    return 0.5 * box_size_m * (abs(r20) + abs(r21) + abs(r22))


def green_bottom_z(state: StackState, cfg: StackRewardConfig) -> float:
    """Height of the green box's lowest corner."""
    return float(state.green_position[2]) - _half_height(state.green_quat_xyzw, cfg.box_size_m)


def red_top_z(state: StackState, cfg: StackRewardConfig) -> float:
    """Height of the red box's highest corner."""
    return float(state.red_position[2]) + _half_height(state.red_quat_xyzw, cfg.box_size_m)


def green_over_red(state: StackState, cfg: StackRewardConfig) -> tuple[float, float]:
    """(green's centre from red's horizontally, green's bottom above red's top): what the place,
    hover and stack tests read."""
    offset = float(np.linalg.norm(np.asarray(state.green_position)[:2] - np.asarray(state.red_position)[:2]))
    return offset, green_bottom_z(state, cfg) - red_top_z(state, cfg)


def reach_reward(state: StackState, cfg: StackRewardConfig) -> float:
    d = np.linalg.norm(np.asarray(state.grasp_position) - np.asarray(state.green_position))
    return 1.0 if d < cfg.reach_m else 0.0


def move_reward(state: StackState, cfg: StackRewardConfig) -> float:
    d = np.linalg.norm(np.asarray(state.green_position)[:2] - np.asarray(state.green_initial_position)[:2])
    return 1.0 if d > cfg.move_m else 0.0


def lift_reward(state: StackState, cfg: StackRewardConfig) -> float:
    return 1.0 if green_bottom_z(state, cfg) - cfg.table_top_z_m > cfg.lift_m else 0.0


def hover_reward(state: StackState, cfg: StackRewardConfig) -> float:
    """Green lifted and held over red: the last auxiliary before stacking."""
    offset, gap = green_over_red(state, cfg)
    return 1.0 if offset < cfg.hover_xy_m and gap > cfg.hover_gap_m and lift_reward(state, cfg) > 0 else 0.0


def place_over_red_reward(state: StackState, cfg: StackRewardConfig) -> float:
    """Green lifted and anywhere over the region around red: the wide stepping stone to hover."""
    offset, gap = green_over_red(state, cfg)
    above = gap > cfg.hover_gap_m  # held, not resting on it
    return 1.0 if offset < cfg.place_xy_m and above and lift_reward(state, cfg) > 0 else 0.0


def release_on_red_reward(state: StackState, cfg: StackRewardConfig) -> float:
    """Green rests on red within the stack's tolerances and the gripper is open, this instant."""
    offset, gap = green_over_red(state, cfg)
    released = state.gripper_width_m > cfg.released_width_m
    return 1.0 if offset < cfg.stack_xy_m and abs(gap) <= cfg.stack_z_m and released else 0.0


def low_over_red_reward(state: StackState, cfg: StackRewardConfig) -> float:
    """Green held low over red within the stack's tolerance: one opening of the gripper from a stack."""
    offset, gap = green_over_red(state, cfg)
    low = cfg.hover_gap_m < gap <= cfg.low_gap_m  # above red's top (held), not far above it
    return 1.0 if offset < cfg.stack_xy_m and low and lift_reward(state, cfg) > 0 else 0.0


# The rewards read from the state observation alone (sim_bridge.stacking.observation).
PLACE_REWARDS = {"place_over_red": place_over_red_reward, "low_over_red": low_over_red_reward,
                 "release_on_red": release_on_red_reward}
PLACE_INTENTIONS: tuple[str, ...] = ("place_over_red", "release_on_red")  # skillgraph/StackPlace-v0
APPROACH_INTENTIONS: tuple[str, ...] = ("place_over_red", "low_over_red", "release_on_red")  # StackApproach-v0


def stack_condition(state: StackState, cfg: StackRewardConfig) -> bool:
    """Green rests on red and the gripper has let go, this instant (the env counts the streak)."""
    offset, gap = green_over_red(state, cfg)
    released = state.gripper_width_m > cfg.released_width_m and not state.fingers_touch_green
    still = state.green_speed_m_s < cfg.max_box_speed_m_s and state.red_speed_m_s < cfg.max_box_speed_m_s
    return bool(offset < cfg.stack_xy_m and abs(gap) <= cfg.stack_z_m and released and still)


def stack_reward(state: StackState, cfg: StackRewardConfig, stable_count: int) -> float:
    """1 when the stack condition holds now and has held for ``stable_steps`` actions
    (``stable_count`` includes this one)."""
    return 1.0 if stack_condition(state, cfg) and stable_count >= cfg.stable_steps else 0.0


def all_rewards(state: StackState, cfg: StackRewardConfig, stable_count: int) -> np.ndarray:
    """The rewards as float32 (len(INTENTIONS),), in INTENTIONS order."""
    values = {
        "reach": reach_reward(state, cfg),
        "move": move_reward(state, cfg),
        "lift": lift_reward(state, cfg),
        "hover": hover_reward(state, cfg),
        "stack": stack_reward(state, cfg, stable_count),
    }
    return np.array([values[name] for name in INTENTIONS], dtype=np.float32)
