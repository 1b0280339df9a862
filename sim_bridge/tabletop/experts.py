"""Scripted, noisy waypoint experts for the seven skills.

Each expert plans a few waypoints from the *current* scene (where the handle, knob or
lever actually is), jitters them with seeded noise, and a follower moves the pose
target toward them at a bounded speed. The gripper stays closed: the closed fingers
hook the drawer handle and push knobs, levers and the button. These experts make
the demonstrations the GMM skills learn from; they are not the learned skills.

From a start at a desk part (where another skill left the robot: hooked in the handle,
beside a knob) or one whose straight path to the first waypoint crosses a part, the expert
first lifts to ``TRANSIT_Z_M``, moves across there and comes down onto its first waypoint
(``transit_waypoints``); the desk is modelled as boxes (``scene_obstacles``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from sim_bridge.robot.panda import DOWN_QUAT_XYZW
from sim_bridge.tabletop.layout import LAYOUT, TabletopLayout
from sim_bridge.tabletop.skills import SSP_REGION, StartRegion, perturb_quat
from sim_bridge.tabletop.world import SceneState
from skillgraph.skill_ids import canonical_skill_id

FREE_SPEED_M = 0.012  # per control step (0.36 m/s) in free space
# Above the desk nothing can be hit: the transit moves faster, so a skill that starts at
# another part (lift, across, down) still fits SKILL_STEP_LIMIT (at FREE_SPEED_M, five
# transitions needed 129-155 steps and the skills learned from them ran out of steps).
TRANSIT_SPEED_M = 0.02  # per control step (0.6 m/s)
CONTACT_SPEED_M = 0.006  # per control step (0.18 m/s) while pushing or pulling
TURN_SPEED_RAD = 0.06  # per control step
GRIPPER_CLOSED_M = 0.0

# Offsets of the closed fingers, from the grasp-target frame (EE) with the gripper down.
FINGERTIP_BELOW_EE_M = 0.013
FINGER_HALF_X_M = 0.0175
FINGER_HALF_Y_M = 0.0345

# Transit height (EE): the fingertips 0.06 m above the tallest articulation (the lever's knob
# at vertical, top at 0.225 m) and the hand below the lightbulb's 0.265 m everywhere the
# experts go (x <= 0.56 m; the bulb is at x 0.66 m).
TRANSIT_Z_M = 0.30
TRANSIT_TOLERANCE_M = 0.02  # passing through, not placing
# The hand as boxes around the EE with the gripper down (half x, half y, z low, z high, m),
# from the Panda's link AABBs, padded for a yaw up to 0.25 rad: the closed fingers and the
# hand. The wrist above (link 7) is left out: its AABB (+-0.094 m in x) is its hull turned
# 45 degrees, far wider than the link, and would call the SSP experts' clear paths blocked.
HAND_PARTS_M: tuple[tuple[float, float, float, float], ...] = (
    (0.020, 0.035, -0.013, 0.050),
    (0.040, 0.115, 0.035, 0.135),
)
PATH_CHECK_STEP_M = 0.005  # spacing of the points checked along a path
START_CONTACT_MARGIN_M = 0.01  # a start this close to a desk part is *at* it (where skills end)


@dataclass(frozen=True)
class Waypoint:
    position: np.ndarray
    speed_m: float = FREE_SPEED_M
    tolerance_m: float = 0.01  # the EE must come this close before the next waypoint
    contact: bool = False  # pushing/pulling: advance once the target arrives, wherever the EE is


@dataclass
class WaypointPlan:
    waypoints: list[Waypoint]
    quat_xyzw: np.ndarray
    index: int = 0
    dwell: int = 0


def _noise(rng: np.random.Generator, sigma_m) -> np.ndarray:
    return rng.normal(0.0, 1.0, 3) * np.asarray(sigma_m, dtype=float)


Box = tuple[np.ndarray, np.ndarray]  # (low corner, high corner), m, base frame


def scene_obstacles(scene: SceneState, layout: TabletopLayout = LAYOUT) -> dict[str, Box]:
    """Axis-aligned boxes around the desk's parts above the table in ``scene`` (m, base frame)."""
    d, s, w, b = layout.drawer, layout.slider, layout.switch, layout.button

    def box(center, size) -> Box:
        c, h = np.asarray(center, dtype=float), np.asarray(size, dtype=float) / 2.0
        return c - h, c + h

    cab_lo, cab_hi = box(d.cabinet_center, d.cabinet_size)
    drawer_top = max(d.front_center_z_m + d.front_size[2] / 2.0, d.handle_bar_z_m + d.handle_bar_size[2] / 2.0)
    bar_front = d.handle_bar_x(scene.drawer) - d.handle_bar_size[0] / 2.0
    knob_y = s.knob_y(scene.slider)
    door_z = s.rail_center[2]
    lever_knob = w.knob_position(scene.switch)
    k = w.knob_size_m / 2.0
    hinge = np.asarray(w.hinge, dtype=float)
    return {
        "cabinet": (np.array([cab_lo[0], cab_lo[1], 0.0]), cab_hi),
        "drawer": (np.array([bar_front, d.y - d.front_size[1] / 2.0, 0.0]),
                   np.array([cab_lo[0], d.y + d.front_size[1] / 2.0, drawer_top])),
        "slider_rail": box(s.rail_center, s.rail_size),
        "slider_door": box((s.door_x, s.origin_y_m + scene.slider, door_z), s.door_size),
        "slider_knob": box((s.knob_x, knob_y, s.knob_z_m), s.knob_size),
        "switch_base": box((hinge[0], hinge[1], hinge[2] - w.base_size[2] / 2.0), w.base_size),
        "lever": (np.minimum(hinge, lever_knob) - k, np.maximum(hinge, lever_knob) + k),
        "lightbulb": box(w.bulb_center, (2 * w.bulb_radius_m,) * 3),
        "button": (np.array([b.housing_center[0] - b.housing_size[0] / 2.0,
                             b.housing_center[1] - b.housing_size[1] / 2.0, 0.0]),
                   np.array([b.housing_center[0] + b.housing_size[0] / 2.0,
                             b.housing_center[1] + b.housing_size[1] / 2.0, b.cap_top_z])),
    }


