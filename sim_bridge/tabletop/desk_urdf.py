"""The desk (table, cabinet + drawer, sliding door, switch lever + lightbulb, button + LED)
as one URDF, generated from ``layout.py`` so geometry has a single source of truth."""

from __future__ import annotations

from dataclasses import dataclass, field

from sim_bridge.tabletop.layout import TabletopLayout

_COLOURS = {
    "table": (0.72, 0.58, 0.42, 1.0),
    "wood": (0.55, 0.40, 0.26, 1.0),
    "grey": (0.45, 0.45, 0.48, 1.0),
    "handle": (0.15, 0.15, 0.15, 1.0),
    "door": (0.30, 0.45, 0.70, 1.0),
    "lever": (0.85, 0.85, 0.85, 1.0),
    "button": (0.80, 0.15, 0.15, 1.0),
    "bulb_off": (0.35, 0.35, 0.30, 1.0),
    "led_off": (0.10, 0.25, 0.10, 1.0),
}

# Colours the world switches to when a light is on (applied only when rendering).
LIGHT_ON_RGBA = {"lightbulb": (1.0, 0.95, 0.35, 1.0), "led": (0.2, 1.0, 0.2, 1.0)}
LIGHT_OFF_RGBA = {"lightbulb": _COLOURS["bulb_off"], "led": _COLOURS["led_off"]}


def _v(xs) -> str:
    return " ".join(f"{x:.5f}" for x in xs)


@dataclass
class _Link:
    name: str
    mass: float = 0.0
    shapes: list[str] = field(default_factory=list)

    def box(self, center, size, colour: str, collide: bool = True) -> _Link:
        geom = f'<geometry><box size="{_v(size)}"/></geometry>'
        origin = f'<origin xyz="{_v(center)}" rpy="0 0 0"/>'
        rgba = _v(_COLOURS[colour])
        self.shapes.append(
            f'<visual>{origin}{geom}<material name="{colour}"><color rgba="{rgba}"/></material></visual>'
        )
        if collide:
            self.shapes.append(f"<collision>{origin}{geom}</collision>")
        return self

    def sphere(self, center, radius: float, colour: str) -> _Link:
        rgba = _v(_COLOURS[colour])
        self.shapes.append(
            f'<visual><origin xyz="{_v(center)}"/><geometry><sphere radius="{radius:.4f}"/></geometry>'
            f'<material name="{colour}"><color rgba="{rgba}"/></material></visual>'
        )
        return self

    def xml(self) -> str:
        inertia = max(self.mass, 1e-3) * 1e-3
        inertial = (
            f'<inertial><origin xyz="0 0 0"/><mass value="{self.mass:.4f}"/>'
            f'<inertia ixx="{inertia:.6f}" iyy="{inertia:.6f}" izz="{inertia:.6f}" ixy="0" ixz="0" iyz="0"/></inertial>'
        )
        return f'<link name="{self.name}">{inertial}{"".join(self.shapes)}</link>'


def _joint(name, kind, parent, child, origin, axis=(1, 0, 0), lower=0.0, upper=0.0) -> str:
    limit = f'<limit lower="{lower:.5f}" upper="{upper:.5f}" effort="1000" velocity="10"/>' if kind != "fixed" else ""
    return (
        f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
        f'<origin xyz="{_v(origin)}" rpy="0 0 0"/><axis xyz="{_v(axis)}"/>{limit}</joint>'
    )


