"""The stacking scene's flat state observation: its layout, and the rewards read from it alone.

The place intentions read the observation, not the simulator, so a recorded observation (a
bag) gives the same reward as the live scene did."""

from __future__ import annotations

import numpy as np

from sim_bridge.stacking.rewards import PLACE_REWARDS, StackRewardConfig, StackState, green_over_red, lift_reward

STATE_LAYOUT: tuple[tuple[str, int], ...] = (
    ("joint_positions", 9),  # 7 arm joints (rad), 2 finger joints (m)
    ("grasp_position", 3),  # point between the fingertips (m, base frame)
    ("gripper_width", 1),  # measured finger opening (m)
    ("green_position", 3),
    ("green_quat_xyzw", 4),
    ("red_position", 3),
    ("green_minus_grasp", 3),
    ("red_minus_green", 3),
)
STATE_SIZE = sum(n for _, n in STATE_LAYOUT)

GRASP = slice(9, 12)
WIDTH = 12
GREEN = slice(13, 16)
GREEN_QUAT = slice(16, 20)
RED = slice(20, 23)
_UPRIGHT = np.array([0.0, 0.0, 0.0, 1.0])

# Optional 0/1 cues appended to the state (``StackEnv(predicates=True)``, ids ``...Cues-v0``),
# computed from the state itself, as the assembly's (``sim_bridge.assembly.observation``):
# green: the grasp point over it (within half a 3 cm cell on both axes), held centred between
# closed fingers, lifted; over red: green's centre within the stack's 2 cm of red's, held low
# over red (``low_over_red``'s gap), resting on red (the stack's height); the gripper open.
# Each is a threshold of a few millimetres on one standardised input, which a small network
# otherwise has to learn from the few steps where it flips.
CUE_LAYOUT: tuple[tuple[str, int], ...] = (("green_flags", 3), ("over_red_flags", 3), ("gripper_open_flags", 1))
CUE_SIZE = sum(n for _, n in CUE_LAYOUT)
OVER_GREEN_M = 0.015
HELD_Z_M = 0.02  # the grasp point within this of green's centre vertically
HELD_WIDTH_M = 0.01  # the fingers within this of the cube's edge: closed on it


def observed_state(obs: np.ndarray) -> StackState:
    """What one state observation tells of the scene: red's orientation, touch, speeds and
    green's start are not observed (red upright, no touch, still, green's start at green)."""
    o = np.asarray(obs, dtype=float)
    return StackState(grasp_position=o[GRASP], gripper_width_m=float(o[WIDTH]), fingers_touch_green=False,
                      green_position=o[GREEN], green_quat_xyzw=o[GREEN_QUAT], red_position=o[RED],
                      red_quat_xyzw=_UPRIGHT, green_initial_position=o[GREEN], green_speed_m_s=0.0,
                      red_speed_m_s=0.0)


def rewards_from_observation(obs: np.ndarray, names: tuple[str, ...], cfg: StackRewardConfig) -> np.ndarray:
    """The place rewards ``names`` (of ``PLACE_REWARDS``) after each observation: float32
    (..., len(names)) from observations (..., STATE_SIZE, or with the cues appended)."""
    obs = np.asarray(obs)
    if obs.shape[-1] not in (STATE_SIZE, STATE_SIZE + CUE_SIZE):
        raise ValueError(f"place rewards need stacking state observations of {STATE_SIZE} floats, "
                         f"got shape {obs.shape}")
    obs = obs[..., :STATE_SIZE]
    unknown = [n for n in names if n not in PLACE_REWARDS]
    if unknown:
        raise ValueError(f"no observation reward {unknown}: known {', '.join(PLACE_REWARDS)}")
    rows = obs.reshape(-1, STATE_SIZE)
    out = np.array([[PLACE_REWARDS[n](observed_state(row), cfg) for n in names] for row in rows], np.float32)
    return out.reshape(*obs.shape[:-1], len(names))


def cues(obs: np.ndarray, cfg: StackRewardConfig) -> np.ndarray:
    """The ``CUE_LAYOUT`` cues of observations (..., >= STATE_SIZE): float32 (..., CUE_SIZE),
    each read through the rewards' own geometry (``green_over_red``, ``lift_reward``) from what
    the observation tells (``observed_state``: red upright, its orientation is not observed)."""
    obs = np.asarray(obs)
    rows = obs.reshape(-1, obs.shape[-1])[:, :STATE_SIZE]
    out = np.zeros((len(rows), CUE_SIZE), np.float32)
    for i, row in enumerate(rows):
        s = observed_state(row)
        to_green = np.asarray(s.green_position, float) - np.asarray(s.grasp_position, float)
        over_green = bool((np.abs(to_green[:2]) < OVER_GREEN_M).all())
        held = over_green and abs(to_green[2]) < HELD_Z_M and abs(s.gripper_width_m - cfg.box_size_m) < HELD_WIDTH_M
        offset, gap = green_over_red(s, cfg)
        over_red = offset < cfg.stack_xy_m
        low, on_red = over_red and cfg.hover_gap_m < gap <= cfg.low_gap_m, over_red and abs(gap) <= cfg.stack_z_m
        out[i] = (over_green, held, lift_reward(s, cfg) > 0, over_red, low, on_red,
                  s.gripper_width_m > cfg.released_width_m)
    return out.reshape(*obs.shape[:-1], CUE_SIZE)


def with_cues(obs: np.ndarray, cfg: StackRewardConfig) -> np.ndarray:
    """State observations (..., STATE_SIZE) with their cues appended: (..., STATE_SIZE + CUE_SIZE)."""
    obs = np.asarray(obs, np.float32)
    if obs.shape[-1] != STATE_SIZE:
        raise ValueError(f"cues are computed from stacking state observations of {STATE_SIZE} floats, "
                         f"got shape {obs.shape}")
    return np.concatenate([obs, cues(obs, cfg)], -1)
