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
    _last: np.ndarray | None = None  # the last target let through
    _last_step: np.ndarray | None = None  # its step from the one before, per control period
    _last_stamp: int | None = None

    def engage(self, on: bool) -> None:
        """E-stop on (hold from the next target) or off (the path restarts from the measured pose)."""
        self.estop = bool(on)
        self._last = self._last_step = self._last_stamp = None

    def filter(self, measured: np.ndarray, target: np.ndarray, stamp_ns: int | None = None) -> np.ndarray:
        """The target itself when no limit acts (bit for bit), else the limited one. ``stamp_ns``: the
        state it answers; free-running, targets may skip states, and the path limits then allow the
        time between the two states (at least one control period), not one period."""
        lim = self.limits
        pos = np.asarray(measured, float)
        if self._last is not None and float(np.linalg.norm(pos - self._last)) > lim.max_lead_m:
            # The arm is not where the path is (the sim world was reset, the arm was moved): the
            # path limits restart from here; the lead limit still holds the target near the arm.
            self._last = self._last_step = self._last_stamp = None
        periods = 1.0
        if stamp_ns is not None and self._last_stamp is not None:
            periods = max(1.0, (stamp_ns - self._last_stamp) * 1e-9 / lim.dt_s)
        self._last_stamp = stamp_ns
        if self.estop:
            self.counters["safety_estop_holds"] += 1
            out = pos.copy()
        else:
            out = np.asarray(target, float)
            clipped = np.clip(out, lim.workspace_min_m, lim.workspace_max_m)
            if not np.array_equal(clipped, out):
                out = self._acted("safety_workspace", clipped)
            out = self._within(out, pos, lim.max_lead_m, "safety_lead")
            if self._last is not None:
                out = self._within(out, self._last, lim.max_speed_m_s * lim.dt_s * periods, "safety_speed")
                if self._last_step is not None:  # the step per period may change by a_max dt^2 per period
                    out = self._within(out, self._last + self._last_step * periods,
                                       lim.max_accel_m_s2 * lim.dt_s ** 2 * periods ** 2, "safety_accel")
        self._last_step = None if self._last is None else (out - self._last) / periods
        self._last = out
        return out

    def _within(self, p: np.ndarray, centre: np.ndarray, radius: float, counter: str) -> np.ndarray:
        """``p`` when it lies within ``radius`` of ``centre``; else the point at ``radius`` toward it."""
        d = p - centre
        n = float(np.linalg.norm(d))
        return p if n <= radius else self._acted(counter, centre + d * (radius / n))

    def _acted(self, counter: str, p: np.ndarray) -> np.ndarray:
        self.counters[counter] += 1
        return p