def swept_obstacles(layout: TabletopLayout = LAYOUT) -> dict[str, Box]:
    """``scene_obstacles`` over every position of every articulation (their union per part)."""
    lo_scene = SceneState(drawer=0.0, slider=0.0, switch=-layout.switch.limit_rad)
    hi_scene = SceneState(drawer=layout.drawer.travel_m, slider=layout.slider.travel_m, switch=layout.switch.limit_rad)
    a, b = scene_obstacles(lo_scene, layout), scene_obstacles(hi_scene, layout)
    out = {name: (np.minimum(a[name][0], b[name][0]), np.maximum(a[name][1], b[name][1])) for name in a}
    lever = scene_obstacles(replace(lo_scene, switch=0.0), layout)["lever"]  # tallest at vertical
    out["lever"] = (np.minimum(out["lever"][0], lever[0]), np.maximum(out["lever"][1], lever[1]))
    return out


def hand_hits(position: np.ndarray, obstacles: dict[str, Box], margin_m: float = 0.0,
              parts: tuple[tuple[float, float, float, float], ...] = HAND_PARTS_M) -> list[str]:
    """Names of the obstacles the hand (``parts``, gripper down) would touch, or come within
    ``margin_m`` of, with the EE at ``position`` (m)."""
    p = np.asarray(position, dtype=float)
    hits = []
    for name, (lo, hi) in obstacles.items():
        for hx, hy, z_lo, z_hi in parts:
            if (lo[0] - hx - margin_m <= p[0] <= hi[0] + hx + margin_m
                    and lo[1] - hy - margin_m <= p[1] <= hi[1] + hy + margin_m
                    and lo[2] - z_hi - margin_m <= p[2] <= hi[2] - z_lo + margin_m):
                hits.append(name)
                break
    return hits


def path_hits(start: np.ndarray, end: np.ndarray, obstacles: dict[str, Box], margin_m: float = 0.0,
              parts: tuple[tuple[float, float, float, float], ...] = HAND_PARTS_M) -> list[str]:
    """Obstacles the hand would touch moving the EE in a straight line from ``start`` to ``end``."""
    a, b = np.asarray(start, dtype=float), np.asarray(end, dtype=float)
    n = max(2, math.ceil(float(np.linalg.norm(b - a)) / PATH_CHECK_STEP_M) + 1)
    hits: list[str] = []
    for t in np.linspace(0.0, 1.0, n):
        hits += [h for h in hand_hits(a + t * (b - a), obstacles, margin_m, parts) if h not in hits]
    return hits


