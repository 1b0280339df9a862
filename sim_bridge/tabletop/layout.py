"""Geometry of the tabletop scene, in the robot base frame (metres, radians).

One source of truth: the desk URDF is generated from these numbers
(``desk_urdf.py``), and the scripted experts and the success detectors read them.

The scene is CALVIN-like, with differences that come from a Franka Panda whose
gripper always points down (see README, "How the scene differs from CALVIN"):

* the drawer sits in a cabinet on the table, its handle facing the robot; the closed
  fingers hook behind the handle bar and pull;
* the sliding door runs along y on the left; its knob is pushed sideways;
* the switch is a lever on a hinge about x that tilts left/right (CALVIN's slides up/down,
  which a down-pointing gripper cannot lift from below); tilting it right turns the
  lightbulb on;
* the button is a spring-loaded push-button; each press toggles the LED (latching).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim_bridge.robot.timing import CONTROL_DT_S, CONTROL_HZ, PHYSICS_DT_S, PHYSICS_HZ, SUBSTEPS  # noqa: F401 (the tabletop's timing)

TABLE_TOP_Z_M = 0.0  # the robot base sits on the table top


@dataclass(frozen=True)
class DrawerLayout:
    """Cabinet on the table; the drawer slides toward the robot (-x) when opening."""

    cabinet_center: tuple[float, float, float] = (0.64, -0.33, 0.075)
    cabinet_size: tuple[float, float, float] = (0.28, 0.30, 0.15)
    travel_m: float = 0.20  # joint range [0, travel]
    handle_gap_m: float = 0.06  # x distance between drawer front face and handle bar
    handle_bar_z_m: float = 0.075
    handle_bar_size: tuple[float, float, float] = (0.015, 0.18, 0.015)  # x, y, z
    handle_standoff_y_m: float = 0.085  # standoffs at +-this from the centre (inner gap > finger width)
    front_size: tuple[float, float, float] = (0.02, 0.26, 0.08)
    front_center_z_m: float = 0.055  # low enough that the hand passes over it while hooked
    friction_n: float = 6.0

    @property
    def cabinet_front_x(self) -> float:
        return self.cabinet_center[0] - self.cabinet_size[0] / 2.0

    @property
    def front_x(self) -> float:
        """x of the drawer's front face (robot side) when closed."""
        return self.cabinet_front_x - self.front_size[0]

    @property
    def y(self) -> float:
        return self.cabinet_center[1]

    def handle_bar_x(self, opening_m: float) -> float:
        """x of the handle bar's centre for a given opening."""
        return self.front_x - self.handle_gap_m - self.handle_bar_size[0] / 2.0 - opening_m


@dataclass(frozen=True)
class SliderLayout:
    """Sliding door along y on the left; positive joint = door moved left (+y)."""

    rail_center: tuple[float, float, float] = (0.64, 0.30, 0.10)
    rail_size: tuple[float, float, float] = (0.06, 0.50, 0.20)
    origin_y_m: float = 0.20  # door centre y at joint 0
    travel_m: float = 0.22
    door_size: tuple[float, float, float] = (0.02, 0.16, 0.16)
    knob_size: tuple[float, float, float] = (0.08, 0.03, 0.04)  # long in x: the hand stays clear of the door
    knob_z_m: float = 0.11
    friction_n: float = 6.0

    @property
    def door_x(self) -> float:
        return self.rail_center[0] - self.rail_size[0] / 2.0 - self.door_size[0] / 2.0

    @property
    def knob_x(self) -> float:
        return self.door_x - self.door_size[0] / 2.0 - self.knob_size[0] / 2.0

    def knob_y(self, position_m: float) -> float:
        return self.origin_y_m + position_m


@dataclass(frozen=True)
class SwitchLayout:
    """Lever on a hinge about +x; positive angle tilts the top toward -y (right) = lightbulb on."""

    hinge: tuple[float, float, float] = (0.52, -0.03, 0.04)
    base_size: tuple[float, float, float] = (0.08, 0.08, 0.04)
    lever_length_m: float = 0.15
    lever_size_xy_m: float = 0.02
    knob_size_m: float = 0.035
    limit_rad: float = 0.45
    on_threshold_rad: float = 0.0  # lightbulb on while the lever tilts right of vertical
    friction_nm: float = 0.4
    bulb_center: tuple[float, float, float] = (0.66, -0.03, 0.30)
    bulb_radius_m: float = 0.035

    def knob_position(self, angle_rad: float) -> np.ndarray:
        """Centre of the lever's knob for a given angle."""
        r = self.lever_length_m + self.knob_size_m / 2.0
        hx, hy, hz = self.hinge
        return np.array([hx, hy - r * np.sin(angle_rad), hz + r * np.cos(angle_rad)])


@dataclass(frozen=True)
class ButtonLayout:
    """Spring-loaded push-button on the table; each press toggles the LED."""

    housing_center: tuple[float, float, float] = (0.40, -0.08, 0.015)  # the wide hand must clear an open drawer
    housing_size: tuple[float, float, float] = (0.09, 0.09, 0.03)
    cap_size: tuple[float, float, float] = (0.05, 0.05, 0.02)
    travel_m: float = 0.02  # joint range [-travel, 0]
    press_threshold_m: float = -0.010  # below this the press registers
    release_threshold_m: float = -0.004  # above this the button re-arms
    spring_force_n: float = 10.0
    led_center: tuple[float, float, float] = (0.34, -0.08, 0.005)
    led_size: tuple[float, float, float] = (0.03, 0.03, 0.01)

    @property
    def cap_top_z(self) -> float:
        """z of the cap's top when released."""
        return self.housing_center[2] + self.housing_size[2] / 2.0 + self.cap_size[2]


@dataclass(frozen=True)
class TabletopLayout:
    table_center: tuple[float, float, float] = (0.30, 0.0, -0.025)
    table_size: tuple[float, float, float] = (1.10, 1.40, 0.05)
    drawer: DrawerLayout = DrawerLayout()
    slider: SliderLayout = SliderLayout()
    switch: SwitchLayout = SwitchLayout()
    button: ButtonLayout = ButtonLayout()


LAYOUT = TabletopLayout()

# Scene articulation names, in the order of scene-state vectors and /scene/joint_states.
SCENE_JOINTS: tuple[str, ...] = ("drawer", "slider", "switch", "button")
LIGHTS: tuple[str, ...] = ("lightbulb", "led")
