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
    (..., len(names)) from observations (..., STATE_SIZE)."""
    obs = np.asarray(obs)
    if obs.shape[-1] != STATE_SIZE:
        raise ValueError(f"place rewards need stacking state observations of {STATE_SIZE} floats, "
                         f"got shape {obs.shape}")
    unknown = [n for n in names if n not in PLACE_REWARDS]
    if unknown:
        raise ValueError(f"no observation reward {unknown}: known {', '.join(PLACE_REWARDS)}")
    rows = obs.reshape(-1, STATE_SIZE)
    out = np.array([[PLACE_REWARDS[n](observed_state(row), cfg) for n in names] for row in rows], np.float32)
    return out.reshape(*obs.shape[:-1], len(names))
