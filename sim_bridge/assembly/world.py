"""The gear-assembly scene: the stacking scene's Panda and table, a base plate with three
shafts and six ring-shaped parts (``parts``) that start flat at random on the table.

Physics choices that make insertion reliable (see the README's "Gear assembly"):

* rings are compounds of eight boxes (PyBullet has no hollow primitive and a concave mesh
  can only be static), plain rigid bodies (maximal coordinates, as the stacking cubes);
* 4 mm radial clearance between a bore and a shaft; parts start within +-2 mm of a grid cell,
  so a part grasped centred on its cell is within the clearance over its shaft's cell;
* shafts friction 0.2 against parts 0.8 (PyBullet multiplies them: 0.16), so a released
  ring slides down its shaft; table, plate and fingers 1.0;
* the stacking scene's 240 Hz physics, 16 substeps per action and 50 solver iterations.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim_bridge.assembly.parts import (
    PART_NAMES,
    PARTS,
    PLATE_CENTER_M,
    PLATE_SIZE_M,
    PLATE_TOP_Z_M,
    SHAFT_RADIUS_M,
    SHAFT_TOP_Z_M,
    SHAFTS,
    ring_segments,
)
from sim_bridge.robot import cameras
from sim_bridge.robot.grid_world import TABLE_TOP_Z_M, GridPandaWorld
from sim_bridge.robot.panda import MAX_GRIPPER_WIDTH_M

# Grid of the hand: k = 0 puts the grasp point 15 mm above the table, so the fingertips
# (11 mm under it) clear the table by 4 mm and close on a 2-2.5 cm tall part.
GRID_ORIGIN = np.array([0.44, 0.0, 0.015])
# Parts start on cells i = -2..3 (x 0.38..0.53 m), j = -6..6 (y -0.18..0.18 m), any two of them
# at least 3 cells apart in x or 4 in y, so open fingers (they reach 7 cm to either side in y)
# never land on a neighbour.
PART_CELLS_LOW = np.array([-2, -6])
PART_CELLS_HIGH = np.array([3, 6])
MIN_CELL_GAP = np.array([3, 4])
PART_JITTER_M = 0.002
PART_YAW_JITTER_RAD = 0.08
DROP_HEIGHT_M = 0.002
SETTLE_SUBSTEPS = 24
PART_FRICTION = 0.8
SHAFT_FRICTION = 0.2
PLATE_RGBA = (0.55, 0.55, 0.58, 1.0)
SHAFT_RGBA = (0.80, 0.80, 0.82, 1.0)

# Static camera for pictures and videos: from across the table, facing the robot, so the arm
# is behind the parts (from the robot's side its hand hides a part at the start). Larger than
# the stacking view: six small parts.
STATIC_CAMERA = cameras.CameraSpec(320, 240, fov_deg=45.0)
_STATIC_EYE = (1.05, 0.0, 0.60)
_STATIC_TARGET = (0.50, 0.0, 0.0)


@dataclass(frozen=True)
class BodyState:
    position: np.ndarray
    quat_xyzw: np.ndarray
    linear_velocity: np.ndarray


class AssemblyWorld(GridPandaWorld):
    """Panda, table, base plate with three shafts and six parts in one PyBullet client."""

    def __init__(self, gui: bool = False, step_m: float = 0.03) -> None:
        super().__init__(GRID_ORIGIN, gui=gui, step_m=step_m, static_eye=_STATIC_EYE,
                         static_target=_STATIC_TARGET, static_camera=STATIC_CAMERA)
        self.parts: dict[str, int] = {}
        self._part_ids: tuple[int, ...] = ()
        self._build_scene()

    # -- construction -------------------------------------------------------------------
    def _build_scene(self) -> None:
        """Plate and shafts; the parts come with each reset. Unlike the stacking scene, a reset
        does not restore a saved state but rebuilds the client: with compound bodies, restoreState
        left broadphase and contact state of the previous episode behind, and a seed's trajectory
        depended on the episodes before it (measured: it diverged after 5 actions). A rebuild
        costs ~30 ms per episode (1-2 % of it)."""
        self.plate = self._static_box(PLATE_CENTER_M, PLATE_SIZE_M, PLATE_RGBA)
        self.shafts = {name: self._shaft(xy) for name, xy in SHAFTS.items()}
        self._ring_shapes = {name: self._ring_shapes_of(name) for name in PART_NAMES}

    def _shaft(self, xy) -> int:
        p = self._p
        length = SHAFT_TOP_Z_M - PLATE_TOP_Z_M
        col = p.createCollisionShape(p.GEOM_CYLINDER, radius=SHAFT_RADIUS_M, height=length)
        vis = p.createVisualShape(p.GEOM_CYLINDER, radius=SHAFT_RADIUS_M, length=length, rgbaColor=SHAFT_RGBA)
        body = p.createMultiBody(0.0, col, vis, basePosition=(xy[0], xy[1], PLATE_TOP_Z_M + length / 2.0))
        p.changeDynamics(body, -1, lateralFriction=SHAFT_FRICTION)
        return body

    def _ring_shapes_of(self, name: str) -> tuple[int, int]:
        """Collision and visual shape of a part (made once, shared by its bodies)."""
        p, spec = self._p, PARTS[name]
        segments = ring_segments(spec)
        half = [s[0] for s in segments]
        centres = [s[1] for s in segments]
        quats = [p.getQuaternionFromEuler([0.0, 0.0, s[2]]) for s in segments]
        col = p.createCollisionShapeArray([p.GEOM_BOX] * len(segments), halfExtents=half,
                                          collisionFramePositions=centres, collisionFrameOrientations=quats)
        vis = p.createVisualShapeArray([p.GEOM_BOX] * len(segments), halfExtents=half,
                                       rgbaColors=[spec.rgba] * len(segments),
                                       visualFramePositions=centres, visualFrameOrientations=quats)
        return col, vis

    def _ring(self, name: str, position, quat_xyzw) -> int:
        p = self._p
        col, vis = self._ring_shapes[name]
        body = p.createMultiBody(PARTS[name].mass_kg, col, vis, basePosition=position,
                                 baseOrientation=quat_xyzw, useMaximalCoordinates=True)
        # Sleeping: a part at rest for 2 s leaves the solver until something touches it (-25 % of
        # an action's time with six resting parts).
        p.changeDynamics(body, -1, lateralFriction=PART_FRICTION, restitution=0.0,
                         activationState=p.ACTIVATION_STATE_ENABLE_SLEEPING)
        return body

    # -- reset --------------------------------------------------------------------------
    def sample_part_cells(self, rng: np.random.Generator) -> dict[str, np.ndarray]:
        """One (i, j) cell per part, any two at least MIN_CELL_GAP apart in i or in j."""
        cells = np.array([(i, j) for i in range(PART_CELLS_LOW[0], PART_CELLS_HIGH[0] + 1)
                          for j in range(PART_CELLS_LOW[1], PART_CELLS_HIGH[1] + 1)])
        while True:  # a few restarts at most: the region holds up to 8 parts at the minimum gap
            chosen: list[np.ndarray] = []
            for idx in rng.permutation(len(cells)):
                c = cells[idx]
                if all(np.any(np.abs(c - o) >= MIN_CELL_GAP) for o in chosen):
                    chosen.append(c)
                    if len(chosen) == len(PART_NAMES):
                        return dict(zip(PART_NAMES, chosen, strict=True))

    def reset(self, rng: np.random.Generator, hand_cell, gripper_width_m: float = MAX_GRIPPER_WIDTH_M) -> None:
        """Rebuild the client, put the hand at ``hand_cell``, make the parts at random cells, settle."""
        p = self._p
        self._rebuild_base()
        self._build_scene()
        parts = {}
        for name, cell in self.sample_part_cells(rng).items():
            xy = self.grid_position((*cell, 0))[:2] + rng.uniform(-PART_JITTER_M, PART_JITTER_M, 2)
            yaw = rng.uniform(-PART_YAW_JITTER_RAD, PART_YAW_JITTER_RAD)
            pos = [float(xy[0]), float(xy[1]), TABLE_TOP_Z_M + PARTS[name].height_m / 2.0 + DROP_HEIGHT_M]
            parts[name] = self._ring(name, pos, p.getQuaternionFromEuler([0.0, 0.0, yaw]))
        self.parts = parts
        self._part_ids = tuple(parts[n] for n in PART_NAMES)
        self._reset_robot(hand_cell, gripper_width_m)
        self.settle(SETTLE_SUBSTEPS)

    def place_part(self, name: str, position, yaw_rad: float = 0.0) -> None:
        """Teleport a part to ``position``, upright, at rest (scripted states for tests and pictures)."""
        p = self._p
        p.resetBasePositionAndOrientation(self.parts[name], [float(v) for v in position],
                                          p.getQuaternionFromEuler([0.0, 0.0, float(yaw_rad)]))
        p.resetBaseVelocity(self.parts[name], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
        p.changeDynamics(self.parts[name], -1, activationState=p.ACTIVATION_STATE_WAKE_UP)

    # -- state --------------------------------------------------------------------------
    def body_state(self, body: int) -> BodyState:
        pos, quat = self._p.getBasePositionAndOrientation(body)
        lin, _ = self._p.getBaseVelocity(body)
        return BodyState(np.array(pos), np.array(quat), np.array(lin))

    def observation_image(self, spec: cameras.CameraSpec) -> np.ndarray:
        """The image observation: across the table, a little lower than the static camera."""
        view = self._p.computeViewMatrix((0.95, 0.0, 0.45), (0.50, 0.0, 0.0), (0.0, 0.0, 1.0))
        return cameras.render(self._p, spec, view)

    def touched_parts(self) -> set[int]:
        """Bodies of the parts a finger touches now (one contact query per finger)."""
        out = set()
        for link in (9, 10):
            for c in self._p.getContactPoints(bodyA=self.robot.body, linkIndexA=link):
                out.add(c[2])
        return out.intersection(self._part_ids)
