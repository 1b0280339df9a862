"""Entry moves: a skill that starts outside its basin first goes to where it was taught from.

GMR's input is the EE position alone, so a skill started where another one left the robot
(hooked in a handle, or on its own path but in the wrong phase: after C' the hand sits on
C's path) follows a field that was not fitted for that start. Before a skill runs,
:func:`needs_entry` tells from the start position whether the start lies in the skill's
basin: the box of ``EntrySpec.basin_half_extent_m`` around the scene's entry point
(``EntrySpec.position``; on the tabletop the SSP box, where every skill's demonstrations
start). The mixture's own density of the start does not tell them apart: starts it fails
from sit on its paths, where the density is high (docs/tabletop.md, "Entry moves").
Outside, :class:`EntryMove` drives the pose target the way the scripted expert transits
-- up to ``transit_z_m``, across, down onto the entry point -- turning toward the
orientation the (possibly refined) skill commands there, and hands over to GMR once the EE
is within ``tolerance_m`` of the entry point.

The move is a function of the positions it is fed alone (its phase advances on them), so
the graph's executor and the in-process rollouts, fed the same poses, command the same
targets. Its steps are the skill's steps: they count in the skill's budget.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from skillgraph.skills import manifold as mf
from skillgraph.skills.skill import Skill

__all__ = ["ENTRY_MODES", "EntryMove", "EntrySpec", "SkillMotion", "check_entry_mode", "needs_entry",
           "rotate_toward"]

ENTRY_MODES = ("auto", "always", "never")


@dataclass(frozen=True)
class EntrySpec:
    """Where and how a scene's skills are entered (scene data, not a skill's)."""

    position: tuple[float, float, float]  # m, base frame: the entry point
    transit_z_m: float = 0.30  # lift to at least this height before crossing
    speed_m: float = 0.02  # per control step
    turn_rad: float = 0.06  # per control step
    tolerance_m: float = 0.02  # within this of a waypoint counts as there
    basin_half_extent_m: tuple[float, float, float] = (0.06, 0.16, 0.05)  # the basin: this box around it

    def __post_init__(self) -> None:
        p = np.asarray(self.position, dtype=float)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise ValueError(f"entry position must be 3 finite metres, got {self.position!r}")
        for name in ("speed_m", "turn_rad", "tolerance_m"):
            if not getattr(self, name) > 0:
                raise ValueError(f"entry {name} must be > 0, got {getattr(self, name)!r}")
        h = np.asarray(self.basin_half_extent_m, dtype=float)
        if h.shape != (3,) or not np.all(h >= 0) or not np.all(np.isfinite(h)):
            raise ValueError(f"entry basin_half_extent_m must be 3 finite metres >= 0, "
                             f"got {self.basin_half_extent_m!r}")


def check_entry_mode(mode: str) -> str:
    if mode not in ENTRY_MODES:
        raise ValueError(f"entry mode {mode!r}: expected one of {', '.join(ENTRY_MODES)}")
    return mode


def needs_entry(position: np.ndarray, spec: EntrySpec, mode: str = "auto") -> bool:
    """Whether a skill started at ``position`` makes the entry move first (module docstring)."""
    if check_entry_mode(mode) != "auto":
        return mode == "always"
    offset = np.abs(np.asarray(position, dtype=float) - np.asarray(spec.position, dtype=float))
    return bool(np.any(offset > np.asarray(spec.basin_half_extent_m, dtype=float)))


class EntryMove:
    """Lift, cross, descend onto ``spec.position``; then ``done`` (module docstring)."""

    def __init__(self, start_position: np.ndarray, start_quat_xyzw: np.ndarray, spec: EntrySpec) -> None:
        start = np.asarray(start_position, dtype=float)
        goal = np.asarray(spec.position, dtype=float)
        z = max(spec.transit_z_m, float(start[2]), float(goal[2]))
        self.spec = spec
        self.waypoints = (np.array([start[0], start[1], z]), np.array([goal[0], goal[1], z]), goal)
        self.index = 0
        self._quat = np.asarray(start_quat_xyzw, dtype=float) / np.linalg.norm(start_quat_xyzw)
        self.steps = 0

    @property
    def done(self) -> bool:
        return self.index >= len(self.waypoints)

    def advance(self, position: np.ndarray) -> bool:
        """Pass the waypoints the EE at ``position`` has reached; whether the move is done. The phase
        alone, for a node that follows the move without commanding it (the sequencer)."""
        pos = np.asarray(position, dtype=float)
        while not self.done and np.linalg.norm(self.waypoints[self.index] - pos) <= self.spec.tolerance_m:
            self.index += 1
        return self.done

    def step(self, position: np.ndarray, toward_quat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The pose target for the EE at ``position``; the orientation turns toward ``toward_quat``."""
        pos = np.asarray(position, dtype=float)
        if not self.advance(pos):
            self.steps += 1  # a step the move commands (not the one it hands over at)
        aim = self.waypoints[min(self.index, len(self.waypoints) - 1)]
        delta = aim - pos
        dist = float(np.linalg.norm(delta))
        target = aim if dist <= self.spec.speed_m else pos + delta / dist * self.spec.speed_m
        self._quat = rotate_toward(self._quat, np.asarray(toward_quat, dtype=float), self.spec.turn_rad)
        return target, self._quat.copy()