def build_desk_urdf(layout: TabletopLayout) -> str:
    """Return the desk URDF text. Joint names equal ``layout.SCENE_JOINTS``."""
    d, s, w, b = layout.drawer, layout.slider, layout.switch, layout.button
    base = _Link("desk_base")
    base.box(layout.table_center, layout.table_size, "table")
    # Cabinet as five walls so the drawer has somewhere to go (the open side faces the robot).
    cx, cy, cz = d.cabinet_center
    sx, sy, sz = d.cabinet_size
    t = 0.015
    base.box((cx, cy, cz + sz / 2 - t / 2), (sx, sy, t), "wood")  # top
    base.box((cx, cy - sy / 2 + t / 2, cz), (sx, t, sz), "wood")  # right wall
    base.box((cx, cy + sy / 2 - t / 2, cz), (sx, t, sz), "wood")  # left wall
    base.box((cx + sx / 2 - t / 2, cy, cz), (t, sy, sz), "wood")  # back
    base.box(s.rail_center, s.rail_size, "grey")
    base.box(
        (w.hinge[0], w.hinge[1], w.hinge[2] - w.base_size[2] / 2), w.base_size, "grey"
    )
    base.box(b.housing_center, b.housing_size, "grey")
    # Post carrying the lightbulb, behind the switch (visual only: nothing should hit it).
    post_h = w.bulb_center[2] - w.bulb_radius_m
    base.box((w.bulb_center[0], w.bulb_center[1], post_h / 2), (0.02, 0.02, post_h), "grey", collide=False)

    # Drawer: front panel + handle bar on two standoffs; tray visual only.
    drawer = _Link("drawer_link", mass=0.6)
    fx = d.front_size[0]
    drawer.box((-fx / 2, 0, d.front_center_z_m - cz), d.front_size, "wood")
    bar_x = -fx - d.handle_gap_m - d.handle_bar_size[0] / 2
    bar_z = d.handle_bar_z_m - cz
    drawer.box((bar_x, 0, bar_z), d.handle_bar_size, "handle")
    so_len = d.handle_gap_m + d.handle_bar_size[0]
    for sgn in (-1, 1):
        drawer.box(
            (-fx - so_len / 2, sgn * d.handle_standoff_y_m, bar_z), (so_len, 0.015, 0.015), "handle"
        )
    tray_len = sx - 2 * t
    drawer.box((tray_len / 2, 0, -sz / 2 + 0.02), (tray_len, sy - 2 * t - 0.01, 0.01), "wood", collide=False)

    door = _Link("slider_link", mass=0.5)
    door.box((0, 0, 0), s.door_size, "door")
    door.box((-(s.door_size[0] + s.knob_size[0]) / 2, 0, s.knob_z_m - s.rail_center[2]), s.knob_size, "handle")

    lever = _Link("switch_link", mass=0.08)
    lever.box((0, 0, w.lever_length_m / 2), (w.lever_size_xy_m, w.lever_size_xy_m, w.lever_length_m), "lever")
    k = w.knob_size_m
    lever.box((0, 0, w.lever_length_m + k / 2), (k, k, k), "handle")

    cap = _Link("button_link", mass=0.05)
    cap.box((0, 0, b.cap_size[2] / 2), b.cap_size, "button")

    bulb = _Link("lightbulb_link", mass=0.01).sphere((0, 0, 0), w.bulb_radius_m, "bulb_off")
    led = _Link("led_link", mass=0.01)
    led.box((0, 0, 0), b.led_size, "led_off", collide=False)

    housing_top = b.housing_center[2] + b.housing_size[2] / 2
    joints = [
        _joint("drawer", "prismatic", "desk_base", "drawer_link",
               (d.cabinet_front_x, cy, cz), axis=(-1, 0, 0), lower=0.0, upper=d.travel_m),
        _joint("slider", "prismatic", "desk_base", "slider_link",
               (s.door_x, s.origin_y_m, s.rail_center[2]), axis=(0, 1, 0), lower=0.0, upper=s.travel_m),
        _joint("switch", "revolute", "desk_base", "switch_link",
               w.hinge, axis=(1, 0, 0), lower=-w.limit_rad, upper=w.limit_rad),
        _joint("button", "prismatic", "desk_base", "button_link",
               (b.housing_center[0], b.housing_center[1], housing_top), axis=(0, 0, 1),
               lower=-b.travel_m, upper=0.0),
        _joint("lightbulb", "fixed", "desk_base", "lightbulb_link", w.bulb_center),
        _joint("led", "fixed", "desk_base", "led_link", b.led_center),
    ]
    links = [base, drawer, door, lever, cap, bulb, led]
    return (
        '<?xml version="1.0"?>\n<robot name="skillgraph_desk">\n'
        + "\n".join(link.xml() for link in links)
        + "\n"
        + "\n".join(joints)
        + "\n</robot>\n"
    )