def transit_needed(start: np.ndarray, first: Waypoint, scene: SceneState, layout: TabletopLayout = LAYOUT) -> list[str]:
    """Why the expert must lift before moving to its first waypoint (the desk parts in the
    way), or [] when it may go straight:

    * the start is *at* a part: the hand within ``START_CONTACT_MARGIN_M`` of it, as where
      every skill ends (hooked in the handle, beside a knob, on the button);
    * from a start outside the SSP box, the closed fingers would pass through a part on the
      way (the parts the first waypoint itself sits beside are the plan's business).

    From the SSP box the straight approach is kept as it always was: it succeeds 50/50 for
    every skill and the SSP demonstrations stay what they were, though on the way to the
    slider (C) the fingers graze the lever's knob for 6 of 220 seeds checked.
    """
    start = np.asarray(start, dtype=float)
    obstacles = scene_obstacles(scene, layout)
    at_start = hand_hits(start, obstacles, START_CONTACT_MARGIN_M)
    if at_start:
        return at_start
    if _in_box(start, SSP_REGION):
        return []
    at_end = set(hand_hits(first.position, obstacles, 0.0, HAND_PARTS_M[:1]))
    return [h for h in path_hits(start, first.position, obstacles, 0.0, HAND_PARTS_M[:1]) if h not in at_end]


def _in_box(position: np.ndarray, region: StartRegion) -> bool:
    offset = np.abs(np.asarray(position, dtype=float) - np.asarray(region.center_m))
    return bool(np.all(offset <= np.asarray(region.half_extent_m) + 1e-9))


def transit_waypoints(start: np.ndarray, first: Waypoint, scene: SceneState,
                      layout: TabletopLayout = LAYOUT) -> list[Waypoint]:
    """The waypoints to put before ``first`` when ``transit_needed``: straight up to
    ``TRANSIT_Z_M``, across above ``first`` (then the plan comes down onto it); none when the
    way is clear, so the plans from SSP starts are unchanged."""
    start = np.asarray(start, dtype=float)
    if not transit_needed(start, first, scene, layout):
        return []
    z = max(TRANSIT_Z_M, float(start[2]))
    return [Waypoint(np.array([start[0], start[1], z]), speed_m=TRANSIT_SPEED_M, tolerance_m=TRANSIT_TOLERANCE_M),
            Waypoint(np.array([first.position[0], first.position[1], z]), speed_m=TRANSIT_SPEED_M,
                     tolerance_m=TRANSIT_TOLERANCE_M)]