def rotate_toward(q: np.ndarray, goal: np.ndarray, max_angle_rad: float) -> np.ndarray:
    """From ``q`` toward ``goal`` by at most ``max_angle_rad`` of rotation, on S^3."""
    goal = goal if float(np.dot(q, goal)) >= 0.0 else -goal
    tangent = mf.log_map(q[None], goal[None])[0]  # rotation angle = 2 |tangent|
    angle = 2.0 * float(np.linalg.norm(tangent))
    out: np.ndarray = goal
    if angle > max_angle_rad:
        out = mf.exp_map(q[None], (tangent * (max_angle_rad / angle))[None])[0]
    return out / float(np.linalg.norm(out))


class SkillMotion:
    """One run of one skill: its entry move when the start needs one, then GMR.

    ``step(position, skill)`` takes the skill to run this step (a refiner may have swapped in
    refined parameters) and returns its pose target; ``entering`` says which phase it is in.
    """

    def __init__(self, start_position: np.ndarray, start_quat_xyzw: np.ndarray, spec: EntrySpec | None,
                 mode: str = "auto") -> None:
        enter = spec is not None and needs_entry(start_position, spec, mode)
        self.entry = EntryMove(start_position, start_quat_xyzw, spec) if enter and spec is not None else None
        self._aim: tuple[Skill, np.ndarray] | None = None  # a skill and its orientation at the entry point

    @property
    def entering(self) -> bool:
        return self.entry is not None and not self.entry.done

    @property
    def entry_steps(self) -> int:
        return 0 if self.entry is None else self.entry.steps

    def follow(self, position: np.ndarray) -> bool:
        """Advance the phase on the EE position of a step without commanding it; whether this step
        is the entry move's (what ``step`` fed the same position would command)."""
        if self.entry is None or self.entry.done or self.entry.advance(position):
            return False
        self.entry.steps += 1
        return True

    def step(self, position: np.ndarray, skill: Skill) -> tuple[np.ndarray, np.ndarray]:
        if self.entry is not None and not self.entry.done:
            target = self.entry.step(position, self._orientation_at_entry(skill))
            if not self.entry.done:
                return target
        return skill.step(np.asarray(position, dtype=float))

    def _orientation_at_entry(self, skill: Skill) -> np.ndarray:
        # A skill's mixture never changes in place (its GMR model is cached the same way) and a
        # refiner swaps in a new skill at most once a decision: one query per skill, not per step.
        if self._aim is None or self._aim[0] is not skill:
            assert self.entry is not None
            self._aim = (skill, skill.step(np.asarray(self.entry.spec.position, dtype=float))[1])
        return self._aim[1]
