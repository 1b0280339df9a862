"""The discrete action set of the grid scenes (stacking, assembly): six hand moves of one
grid cell and open/close, in ``skillgraph.wire.intentions.ACTIONS`` order."""

from __future__ import annotations

import numpy as np

from sim_bridge.robot.panda import MAX_GRIPPER_WIDTH_M
from skillgraph.wire.intentions import ACTIONS, action_index

MOVES = {0: (0, 1), 1: (0, -1), 2: (1, 1), 3: (1, -1), 4: (2, 1), 5: (2, -1)}  # action -> (axis, sign)
OPEN, CLOSE = ACTIONS.index("open"), ACTIONS.index("close")


def cell_limits(workspace_low_m, workspace_high_m, grid_origin, step_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Integer cell bounds of a workspace box for this grid."""
    low = np.ceil((np.asarray(workspace_low_m) - grid_origin) / step_m - 1e-9).astype(int)
    high = np.floor((np.asarray(workspace_high_m) - grid_origin) / step_m + 1e-9).astype(int)
    return low, high


def apply_action(action, cell: np.ndarray, gripper_target_m: float, cell_low: np.ndarray,
                 cell_high: np.ndarray) -> float:
    """Apply one discrete action (IntentionError unless an integer 0..7): a move updates
    ``cell`` in place, clamped to the workspace; returns the new gripper target width."""
    a = action_index(action)
    if a in MOVES:
        axis, sign = MOVES[a]
        cell[axis] = np.clip(cell[axis] + sign, cell_low[axis], cell_high[axis])
        return gripper_target_m
    return MAX_GRIPPER_WIDTH_M if a == OPEN else 0.0


def act_on_grid(world, action, cell: np.ndarray, gripper_target_m: float, cell_low: np.ndarray,
                cell_high: np.ndarray, substeps: int) -> float:
    """One action of a grid scene: update the hand's target cell (in place) and the gripper's
    target, drive ``world`` (a ``GridPandaWorld``) toward them for ``substeps`` physics steps;
    returns the new gripper target."""
    width = apply_action(action, cell, gripper_target_m, cell_low, cell_high)
    world.step(world.grid_position(cell), width, substeps)
    return width