@dataclass(frozen=True)
class ClearStartRegion(StartRegion):
    """A start region whose draws are redrawn until the hand is ``clearance_m`` clear of every
    desk part in every position (``swept_obstacles``): a start that touches nothing,
    whatever scene is drawn after it."""

    clearance_m: float = 0.03
    max_draws: int = 1000

    def sample(self, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        obstacles = swept_obstacles(LAYOUT)
        for _ in range(self.max_draws):
            pos, quat = super().sample(rng)
            if not hand_hits(pos, obstacles, self.clearance_m):
                return pos, quat
        raise ValueError(f"no start clear of the desk in {self.max_draws} draws from {self}")


def plan_waypoints(skill: str, scene: SceneState, rng: np.random.Generator,
                   layout: TabletopLayout = LAYOUT) -> list[Waypoint]:
    """Waypoints (EE positions in the base frame) that solve ``skill`` from ``scene``."""
    sid = canonical_skill_id(skill)
    d, s, w, b = layout.drawer, layout.slider, layout.switch, layout.button
    tight = (0.002, 0.004, 0.002)
    loose = (0.012, 0.012, 0.010)
    if sid == "A":
        x = d.front_x - d.handle_gap_m / 2.0 - scene.drawer  # middle of the gap behind the bar
        hook = np.array([x, d.y, 0.07]) + _noise(rng, tight)
        pull = hook + np.array([-(0.165 + rng.uniform(0.0, 0.02)), 0.0, 0.0])
        return [Waypoint(hook + [0, 0, 0.09] + _noise(rng, (0.003, 0.01, 0.01)), tolerance_m=0.006),
                Waypoint(hook, speed_m=0.008, tolerance_m=0.004),
                Waypoint(pull, speed_m=CONTACT_SPEED_M, contact=True)]
    if sid == "A'":
        bar_front = d.handle_bar_x(scene.drawer) - d.handle_bar_size[0] / 2.0
        push = np.array([bar_front - FINGER_HALF_X_M - 0.012, d.y, 0.075]) + _noise(rng, tight)
        end = np.array([d.front_x - d.handle_gap_m - d.handle_bar_size[0] - FINGER_HALF_X_M + 0.01, push[1], push[2]])
        return [Waypoint(push + [0, 0, 0.08] + _noise(rng, loose)),
                Waypoint(push, speed_m=0.008, tolerance_m=0.005),
                Waypoint(end, speed_m=CONTACT_SPEED_M, contact=True)]
    if sid in ("B", "B'"):
        knob = w.knob_position(scene.switch)
        side = 1.0 if sid == "B" else -1.0  # B pushes from the left (+y) toward the right
        offset = w.knob_size_m / 2.0 + FINGER_HALF_Y_M + 0.01
        start = np.array([w.hinge[0], knob[1] + side * offset, knob[2] + 0.003]) + _noise(rng, tight)
        goal_angle = 0.30 if sid == "B" else -0.30
        goal_y = w.knob_position(goal_angle)[1] + side * (offset - 0.012)
        return [Waypoint(start + [0, 0, 0.07] + _noise(rng, loose)),
                Waypoint(start, speed_m=0.008, tolerance_m=0.005),
                Waypoint(np.array([start[0], goal_y, start[2]]), speed_m=CONTACT_SPEED_M, contact=True)]
    if sid in ("C", "C'"):
        knob_y = s.knob_y(scene.slider)
        side = -1.0 if sid == "C" else 1.0  # C pushes from the right (-y) toward the left
        offset = s.knob_size[1] / 2.0 + FINGER_HALF_Y_M + 0.008
        x = s.knob_x - s.knob_size[0] / 2.0 + 0.025  # near the knob's tip: the hand stays off the door
        start = np.array([x, knob_y + side * offset, s.knob_z_m - 0.002]) + _noise(rng, tight)
        travel = 0.19 + rng.uniform(0.0, 0.015)
        return [Waypoint(start + [0, 0, 0.08] + _noise(rng, loose)),
                Waypoint(start, speed_m=0.008, tolerance_m=0.005),
                Waypoint(start + [0, -side * travel, 0], speed_m=CONTACT_SPEED_M, contact=True)]
    # D: press the button from above.
    top = b.cap_top_z
    cx, cy, _ = b.housing_center
    press = np.array([cx, cy, top - 0.021 + FINGERTIP_BELOW_EE_M]) + _noise(rng, (0.004, 0.004, 0.001))
    return [Waypoint(press + [0, 0, 0.09] + _noise(rng, loose)),
            Waypoint(press, speed_m=CONTACT_SPEED_M, contact=True)]


@dataclass
class ScriptedExpert:
    """Follows a skill's waypoint plan one control step at a time.

    ``act(ee_position)`` returns the next pose target (position, quaternion) and the
    gripper width; ``done`` is True once the last waypoint's target has been reached.
    """

    skill: str
    scene: SceneState
    rng: np.random.Generator
    start_position: np.ndarray
    start_quat_xyzw: np.ndarray
    layout: TabletopLayout = LAYOUT
    _plan: WaypointPlan = field(init=False)
    _target: np.ndarray = field(init=False)
    _quat: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        self.skill = canonical_skill_id(self.skill)
        yaw = self.rng.normal(0.0, 0.04)
        quat = perturb_quat(DOWN_QUAT_XYZW, np.array([0.0, 0.0, yaw]))
        plan = plan_waypoints(self.skill, self.scene, self.rng, self.layout)
        plan = transit_waypoints(self.start_position, plan[0], self.scene, self.layout) + plan
        self._plan = WaypointPlan(plan, quat)
        self._target = np.asarray(self.start_position, dtype=float).copy()
        self._quat = np.asarray(self.start_quat_xyzw, dtype=float).copy()

    @property
    def done(self) -> bool:
        return self._plan.index >= len(self._plan.waypoints)

    @property
    def waypoints(self) -> list[Waypoint]:
        return list(self._plan.waypoints)

    def act(self, ee_position: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        plan = self._plan
        if not self.done:
            wp = plan.waypoints[plan.index]
            delta = wp.position - self._target
            dist = float(np.linalg.norm(delta))
            step = min(dist, wp.speed_m)
            if dist > 1e-12:
                self._target = self._target + delta / dist * step
            arrived = dist <= wp.speed_m
            if arrived:
                plan.dwell += 1
                close = np.linalg.norm(np.asarray(ee_position) - wp.position) <= wp.tolerance_m
                if wp.contact or close or plan.dwell > 20:
                    plan.index += 1
                    plan.dwell = 0
        self._quat = _rotate_toward(self._quat, plan.quat_xyzw, TURN_SPEED_RAD)
        return self._target.copy(), self._quat.copy(), GRIPPER_CLOSED_M


def _rotate_toward(q: np.ndarray, goal: np.ndarray, max_angle_rad: float) -> np.ndarray:
    """Slerp from q toward goal by at most ``max_angle_rad`` (rotation angle)."""
    dot = float(np.dot(q, goal))
    if dot < 0.0:
        goal, dot = -goal, -dot
    angle = 2.0 * np.arccos(min(1.0, dot))
    if angle <= max_angle_rad or angle < 1e-9:
        return goal.copy()
    t = max_angle_rad / angle
    half = angle / 2.0
    out = (np.sin((1 - t) * half) * q + np.sin(t * half) * goal) / np.sin(half)
    return out / np.linalg.norm(out)
