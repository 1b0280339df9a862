"""Gymnasium environment of the gear-assembly task: put every spacer and gear on its shaft.

Actions: the stacking task's eight (``Discrete(8)``, ``skillgraph.wire.intentions.ACTIONS``):
six moves of the hand's target by one ``step_m`` grid cell, clamped to the workspace
(``WORKSPACE_LOW_M``..``WORKSPACE_HIGH_M``: the part region and the base plate, grasp point
15 mm to 13.5 cm above the table), open and close. No yaw: the rings are octagons whose bores
clear the shafts by 4 mm, so they go on at any yaw. Every action runs
``SUBSTEPS_PER_ACTION`` physics steps (1/15 s).

Observations:

* ``obs_mode="state"`` (default): a float32 vector laid out as ``STATE_LAYOUT``, with
  ``predicates`` followed by the 18 0/1 cues of ``observation.PREDICATE_LAYOUT`` (the grasp
  point over each part, each part held centred, each part seated), and with ``seat_cues``
  then the 6 of ``observation.SEAT_CUE_LAYOUT`` (each part over its own seat, not yet seated);
* ``obs_mode="image"``: ``Dict(state=<9 joint positions + 9 joint velocities>,
  images=uint8 (1, 96, 96, 3))``, a view of the table from across it.

Rewards: ``info["rewards"]`` holds every sparse 0/1 reward in ``rewards.INTENTIONS`` order
(lift, near and placed for each part, then assemble); the returned reward is the main one.
``info["success"]`` is the assembly reward as bool, ``info["placed"]`` the parts placed now.
Episodes have a fixed horizon (``terminated`` always False, ``truncated`` at ``max_steps``).

One part as the task (``task="spacer_a"``, ..., registered as ``skillgraph/AssemblySpacerA-v0``
and so on): the same scene, but the intentions are that part's own (lift, near, placed) and
the main one is placing it; ``info["rewards"]`` holds those three, ``info["placed"]`` still
lists every part placed. One shaft (``task="shaft_a"``, ``skillgraph/AssemblyShaftA-v0``):
its spacer's and gear's lift, near and placed, and the main one both placed at once.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np

from sim_bridge.assembly.observation import (
    PREDICATE_LAYOUT,
    SEAT_CUE_LAYOUT,
    STATE_LAYOUT,
    STATE_SIZE,
    grasp_rewards,
    with_predicates,
)
from sim_bridge.assembly.parts import PART_NAMES, PARTS
from sim_bridge.assembly.rewards import (
    GRASP_INTENTIONS,
    INTENTIONS,
    MAIN_INDEX,
    AssemblyConfigError,
    AssemblyRewardConfig,
    AssemblyState,
    PartState,
    all_rewards,
    assembly_condition,
)
from sim_bridge.assembly.world import GRID_ORIGIN, AssemblyWorld
from sim_bridge.robot import cameras
from sim_bridge.robot.grid_env import SUBSTEPS_PER_ACTION, GridEnv, check_env_args
from sim_bridge.robot.grid_world import TABLE_CENTER, TABLE_SIZE, TABLE_TOP_Z_M

IMAGE_STATE_SIZE = 18
Observation = np.ndarray | dict[str, np.ndarray]

START_CELL = np.array([1, 0, 3])  # over the middle of the part region, at travel height
WORKSPACE_LOW_M = np.array([0.38, -0.18, 0.015])
WORKSPACE_HIGH_M = np.array([0.62, 0.18, 0.135])
# Where a seated part's centre is: over its shaft, half its height above its seat.
SEAT_CENTRES = {n: np.array([*PARTS[n].shaft_xy, PARTS[n].seat_z_m + PARTS[n].height_m / 2.0])
                for n in PART_NAMES}
IMAGE_CAMERA = cameras.CameraSpec(96, 96, fov_deg=50.0)


MAIN_TASK = "assemble"  # the whole assembly; a part's name makes that part alone the task
SHAFT_TASKS = ("shaft_a", "shaft_b", "shaft_c")  # one shaft's spacer and gear, both placed


def task_parts(task: str) -> tuple[str, ...]:
    """The parts a task is about: all of them, a shaft's spacer and gear, or one part."""
    if task == MAIN_TASK:
        return PART_NAMES
    if task in SHAFT_TASKS:
        return (f"spacer_{task[-1]}", f"gear_{task[-1]}")
    if task not in PART_NAMES:
        raise ValueError(f"task must be {MAIN_TASK!r}, a shaft ({', '.join(SHAFT_TASKS)}) or a part "
                         f"({', '.join(PART_NAMES)}), got {task!r}")
    return (task,)


