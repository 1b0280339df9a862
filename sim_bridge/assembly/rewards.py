"""Sparse 0/1 rewards of the gear-assembly scene, free of PyBullet.

For every part ``p`` of ``parts.PART_NAMES`` (in that order, one block per kind):

* ``lift_<p>``: grasped and lifted -- a finger touches ``p`` and its bottom is more than
  ``lift_m`` above the table (higher than any seat, so a part resting on its shaft does not count);
* ``near_<p>``: ``p`` is close to the shaft it belongs on -- its centre within ``near_xy_m`` of
  the shaft's axis horizontally and its bottom less than ``near_z_m`` above the shaft's top
  (held over the shaft about to go on, or already on it);
* ``placed_<p>``: seated, the check the report calls the difficulty of telling whether the
  gears are assembled properly (see ``seated``): on its own shaft, at its own level of the
  stack, upright, let go of;
* ``grasp_<p>`` (optional, ``GRASP_INTENTIONS``, not among ``INTENTIONS``): held centred
  between closed fingers, read from the observation alone (``observation.held_centred``) so
  recorded episodes get it too; the grasp that lifts a part without losing it on the way;
* ``assemble`` (the main task): every part placed, all of them nearly still, for
  ``stable_steps`` consecutive actions (the env keeps the streak, as in stacking).

The placement check, read from the scene's poses only (no contact query needed):

1. upright: the part's axis within ``max_tilt_deg`` of vertical;
2. around its shaft: the part's centre within ``RADIAL_CLEARANCE_M + axis_tolerance_m`` of its
   shaft's axis horizontally -- a ring whose bore is around the shaft can be no farther;
3. at its level: its bottom within ``seat_tolerance_m`` of its seat (the plate for a spacer,
   the spacer's top for a gear) -- a gear that went on before its spacer sits 2 cm low and fails;
4. let go of: no finger touches it.

Positions in metres in the robot base frame (table top at z = 0), quaternions (x, y, z, w).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sim_bridge.assembly.parts import PART_NAMES, PARTS, RADIAL_CLEARANCE_M, SHAFT_TOP_Z_M
from sim_bridge.robot.reward_config import check_reward_config
from skillgraph.errors import SkillgraphError

MAIN_INTENTION = "assemble"
INTENTIONS: tuple[str, ...] = (
    tuple(f"lift_{p}" for p in PART_NAMES) + tuple(f"near_{p}" for p in PART_NAMES)
    + tuple(f"placed_{p}" for p in PART_NAMES) + (MAIN_INTENTION,)
)
MAIN_INDEX = INTENTIONS.index(MAIN_INTENTION)
GRASP_INTENTIONS: tuple[str, ...] = tuple(f"grasp_{p}" for p in PART_NAMES)


class AssemblyConfigError(SkillgraphError, ValueError):
    """A reward threshold of the assembly task that is not usable."""


@dataclass(frozen=True)
class AssemblyRewardConfig:
    """Thresholds of the sparse rewards (metres, degrees, m/s, actions)."""

    lift_m: float = 0.04
    near_xy_m: float = 0.02
    near_z_m: float = 0.03
    max_tilt_deg: float = 10.0
    axis_tolerance_m: float = 0.002
    seat_tolerance_m: float = 0.004
    max_part_speed_m_s: float = 0.05
    stable_steps: int = 2
    # grasp_<p> (the optional grasp intentions, see observation.held_centred): the part's
    # centre this close to the grasp point, the gripper this close to the part's width.
    grasp_xy_m: float = 0.012
    grasp_z_m: float = 0.012
    grasp_width_m: float = 0.008

    def __post_init__(self) -> None:
        check_reward_config(self, AssemblyConfigError)


@dataclass(frozen=True)
class PartState:
    position: np.ndarray  # (3,) centre of the ring
    quat_xyzw: np.ndarray  # (4,)
    speed_m_s: float  # linear speed of the centre
    touched: bool  # a finger touches it


@dataclass(frozen=True)
class AssemblyState:
    """What the rewards read from the scene after one action."""

    parts: dict[str, PartState]  # every name of PART_NAMES


def axis_tilt_deg(quat_xyzw) -> float:
    """Angle between a body's z axis and the world's vertical."""
    x, y, _, _ = (float(v) for v in quat_xyzw)
    n = float(np.dot(quat_xyzw, quat_xyzw))
    cos_tilt = 1.0 - 2.0 * (x * x + y * y) / n if n > 0 else 1.0
    return math.degrees(math.acos(max(-1.0, min(1.0, cos_tilt))))


def bottom_z(name: str, part: PartState) -> float:
    """Height of an upright part's bottom face (the tilt check guards the rest)."""
    return float(part.position[2]) - PARTS[name].height_m / 2.0


def axis_offset_m(name: str, part: PartState) -> float:
    """Horizontal distance of the part's centre from its own shaft's axis."""
    return float(np.linalg.norm(np.asarray(part.position)[:2] - PARTS[name].shaft_xy))


def seated(name: str, part: PartState, cfg: AssemblyRewardConfig) -> bool:
    """The placement check of the module docstring, steps 1-3 (placement adds 4, let go)."""
    return (axis_tilt_deg(part.quat_xyzw) <= cfg.max_tilt_deg
            and axis_offset_m(name, part) <= RADIAL_CLEARANCE_M + cfg.axis_tolerance_m
            and abs(bottom_z(name, part) - PARTS[name].seat_z_m) <= cfg.seat_tolerance_m)


def lift_reward(name: str, part: PartState, cfg: AssemblyRewardConfig) -> float:
    return 1.0 if part.touched and bottom_z(name, part) > cfg.lift_m else 0.0


def near_reward(name: str, part: PartState, cfg: AssemblyRewardConfig) -> float:
    close = axis_offset_m(name, part) < cfg.near_xy_m and bottom_z(name, part) < SHAFT_TOP_Z_M + cfg.near_z_m
    return 1.0 if close else 0.0


def placed_reward(name: str, part: PartState, cfg: AssemblyRewardConfig) -> float:
    return 1.0 if seated(name, part, cfg) and not part.touched else 0.0


def assembly_condition(state: AssemblyState, cfg: AssemblyRewardConfig) -> bool:
    """Every part placed and nearly still, this instant (the env counts the streak)."""
    return all(placed_reward(n, p, cfg) > 0 and p.speed_m_s < cfg.max_part_speed_m_s
               for n, p in state.parts.items())


def all_rewards(state: AssemblyState, cfg: AssemblyRewardConfig, stable_count: int) -> np.ndarray:
    """The rewards as float32 (len(INTENTIONS),), in INTENTIONS order; ``stable_count`` is
    the number of consecutive actions (this one included) the assembly condition has held."""
    missing = set(PART_NAMES) - set(state.parts)
    if missing:
        raise AssemblyConfigError(f"AssemblyState lacks parts {sorted(missing)}")
    parts = state.parts
    out = np.zeros(len(INTENTIONS), dtype=np.float32)
    n = len(PART_NAMES)
    for i, name in enumerate(PART_NAMES):
        out[i] = lift_reward(name, parts[name], cfg)
        out[n + i] = near_reward(name, parts[name], cfg)
        out[2 * n + i] = placed_reward(name, parts[name], cfg)
    out[MAIN_INDEX] = 1.0 if assembly_condition(state, cfg) and stable_count >= cfg.stable_steps else 0.0
    return out
