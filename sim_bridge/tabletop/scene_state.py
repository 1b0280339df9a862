"""Ground-truth scene state of the desk, without PyBullet (the sequencer judges success
from it on the graph and must not need a physics engine)."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from sim_bridge.tabletop.layout import LAYOUT, LIGHTS, SCENE_JOINTS, TabletopLayout


@dataclass(frozen=True)
class SceneState:
    """Ground-truth state of the desk. Joint values in m (drawer, slider, button) or rad (switch)."""

    drawer: float = 0.0  # opening, 0 = closed
    slider: float = 0.0  # door travel to the left (+y)
    switch: float = -0.35  # lever angle, > 0 = lightbulb on
    button: float = 0.0  # cap travel, negative = pressed
    lightbulb: bool = False
    led: bool = False

    def joint_positions(self) -> np.ndarray:
        return np.array([getattr(self, n) for n in SCENE_JOINTS], dtype=float)

    def lights(self) -> np.ndarray:
        return np.array([float(getattr(self, n)) for n in LIGHTS])

    def as_dict(self) -> dict:
        return {n: getattr(self, n) for n in SCENE_JOINTS + LIGHTS}


def scene_limits(layout: TabletopLayout = LAYOUT) -> dict[str, tuple[float, float]]:
    return {
        "drawer": (0.0, layout.drawer.travel_m),
        "slider": (0.0, layout.slider.travel_m),
        "switch": (-layout.switch.limit_rad, layout.switch.limit_rad),
        "button": (-layout.button.travel_m, 0.0),
    }


def with_lights(state: SceneState, layout: TabletopLayout = LAYOUT) -> SceneState:
    """``state`` with the lightbulb derived from the switch angle (as the world does)."""
    return replace(state, lightbulb=state.switch > layout.switch.on_threshold_rad)


def scene_from_arrays(joint_names, joint_positions, lights: dict[str, bool]) -> SceneState:
    """A SceneState from /scene/joint_states values and /scene/lights flags (as on the wire)."""
    values = dict(zip(joint_names, (float(v) for v in joint_positions), strict=True))
    missing = [n for n in SCENE_JOINTS if n not in values]
    if missing:
        raise ValueError(f"scene joint state lacks {missing} (got {list(joint_names)})")
    return SceneState(**{n: values[n] for n in SCENE_JOINTS}, lightbulb=bool(lights.get("lightbulb", False)),
                      led=bool(lights.get("led", False)))
