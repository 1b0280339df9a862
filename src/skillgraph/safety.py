"""The safety layer between the skill executor and the arm: every pose target passes it.

:class:`SafetyFilter` bounds what one control step may ask of the arm, in this order:

* **e-stop**: while engaged every target is the measured pose (hold), whatever the skill says;
* **workspace**: the target position is clamped into an axis-aligned box of the base frame;
* **lead**: the target may be at most ``max_lead_m`` from the measured position (a far
  target, from a bad skill or delta, would make the controller jump);
* **speed and acceleration** of the commanded target path: the step from the last target is
  shortened to ``max_speed_m_s * dt`` and its change from the last step to
  ``max_accel_m_s2 * dt**2``.

Each limit that changes a target is counted (``safety_<limit>``). The workspace box is the
Panda controller's own, which the skills touch in normal runs (pressing the button asks for a
few millimetres below the desk): its clamps are counted, not faults. The lead, speed and
acceleration limits sit above what the shipped skills, refined or not, and the entry moves
command (1.4 to 2.1 times the largest seen: ``recordings/eval/safety/limits_on_skills.json``),
so a normal run never meets them: when one acts, or the e-stop holds, the run is not trusted
(``skillgraph.wire.faults``).
ROS-free: the executor node applies it to every target it publishes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from skillgraph.errors import SkillgraphError

__all__ = ["LIMIT_COUNTERS", "SafetyFilter", "SafetyLimits"]

LIMIT_COUNTERS = ("safety_estop_holds", "safety_workspace", "safety_lead", "safety_speed", "safety_accel")


@dataclass(frozen=True)
class SafetyLimits:
    """Limits of one control step; ``dt_s`` is the control period."""

    # The Panda controller's own box (sim_bridge.robot.panda.WORKSPACE_*; a test holds them equal).
    workspace_min_m: tuple[float, float, float] = (0.15, -0.60, 0.005)
    workspace_max_m: tuple[float, float, float] = (0.80, 0.60, 0.65)
    max_lead_m: float = 0.06
    max_speed_m_s: float = 1.5
    max_accel_m_s2: float = 60.0
    dt_s: float = 1.0 / 30.0

    def __post_init__(self) -> None:
        lo, hi = np.asarray(self.workspace_min_m, float), np.asarray(self.workspace_max_m, float)
        if lo.shape != (3,) or hi.shape != (3,) or not np.all(np.isfinite(lo)) or not np.all(lo < hi):
            raise SkillgraphError(f"safety workspace must be a box min < max in x, y, z; got {lo} .. {hi}")
        for name in ("max_lead_m", "max_speed_m_s", "max_accel_m_s2", "dt_s"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise SkillgraphError(f"safety limit {name} must be > 0, got {value!r}")


@dataclass
class SafetyFilter:
    """``filter(measured, target)`` -> the target the arm may take; ``counters`` say what acted."""

    limits: SafetyLimits = field(default_factory=SafetyLimits)
    counters: dict[str, int] = field(default_factory=lambda: dict.fromkeys(LIMIT_COUNTERS, 0))
    estop: bool = False
    _last: tuple[float, ...] | None = None  # the last target let through
    _last_step: tuple[float, ...] | None = None  # its step from the one before, per control period
    _last_stamp: int | None = None

    def engage(self, on: bool) -> None:
        """E-stop on (hold from the next target) or off (the path restarts from the measured pose)."""
        self.estop = bool(on)
        self._last = self._last_step = self._last_stamp = None

    def filter(self, measured: np.ndarray, target: np.ndarray, stamp_ns: int | None = None) -> np.ndarray:
        """The target itself when no limit acts (bit for bit), else the limited one. ``stamp_ns``: the
        state it answers; free-running, targets may skip states, and the path limits then allow the
        time between the two states (at least one control period), not one period."""
        # Three floats, not numpy: this runs on every target of the lockstep loop (~5 us, not ~20).
        lim = self.limits
        pos = _vec(measured)
        if self._last is not None and _dist(pos, self._last) > lim.max_lead_m:
            # The arm is not where the path is (the sim world was reset, the arm was moved): the
            # path limits restart from here; the lead limit still holds the target near the arm.
            self._last = self._last_step = self._last_stamp = None
        periods = 1.0
        if stamp_ns is not None and self._last_stamp is not None:
            periods = max(1.0, (stamp_ns - self._last_stamp) * 1e-9 / lim.dt_s)
        self._last_stamp = stamp_ns
        given = np.asarray(target, float)
        if self.estop:
            self.counters["safety_estop_holds"] += 1
            out = pos
        else:
            out = _vec(given)
            clipped = tuple(min(max(v, lo), hi) for v, lo, hi in zip(out, lim.workspace_min_m, lim.workspace_max_m,
                                                                      strict=True))
            if clipped != out:
                out = self._acted("safety_workspace", clipped)
            out = self._within(out, pos, lim.max_lead_m, "safety_lead")
            if self._last is not None:
                out = self._within(out, self._last, lim.max_speed_m_s * lim.dt_s * periods, "safety_speed")
                if self._last_step is not None:  # the step per period may change by a_max dt^2 per period
                    ahead = tuple(a + b * periods for a, b in zip(self._last, self._last_step, strict=True))
                    out = self._within(out, ahead, lim.max_accel_m_s2 * lim.dt_s ** 2 * periods ** 2, "safety_accel")
        if self._last is not None:
            self._last_step = tuple((a - b) / periods for a, b in zip(out, self._last, strict=True))
        self._last = out
        return given if not self.estop and out == _vec(given) else np.array(out)

    def _within(self, p: Vec, centre: Vec, radius: float, counter: str) -> Vec:
        """``p`` when it lies within ``radius`` of ``centre``; else the point at ``radius`` toward it."""
        n = _dist(p, centre)
        if n <= radius:
            return p
        return self._acted(counter, tuple(c + (a - c) * (radius / n) for a, c in zip(p, centre, strict=True)))

    def _acted(self, counter: str, p: Vec) -> Vec:
        self.counters[counter] += 1
        return p


Vec = tuple[float, ...]


def _vec(a: np.ndarray) -> Vec:
    return (float(a[0]), float(a[1]), float(a[2]))


def _dist(a: Vec, b: Vec) -> float:
    return math.sqrt((a[0] - b[0]) ** 2 + (a[1] - b[1]) ** 2 + (a[2] - b[2]) ** 2)