def task_intentions(task: str, grasps: bool = False) -> tuple[tuple[str, ...], np.ndarray | None]:
    """(the task's intentions, the indices among ``INTENTIONS`` of those recorded there, None for
    all). A shaft task's last intention (both its parts placed) has no column there: it is
    derived; with ``grasps`` the task's ``grasp_<p>`` intentions come first, read from the
    observation."""
    parts = task_parts(task)
    grasp = tuple(f"grasp_{p}" for p in parts) if grasps else ()
    if task == MAIN_TASK:
        return (*grasp, *INTENTIONS), (np.arange(len(INTENTIONS)) if grasps else None)
    names = tuple(f"{kind}_{p}" for kind in ("lift", "near", "placed") for p in parts)
    main = (task,) if task in SHAFT_TASKS else ()
    return (*grasp, *names, *main), np.array([INTENTIONS.index(n) for n in names])


class _Reading(NamedTuple):
    grasp: np.ndarray  # the point between the fingertips
    state: AssemblyState


class AssemblyEnv(GridEnv):
    """Assemble three spacers and three gears on their shafts (see the module docstring)."""

    intentions: tuple[str, ...] = INTENTIONS
    main_intention = INTENTIONS[MAIN_INDEX]
    recorded_intentions: tuple[str, ...] = INTENTIONS  # what the graph's bags record, whatever the task
    part_names: tuple[str, ...] = PART_NAMES  # what info["placed"] lists

    def __init__(self, obs_mode: str = "state", max_steps: int = 300, step_m: float = 0.03,
                 reward_config: AssemblyRewardConfig | None = None, render_mode: str | None = None,
                 gui: bool = False, task: str = MAIN_TASK, grasp_intentions: bool = False,
                 predicates: bool = False, seat_cues: bool = False) -> None:
        super().__init__()
        max_steps = check_env_args(obs_mode, render_mode, self.metadata["render_modes"], max_steps)
        self.task = task
        self.intentions, self._task_index = task_intentions(task, grasp_intentions)
        self._grasp_parts = tuple(n[len("grasp_"):] for n in self.intentions if n in GRASP_INTENTIONS)
        self.main_intention = self.intentions[-1]
        self._full_rewards = np.zeros(len(INTENTIONS), np.float32)
        if step_m != 0.03:
            # The scene is laid out on 3 cm cells: shafts and part cells sit on them.
            raise ValueError(f"the assembly scene is laid out for step_m=0.03 m, got {step_m!r}")
        self.reward_config = reward_config if reward_config is not None else AssemblyRewardConfig()
        if not isinstance(self.reward_config, AssemblyRewardConfig):
            raise AssemblyConfigError(f"reward_config must be an AssemblyRewardConfig, got "
                                      f"{type(reward_config).__name__}")
        self.predicates, self.seat_cues = bool(predicates), bool(seat_cues)
        if self.seat_cues and not self.predicates:
            raise AssemblyConfigError("seat_cues come after the cues: they need predicates=True")
        self.world = AssemblyWorld(gui=gui, step_m=float(step_m))
        cue_layout = (PREDICATE_LAYOUT if self.predicates else ()) + (SEAT_CUE_LAYOUT if self.seat_cues else ())
        self._init_grid(obs_mode, max_steps, step_m, render_mode, (WORKSPACE_LOW_M, WORKSPACE_HIGH_M), GRID_ORIGIN,
                        STATE_LAYOUT, (1, IMAGE_CAMERA.height, IMAGE_CAMERA.width, 3), cue_layout)

    def _expert(self) -> Callable[[np.ndarray], int]:
        from sim_bridge.assembly.expert import AssemblyExpert  # the expert reads this module's layout

        return AssemblyExpert(step_m=self.step_m).act  # the forward order, as the shipped bags

    def _start_cell(self) -> np.ndarray:
        return np.clip(START_CELL, self.cell_low, self.cell_high).copy()

    def _read(self) -> tuple[np.ndarray, np.ndarray, _Reading]:
        w = self.world
        joints, velocities, _ = w.robot.joint_state()
        grasp = w.grasp_position()
        touched = w.touched_parts()
        parts = {}
        for name in PART_NAMES:
            body = w.parts[name]
            s = w.body_state(body)
            parts[name] = PartState(s.position, s.quat_xyzw, float(np.linalg.norm(s.linear_velocity)),
                                    body in touched)
        return joints, velocities, _Reading(grasp, AssemblyState(parts))

    def _state_vector(self, joints: np.ndarray, r: _Reading) -> list[Any]:
        chunks = [joints, r.grasp, [float(joints[7] + joints[8])]]
        for name in PART_NAMES:
            p = r.state.parts[name]
            chunks += [p.position, p.quat_xyzw, p.position - r.grasp, SEAT_CENTRES[name] - p.position]
        return chunks

    def _append_cues(self, state: np.ndarray) -> np.ndarray:
        return with_predicates(state, self.reward_config, self.seat_cues)

    def _images(self) -> np.ndarray:
        return self.world.observation_image(IMAGE_CAMERA)[None]

    def _condition(self, r: _Reading) -> bool:
        return assembly_condition(r.state, self.reward_config)

    def _rewards(self, r: _Reading, flat: np.ndarray) -> np.ndarray:
        self._full_rewards = all_rewards(r.state, self.reward_config, self._stable)
        if self._task_index is None:
            return self._full_rewards
        # The grasp rewards read the observation itself, as they do from a bag.
        return self.task_rewards(self._full_rewards, flat if self._grasp_parts else None)

    def task_rewards(self, full: np.ndarray, obs: np.ndarray | None = None) -> np.ndarray:
        """This task's rewards from the whole assembly's (``INTENTIONS`` order, last axis) and,
        for the grasp intentions, the state observations the rewards came with (the one after
        each action; same leading axes): what a bag recorded on the whole assembly is worth here."""
        if self._task_index is None:
            return full
        picked = full[..., self._task_index]
        if self.task in SHAFT_TASKS:  # both of the shaft's parts placed now
            both = (picked[..., -2] > 0) & (picked[..., -1] > 0)
            picked = np.concatenate([picked, both[..., None]], axis=-1)
        if self._grasp_parts:
            if obs is None:
                raise ValueError(f"the grasp intentions of task {self.task!r} are read from the observations: "
                                 f"task_rewards needs them")
            picked = np.concatenate([grasp_rewards(obs, self._grasp_parts, self.reward_config), picked], axis=-1)
        return np.asarray(picked, np.float32)

    def _info(self, rewards: np.ndarray, r: _Reading) -> dict[str, Any]:
        half = np.array(TABLE_SIZE[:2]) / 2.0
        off = [n for n, p in r.state.parts.items()
               if p.position[2] < TABLE_TOP_Z_M - 0.01 or np.any(np.abs(p.position[:2] - TABLE_CENTER[:2]) > half)]
        n = len(PART_NAMES)
        placed = [name for i, name in enumerate(PART_NAMES) if self._full_rewards[2 * n + i] > 0]
        return {"rewards": rewards, "success": bool(rewards[self._main_index] > 0), "placed": placed,
                "steps": self._steps, "stable_steps": self._stable, "parts_off_table": off,
                "hand_cell": self._hand_cell()}


__all__ = ["MAIN_TASK", "SHAFT_TASKS", "AssemblyEnv", "task_parts",
           "INTENTIONS", "STATE_LAYOUT", "STATE_SIZE", "SUBSTEPS_PER_ACTION",
           "task_intentions"]
