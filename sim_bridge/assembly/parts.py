"""Geometry of the gear-assembly scene, free of PyBullet: the base, its shafts and the six parts.

A base plate fixed to the table carries three vertical shafts, A, B and C, in a row along
y (12 cm apart: a finger beside a gear on one shaft stays clear of the gear on the next).
Six loose parts start flat on the table: for each shaft a spacer and a gear, each an
octagonal ring (a compound of eight boxes) whose bore clears the shaft by
``RADIAL_CLEARANCE_M``. The end configuration: on every shaft its spacer on the plate and its
gear on the spacer. A gear put on before its spacer sits on the plate, 2 cm too low, and
then blocks the spacer: the scene itself enforces the order. Valid orders: any order in which
each spacer goes on before the gear of its shaft (the shafts in any order, interleaved or not:
6! / 2^3 = 90 orders).

Heights are in metres above the table top (z = 0); x, y in the robot base frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

# The base plate (static): its top is where spacers sit.
PLATE_CENTER_M = (0.62, 0.0, 0.005)
PLATE_SIZE_M = (0.08, 0.34, 0.01)
PLATE_TOP_Z_M = PLATE_CENTER_M[2] + PLATE_SIZE_M[2] / 2.0

SHAFT_RADIUS_M = 0.007
SHAFT_TOP_Z_M = 0.075  # 2 cm above a seated gear: a part let go 3 cm over its seat is 1.5 cm on the shaft
SHAFTS: dict[str, tuple[float, float]] = {  # name -> (x, y) of the axis, on cells of the hand's grid
    "a": (0.62, -0.12),
    "b": (0.62, 0.0),
    "c": (0.62, 0.12),
}

BORE_APOTHEM_M = 0.011  # inner flat-to-centre distance of every ring
RADIAL_CLEARANCE_M = BORE_APOTHEM_M - SHAFT_RADIUS_M  # 4 mm
RING_SEGMENTS = 8


@dataclass(frozen=True)
class PartSpec:
    """One loose part: an octagonal ring on one shaft, at one level of that shaft's stack."""

    name: str
    kind: str  # "spacer" or "gear"
    shaft: str  # the shaft it belongs on
    outer_apothem_m: float  # flat-to-centre: what the fingers close on
    height_m: float
    mass_kg: float
    rgba: tuple[float, float, float, float]
    below: tuple[str, ...]  # parts that must be on the shaft under it

    @property
    def seat_z_m(self) -> float:
        """Height of the part's bottom face when seated in the end configuration."""
        return PLATE_TOP_Z_M + sum(PARTS[n].height_m for n in self.below)

    @property
    def shaft_xy(self) -> np.ndarray:
        return np.array(SHAFTS[self.shaft])


SPACER_HEIGHT_M = 0.020
GEAR_HEIGHT_M = 0.025
_COLOURS = {"a": (0.85, 0.15, 0.12), "b": (0.15, 0.65, 0.20), "c": (0.15, 0.35, 0.85)}


def _parts() -> dict[str, PartSpec]:
    out = {}
    for shaft, rgb in _COLOURS.items():
        r, g, b = (0.55 + 0.45 * c for c in rgb)
        pale = (r, g, b)
        out[f"spacer_{shaft}"] = PartSpec(f"spacer_{shaft}", "spacer", shaft, 0.019, SPACER_HEIGHT_M, 0.03,
                                          (*pale, 1.0), ())
        out[f"gear_{shaft}"] = PartSpec(f"gear_{shaft}", "gear", shaft, 0.029, GEAR_HEIGHT_M, 0.06,
                                        (*rgb, 1.0), (f"spacer_{shaft}",))
    return out


PARTS: dict[str, PartSpec] = _parts()
PART_NAMES: tuple[str, ...] = tuple(PARTS)  # spacer_a, gear_a, spacer_b, gear_b, spacer_c, gear_c


def ring_segments(spec: PartSpec) -> list[tuple[tuple[float, float, float], tuple[float, float, float], float]]:
    """The boxes of a ring, in its own frame: (half extents, centre, yaw) per segment. Faces
    point along 0, 45, 90 ... degrees, so at yaw 0 two flats face the fingers (+-y)."""
    radial = (spec.outer_apothem_m - BORE_APOTHEM_M) / 2.0
    mid = (spec.outer_apothem_m + BORE_APOTHEM_M) / 2.0
    # Tangential half-length: the outer edge of the octagon, so neighbouring boxes meet at the corners.
    tangential = spec.outer_apothem_m * math.tan(math.pi / RING_SEGMENTS)
    out = []
    for n in range(RING_SEGMENTS):
        yaw = 2.0 * math.pi * n / RING_SEGMENTS
        out.append(((radial, tangential, spec.height_m / 2.0), (mid * math.cos(yaw), mid * math.sin(yaw), 0.0), yaw))
    return out


def valid_order(order) -> bool:
    """Whether placing parts in ``order`` (every part once) can reach the end configuration."""
    order = list(order)
    if sorted(order) != sorted(PART_NAMES):
        return False
    return all(order.index(b) < order.index(name) for name in order for b in PARTS[name].below)
