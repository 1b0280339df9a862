"""Scripted, noisy waypoint experts for the seven skills.

Each expert plans a few waypoints from the *current* scene (where the handle, knob or
lever actually is), jitters them with seeded noise, and a follower moves the pose
target toward them at a bounded speed. The gripper stays closed: the closed fingers
hook the drawer handle and push knobs, levers and the button. These experts make
the demonstrations the GMM skills learn from; they are not the learned skills.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sim_bridge.robot.panda import DOWN_QUAT_XYZW
from sim_bridge.tabletop.layout import LAYOUT, TabletopLayout
from sim_bridge.tabletop.skills import perturb_quat
from sim_bridge.tabletop.world import SceneState
from skillgraph.skill_ids import canonical_skill_id

FREE_SPEED_M = 0.012  # per control step (0.36 m/s) in free space
CONTACT_SPEED_M = 0.006  # per control step (0.18 m/s) while pushing or pulling
TURN_SPEED_RAD = 0.06  # per control step
GRIPPER_CLOSED_M = 0.0

# Offsets of the closed fingers, from the grasp-target frame (EE) with the gripper down.
FINGERTIP_BELOW_EE_M = 0.013
FINGER_HALF_X_M = 0.0175
FINGER_HALF_Y_M = 0.0345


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
        self._plan = WaypointPlan(plan_waypoints(self.skill, self.scene, self.rng, self.layout), quat)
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
