"""The stacking scene's flat state observation: its layout, and the rewards read from it alone.

The place intentions read the observation, not the simulator, so a recorded observation (a
bag) gives the same reward as the live scene did."""

from __future__ import annotations

import numpy as np

from sim_bridge.stacking.rewards import PLACE_REWARDS, StackRewardConfig, StackState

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


def _half_heights(quat_xyzw: np.ndarray, box_size_m: float) -> np.ndarray:
    """``rewards._half_height`` over leading axes: the vertical half-extent of cubes (...,)."""
    q = np.asarray(quat_xyzw, dtype=float)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    n = (q * q).sum(-1)
    s = np.where(n > 0, 2.0 / np.maximum(n, 1e-12), 0.0)
    r20, r21, r22 = s * (x * z - w * y), s * (y * z + w * x), 1.0 - s * (x * x + y * y)
    return 0.5 * box_size_m * (np.abs(r20) + np.abs(r21) + np.abs(r22))


def cues(obs: np.ndarray, cfg: StackRewardConfig) -> np.ndarray:
    """The ``CUE_LAYOUT`` cues of observations (..., >= STATE_SIZE): float32 (..., CUE_SIZE).
    Red is read as upright, as ``observed_state`` does (its orientation is not observed)."""
    obs = np.asarray(obs, dtype=float)
    grasp, width, green, red = obs[..., GRASP], obs[..., WIDTH], obs[..., GREEN], obs[..., RED]
    to_green = green - grasp
    over_green = (np.abs(to_green[..., :2]) < OVER_GREEN_M).all(-1)
    held = over_green & (np.abs(to_green[..., 2]) < HELD_Z_M) & (np.abs(width - cfg.box_size_m) < HELD_WIDTH_M)
    green_bottom = green[..., 2] - _half_heights(obs[..., GREEN_QUAT], cfg.box_size_m)
    lifted = green_bottom - cfg.table_top_z_m > cfg.lift_m
    gap = green_bottom - (red[..., 2] + 0.5 * cfg.box_size_m)
    over_red = np.linalg.norm(green[..., :2] - red[..., :2], axis=-1) < cfg.stack_xy_m
    low = over_red & (gap > cfg.hover_gap_m) & (gap <= cfg.low_gap_m)
    on_red = over_red & (np.abs(gap) <= cfg.stack_z_m)
    released = width > cfg.released_width_m
    return np.stack([over_green, held, lifted, over_red, low, on_red, released], -1).astype(np.float32)


def with_cues(obs: np.ndarray, cfg: StackRewardConfig) -> np.ndarray:
    """State observations (..., STATE_SIZE) with their cues appended: (..., STATE_SIZE + CUE_SIZE)."""
    obs = np.asarray(obs, np.float32)
    if obs.shape[-1] != STATE_SIZE:
        raise ValueError(f"cues are computed from stacking state observations of {STATE_SIZE} floats, "
                         f"got shape {obs.shape}")
    return np.concatenate([obs, cues(obs, cfg)], -1)
