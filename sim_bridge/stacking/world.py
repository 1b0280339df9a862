"""The box-stacking scene of SAC-Q: a Panda over a table with a red and a green cube.

``StackWorld`` owns one PyBullet client (DIRECT by default, GUI on request) and knows
nothing of Gymnasium; ``stack_env.StackEnv`` drives it with discrete actions.

* Table top at z = 0 (the robot base stands on it), a floor far below so a box knocked
  off the table comes to rest somewhere finite.
* Two 5 cm cubes (0.1 kg, friction 1.0) dropped from a few millimetres onto cells of the
  hand's action grid in a 0.18 m x 0.24 m region in front of the robot, with a small
  jitter, at least ``MIN_SEPARATION_M`` apart, then settled. Cells of the grid, because a
  policy that moves the hand in fixed steps can then centre the gripper on a box.
* The Panda (low-poly meshes) with the gripper pointing down and open above the region.
* Cameras: a static 200x200 view for ``render()`` and a stereo "head" pair (64x64,
  6 cm apart, above the far side of the table looking at the robot), rendered only when
  asked for.

Each reset restores the physics state saved after construction before placing the
boxes, so an episode depends only on its seed, not on the episodes before it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim_bridge.robot import cameras
from sim_bridge.robot.grid_world import TABLE_CENTER, TABLE_SIZE, TABLE_TOP_Z_M, GridPandaWorld
from sim_bridge.robot.panda import MAX_GRIPPER_WIDTH_M
from sim_bridge.stacking.rewards import BOX_SIZE_M

__all__ = ["GRID_ORIGIN", "HEAD_CAMERA", "TABLE_CENTER", "TABLE_SIZE", "TABLE_TOP_Z_M", "BoxState", "StackWorld"]

BOX_MASS_KG = 0.1
BOX_FRICTION = 1.0
RED_RGBA = (0.85, 0.15, 0.12, 1.0)
GREEN_RGBA = (0.15, 0.70, 0.20, 1.0)

# The hand's action grid: cell (i, j, k) is GRID_ORIGIN + step * (i, j, k). The grasp point
# at k = 0 sits 5 mm below the centre of a box on the table: fingertips ~8 mm above the top.
GRID_ORIGIN = np.array([0.50, 0.0, 0.02])
# Boxes are dropped on grid cells inside this x, y region (m): 0.41..0.59 x -0.12..0.12 for
# 3 cm steps, i.e. 7 x 9 cells.
BOX_REGION_LOW_M = np.array([0.40, -0.125])
BOX_REGION_HIGH_M = np.array([0.60, 0.125])
MIN_SEPARATION_M = 0.10
BOX_JITTER_M = 0.004  # uniform +- around the cell centre
BOX_YAW_JITTER_RAD = 0.08
DROP_HEIGHT_M = 0.003
SETTLE_SUBSTEPS = 24

# The "head" faces the robot from across the table: from behind the robot (where the HSR's
# head is) the Panda's own arm hides the cubes.
HEAD_CAMERA = cameras.CameraSpec(64, 64, fov_deg=42.0)
_HEAD_EYE = np.array([1.00, 0.0, 0.55])
_HEAD_TARGET = np.array([0.50, 0.0, 0.04])
_HEAD_BASELINE_M = 0.06


@dataclass(frozen=True)
class BoxState:
    position: np.ndarray
    quat_xyzw: np.ndarray
    linear_velocity: np.ndarray


class StackWorld(GridPandaWorld):
    """Panda, table, red and green cube in one PyBullet client."""

    def __init__(self, gui: bool = False, step_m: float = 0.03, box_size_m: float = BOX_SIZE_M) -> None:
        super().__init__(GRID_ORIGIN, gui=gui, step_m=step_m)
        self.box_size_m = float(box_size_m)
        self.red = self._cube(RED_RGBA, (0.45, -0.1, 0.3))
        self.green = self._cube(GREEN_RGBA, (0.45, 0.1, 0.3))
        self._save_initial_state()

    # -- construction -------------------------------------------------------------------
    def _cube(self, rgba, position) -> int:
        half = [self.box_size_m / 2.0] * 3
        col = self._p.createCollisionShape(self._p.GEOM_BOX, halfExtents=half)
        vis = self._p.createVisualShape(self._p.GEOM_BOX, halfExtents=half, rgbaColor=rgba)
        # Maximal coordinates (a plain rigid body): resting contacts cost half of what a
        # one-link multibody's do, which is most of the physics time of this scene.
        body = self._p.createMultiBody(BOX_MASS_KG, col, vis, basePosition=position, useMaximalCoordinates=True)
        # No rolling/spinning friction: those constraint rows doubled the cost of a physics step.
        self._p.changeDynamics(body, -1, lateralFriction=BOX_FRICTION, restitution=0.0)
        return body

    # -- reset --------------------------------------------------------------------------
    def sample_box_cells(self, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """Two distinct (i, j) cells at least MIN_SEPARATION_M apart."""
        lo = np.ceil((BOX_REGION_LOW_M - GRID_ORIGIN[:2]) / self.step_m - 1e-9).astype(int)
        hi = np.floor((BOX_REGION_HIGH_M - GRID_ORIGIN[:2]) / self.step_m + 1e-9).astype(int)
        cells = np.array([(i, j) for i in range(lo[0], hi[0] + 1) for j in range(lo[1], hi[1] + 1)])
        while True:  # most pairs qualify (~85 % for 3 cm steps): a draw or two
            a, b = rng.choice(len(cells), size=2, replace=False)
            if np.linalg.norm(cells[a] - cells[b]) * self.step_m >= MIN_SEPARATION_M:
                return cells[a], cells[b]

    def reset(self, rng: np.random.Generator, hand_cell, gripper_width_m: float = MAX_GRIPPER_WIDTH_M) -> None:
        """Restore the pristine physics, put the hand at ``hand_cell``, drop both boxes, settle."""
        p = self._p
        self._restore_initial_state()
        green_cell, red_cell = self.sample_box_cells(rng)
        for body, cell in ((self.green, green_cell), (self.red, red_cell)):
            xy = self.grid_position((*cell, 0))[:2] + rng.uniform(-BOX_JITTER_M, BOX_JITTER_M, 2)
            yaw = rng.uniform(-BOX_YAW_JITTER_RAD, BOX_YAW_JITTER_RAD)
            pos = [float(xy[0]), float(xy[1]), TABLE_TOP_Z_M + self.box_size_m / 2.0 + DROP_HEIGHT_M]
            p.resetBasePositionAndOrientation(body, pos, p.getQuaternionFromEuler([0.0, 0.0, yaw]))
            p.resetBaseVelocity(body, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
        self._reset_robot(hand_cell, gripper_width_m)
        self.settle(SETTLE_SUBSTEPS)

    # -- state --------------------------------------------------------------------------
    def box_state(self, body: int) -> BoxState:
        pos, quat = self._p.getBasePositionAndOrientation(body)
        lin, _ = self._p.getBaseVelocity(body)
        return BoxState(np.array(pos), np.array(quat), np.array(lin))

    # -- cameras ------------------------------------------------------------------------
    def head_images(self) -> np.ndarray:
        """The stereo head pair, (2, 64, 64, 3) uint8: left eye first."""
        forward = _HEAD_TARGET - _HEAD_EYE
        left = np.cross([0.0, 0.0, 1.0], forward)
        left /= np.linalg.norm(left)
        out = np.empty((2, HEAD_CAMERA.height, HEAD_CAMERA.width, 3), dtype=np.uint8)
        for n, side in enumerate((1.0, -1.0)):
            eye = _HEAD_EYE + side * 0.5 * _HEAD_BASELINE_M * left
            view = self._p.computeViewMatrix(eye.tolist(), (eye + forward).tolist(), [0.0, 0.0, 1.0])
            out[n] = cameras.render(self._p, HEAD_CAMERA, view)
        return out
