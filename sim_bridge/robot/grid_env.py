"""What the grid scenes' Gymnasium envs (stacking, assembly) share: argument checks, the
bounds of their flat state observations and the joint state of their image observations."""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

from sim_bridge.robot.panda import MAX_GRIPPER_WIDTH_M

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
    the gripper's width, unit quaternions (``*quat_xyzw``), differences of positions
    (``*minus*``: twice the position bound) and positions."""
    low, high = [], []
    for name, size in layout:
        if name == "joint_positions":
            lo, hi = JOINT_LOW, JOINT_HIGH
        elif name == "gripper_width":
            lo, hi = np.zeros(1), np.full(1, MAX_GRIPPER_WIDTH_M)
        elif name.endswith("quat_xyzw"):
            lo, hi = -np.ones(size), np.ones(size)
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
