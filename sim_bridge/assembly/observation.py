"""The assembly's flat state observation: its layout, and what can be read from it alone.

The scripted expert and the grasp rewards read the observation, not the simulator, so a
recorded observation (a bag) gives the same answer as the live scene did."""

from __future__ import annotations

import numpy as np

from sim_bridge.assembly.parts import PART_NAMES, PARTS, RADIAL_CLEARANCE_M
from sim_bridge.assembly.rewards import AssemblyRewardConfig, PartState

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

# Optional cues appended to the state (``AssemblyEnv(predicates=True)``), 0/1 per part in
# PART_NAMES order, computed from the state itself: the grasp point over the part's cell
# (within half a 3 cm cell on both axes), the part held centred, the part seated. Each is a
# sharp threshold on a few millimetres of one input that a small network, on standardised
# inputs, otherwise has to learn from the few steps where it flips.
PREDICATE_LAYOUT: tuple[tuple[str, int], ...] = (("over_part_flags", 6), ("held_flags", 6), ("seated_flags", 6))
PREDICATE_SIZE = sum(n for _, n in PREDICATE_LAYOUT)
OVER_PART_M = 0.015
# More cues after those (``AssemblyEnv(seat_cues=True)``): each part within half a cell of its
# own shaft's axis horizontally and not yet seated -- over its seat, where letting go places
# it; the traced failures drop a part one cell beside its shaft.
SEAT_CUE_LAYOUT: tuple[tuple[str, int], ...] = (("over_seat_flags", 6),)
SEAT_CUE_SIZE = sum(n for _, n in SEAT_CUE_LAYOUT)

GRASP = slice(9, 12)
WIDTH = 12
_PART0 = 13
_PART_STRIDE = sum(n for _, n in _PART_FIELDS)


def part_position(obs: np.ndarray, name: str) -> np.ndarray:
    """The centre of part ``name``, (..., 3), from observations (..., STATE_SIZE)."""
    base = _PART0 + _PART_STRIDE * PART_NAMES.index(name)
    return np.asarray(obs[..., base:base + 3], dtype=float)


def part_states(obs: np.ndarray) -> dict[str, PartState]:
    """The parts' poses from one state observation (speed and touch are not observed: 0, False)."""
    out = {}
    for n, name in enumerate(PART_NAMES):
        base = _PART0 + _PART_STRIDE * n
        out[name] = PartState(obs[base:base + 3], obs[base + 3:base + 7], 0.0, False)
    return out


def held_centred(name: str, position: np.ndarray, grasp: np.ndarray, width: np.ndarray | float,
                 cfg: AssemblyRewardConfig) -> np.ndarray:
    """Part ``name`` sits centred between the fingers, which are closed on it: its centre within
    ``grasp_xy_m`` / ``grasp_z_m`` of the grasp point and the gripper as wide as the part
    (within ``grasp_width_m``). Broadcasts over leading axes; a bool array."""
    offset = np.asarray(position, dtype=float) - np.asarray(grasp, dtype=float)
    grip = 2.0 * PARTS[name].outer_apothem_m
    return ((np.linalg.norm(offset[..., :2], axis=-1) < cfg.grasp_xy_m)
            & (np.abs(offset[..., 2]) < cfg.grasp_z_m)
            & (np.abs(np.asarray(width, dtype=float) - grip) < cfg.grasp_width_m))


def seated_flags(obs: np.ndarray, cfg: AssemblyRewardConfig) -> np.ndarray:
    """``rewards.seated`` of every part from observations (..., >= STATE_SIZE): bool (..., 6)."""
    cos_max = np.cos(np.radians(cfg.max_tilt_deg))
    cols = []
    for n, name in enumerate(PART_NAMES):
        base = _PART0 + _PART_STRIDE * n
        pos, q = np.asarray(obs[..., base:base + 3], float), np.asarray(obs[..., base + 3:base + 7], float)
        norm = np.maximum((q * q).sum(-1), 1e-12)
        upright = 1.0 - 2.0 * (q[..., 0] ** 2 + q[..., 1] ** 2) / norm >= cos_max
        spec = PARTS[name]
        around = np.linalg.norm(pos[..., :2] - spec.shaft_xy, axis=-1) <= RADIAL_CLEARANCE_M + cfg.axis_tolerance_m
        level = np.abs(pos[..., 2] - spec.height_m / 2.0 - spec.seat_z_m) <= cfg.seat_tolerance_m
        cols.append(upright & around & level)
    return np.stack(cols, axis=-1)


def predicates(obs: np.ndarray, cfg: AssemblyRewardConfig) -> np.ndarray:
    """The ``PREDICATE_LAYOUT`` cues of observations (..., >= STATE_SIZE): float32 (..., 18)."""
    obs = np.asarray(obs)
    grasp, width = np.asarray(obs[..., GRASP], float), obs[..., WIDTH]
    over = [(np.abs(part_position(obs, n)[..., :2] - grasp[..., :2]) < OVER_PART_M).all(-1) for n in PART_NAMES]
    held = [held_centred(n, part_position(obs, n), grasp, width, cfg) for n in PART_NAMES]
    return np.concatenate([np.stack(over, -1), np.stack(held, -1), seated_flags(obs, cfg)], -1).astype(np.float32)


def over_seat_flags(obs: np.ndarray, cfg: AssemblyRewardConfig) -> np.ndarray:
    """The ``SEAT_CUE_LAYOUT`` cues of observations (..., >= STATE_SIZE): bool (..., 6)."""
    over = [np.linalg.norm(part_position(obs, n)[..., :2] - PARTS[n].shaft_xy, axis=-1) < OVER_PART_M
            for n in PART_NAMES]
    return np.stack(over, -1) & ~seated_flags(obs, cfg)


def with_predicates(obs: np.ndarray, cfg: AssemblyRewardConfig, seats: bool = False) -> np.ndarray:
    """State observations (..., STATE_SIZE) with their cues appended: (..., STATE_SIZE + 18), and
    with ``seats`` the 6 over-seat cues after them (..., STATE_SIZE + 24)."""
    obs = np.asarray(obs, np.float32)
    if obs.shape[-1] != STATE_SIZE:
        raise ValueError(f"cues are computed from assembly state observations of {STATE_SIZE} floats, "
                         f"got shape {obs.shape}")
    extra = [over_seat_flags(obs, cfg).astype(np.float32)] if seats else []
    return np.concatenate([obs, predicates(obs, cfg), *extra], -1)


def grasp_rewards(obs: np.ndarray, names: tuple[str, ...], cfg: AssemblyRewardConfig) -> np.ndarray:
    """``grasp_<p>`` for each part of ``names``, float32 (..., len(names)), from observations
    (..., STATE_SIZE, or with the cues appended): 1 where ``held_centred``."""
    obs = np.asarray(obs)
    if obs.shape[-1] not in (STATE_SIZE, STATE_SIZE + PREDICATE_SIZE, STATE_SIZE + PREDICATE_SIZE + SEAT_CUE_SIZE):
        raise ValueError(f"grasp rewards need assembly state observations of {STATE_SIZE} floats, "
                         f"got shape {obs.shape}")
    grasp, width = obs[..., GRASP], obs[..., WIDTH]
    cols = [held_centred(n, part_position(obs, n), grasp, width, cfg) for n in names]
    return np.stack(cols, axis=-1).astype(np.float32)
