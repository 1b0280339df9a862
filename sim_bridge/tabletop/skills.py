"""The seven skills' preconditions, success detectors and the SSP start region.

A detector reads the *scene* state (never the robot): ``success(start, now)`` with
the scene state at the skill's start and the current one, so relative goals
("opened by 0.12 m") are measured from where the skill began, as in CALVIN.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from sim_bridge.robot.frames import DOWN_QUAT_XYZW
from sim_bridge.tabletop.layout import LAYOUT
from sim_bridge.tabletop.scene_state import SceneState, scene_limits, with_lights
from skillgraph.errors import SceneStateError
from skillgraph.skill_ids import canonical_skill_id
from skillgraph.skills.entry import EntrySpec

# Control steps a skill may take, its entry move included, 5.3 s at 30 Hz; the same for every
# policy and the expert. The official sac_n_gmm's 128 leaves no room for a transit: the expert
# needs 140-160 steps for four transitions, an entry move 48-54 (docs/tabletop.md, "Entry moves").
SKILL_STEP_LIMIT = 160
DRAWER_OPEN_M = 0.12  # A: opened by at least this much
DRAWER_CLOSED_M = 0.02  # A': closed means opening below this
SLIDER_MOVE_M = 0.15  # C / C': moved by at least this much

# Start ranges that put the scene in each skill's precondition (joint units).
_PRECONDITION_RANGES: dict[str, tuple[str, float, float]] = {
    "A": ("drawer", 0.0, 0.03),
    "A'": ("drawer", 0.15, 0.20),
    "B": ("switch", -0.40, -0.25),
    "B'": ("switch", 0.25, 0.40),
    "C": ("slider", 0.0, 0.05),
    "C'": ("slider", 0.17, 0.22),
}


def _success_fns() -> dict[str, Callable[[SceneState, SceneState], bool]]:
    return {
        "A": lambda s0, s: s.drawer - s0.drawer >= DRAWER_OPEN_M,
        "A'": lambda s0, s: s.drawer <= DRAWER_CLOSED_M,
        "B": lambda s0, s: bool(s.lightbulb),
        "B'": lambda s0, s: not s.lightbulb,
        "C": lambda s0, s: s.slider - s0.slider >= SLIDER_MOVE_M,
        "C'": lambda s0, s: s0.slider - s.slider >= SLIDER_MOVE_M,
        "D": lambda s0, s: bool(s.led),
    }


_SUCCESS = _success_fns()


def is_success(skill: str, start: SceneState, now: SceneState) -> bool:
    """Has ``skill`` succeeded, judged from the scene state at its start and now?"""
    return _SUCCESS[canonical_skill_id(skill)](start, now)


def precondition_holds(skill: str, state: SceneState) -> bool:
    """Is ``state`` one from which ``skill`` makes sense (and is not already done)?"""
    sid = canonical_skill_id(skill)
    if sid == "D":
        return not state.led and state.button > LAYOUT.button.release_threshold_m
    if sid == "B":
        return not state.lightbulb
    if sid == "B'":
        return bool(state.lightbulb)
    if sid == "A":
        return state.drawer <= LAYOUT.drawer.travel_m - DRAWER_OPEN_M
    if sid == "A'":
        return state.drawer > DRAWER_CLOSED_M
    if sid == "C":
        return state.slider <= LAYOUT.slider.travel_m - SLIDER_MOVE_M
    return state.slider >= SLIDER_MOVE_M  # C'


def random_scene(rng: np.random.Generator) -> SceneState:
    """Any scene: articulations uniform in their ranges, LED random, button released."""
    lim = scene_limits()
    return with_lights(SceneState(
        drawer=float(rng.uniform(*lim["drawer"])),
        slider=float(rng.uniform(*lim["slider"])),
        switch=float(rng.uniform(-0.40, 0.40)),
        button=0.0,
        led=bool(rng.integers(2)),
    ))


def sample_precondition(skills: str | Sequence[str], rng: np.random.Generator) -> SceneState:
    """A random scene in which ``skills`` (one id, or a task's ids in order) can run.

    The articulations a skill uses are drawn from its precondition range; the others
    stay random. For a task, the first skill that uses an articulation decides its start
    (ABCD needs the drawer closed, the lightbulb and LED off, the slider right).
    """
    ids = [canonical_skill_id(skills)] if isinstance(skills, str) else [canonical_skill_id(s) for s in skills]
    state = random_scene(rng)
    decided: set[str] = set()
    for sid in ids:
        if sid == "D":
            if "led" not in decided:
                state = replace(state, led=False, button=0.0)
                decided.add("led")
            continue
        joint, lo, hi = _PRECONDITION_RANGES[sid]
        if joint not in decided:
            value: dict[str, Any] = {joint: float(rng.uniform(lo, hi))}
            state = replace(state, **value)
            decided.add(joint)
    state = with_lights(state)
    for sid in ids[:1]:
        if not precondition_holds(sid, state):  # the ranges above guarantee it; a guard against edits
            raise SceneStateError(f"sampled scene {state} does not meet the precondition of {sid}")
    return state


@dataclass(frozen=True)
class StartRegion:
    """Stochastic Skill Pretraining start region: a box of EE positions around a centre,
    with the gripper pointing down, tilted and yawed by small random angles."""

    center_m: tuple[float, float, float] = (0.34, 0.0, 0.24)
    half_extent_m: tuple[float, float, float] = (0.06, 0.16, 0.05)
    max_tilt_rad: float = 0.10
    max_yaw_rad: float = 0.25

    def sample(self, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """A random EE position (m) and orientation (x, y, z, w) in the region."""
        c = np.asarray(self.center_m)
        h = np.asarray(self.half_extent_m)
        pos = c + rng.uniform(-1.0, 1.0, 3) * h
        tilt = rng.uniform(-self.max_tilt_rad, self.max_tilt_rad, 2)
        yaw = rng.uniform(-self.max_yaw_rad, self.max_yaw_rad)
        return pos, perturb_quat(DOWN_QUAT_XYZW, np.array([tilt[0], tilt[1], yaw]))


SSP_REGION = StartRegion()
# Skills are entered from the SSP box, where all their demonstrations from SSP starts begin;
# the transit is the scripted expert's (experts.TRANSIT_Z_M, TRANSIT_SPEED_M, TURN_SPEED_RAD,
# TRANSIT_TOLERANCE_M; a test holds them equal).
ENTRY = EntrySpec(position=SSP_REGION.center_m, transit_z_m=0.30, speed_m=0.02, turn_rad=0.06, tolerance_m=0.02,
                  basin_half_extent_m=SSP_REGION.half_extent_m)


def perturb_quat(quat_xyzw: np.ndarray, rotvec_rad: np.ndarray) -> np.ndarray:
    """``quat`` followed by a rotation ``rotvec`` (axis * angle, in the world frame)."""
    angle = float(np.linalg.norm(rotvec_rad))
    if angle < 1e-12:
        return np.asarray(quat_xyzw, dtype=float).copy()
    axis = rotvec_rad / angle
    dq = np.concatenate([axis * np.sin(angle / 2.0), [np.cos(angle / 2.0)]])
    return quat_multiply(dq, quat_xyzw)


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a * b of (x, y, z, w) quaternions."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    out = np.array([
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    ])
    return out / np.linalg.norm(out)
