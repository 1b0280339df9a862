"""Execute GMM skills (``skillgraph.skills.skill.Skill``) in the tabletop world: one skill, or a
task (a sequence of skills run back to back from wherever the previous one ended)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Mapping

import numpy as np

from sim_bridge.tabletop.skills import SKILL_STEP_LIMIT, SSP_REGION, StartRegion, is_success, sample_precondition
from sim_bridge.tabletop.world import SceneState, TabletopWorld
from skillgraph.skills.refinement import RefinementSpace
from skillgraph.sacngmm.policies import RefinerObservation, safe_delta
from skillgraph.seeding import make_rng
from skillgraph.skills.skill import Skill
from skillgraph.skill_ids import canonical_skill_id, completed_in_order, parse_task

GRIPPER_CLOSED_M = 0.0

# Called before each control step with (skill id, step index); returns the skill to use
# for that step — the hook through which a refiner swaps in refined parameters.
StepHook = Callable[[str, int, Skill], Skill]


class RefinerHook:
    """A ``StepHook`` that asks a refiner policy for a delta every ``macro_step`` control
    steps (observation: EE pose + gripper image, rendered only then) and runs the refined
    skill until the next decision -- the refinement env's and the graph's schedule."""

    def __init__(self, world: TabletopWorld, policy, macro_step: int = 16, mask=None) -> None:
        self.world, self.policy, self.macro_step = world, policy, int(macro_step)
        self.mask = mask  # optional (K*10,) 0/1 array: fields the refiner may change (ablations)
        self._space_of: dict[str, RefinementSpace] = {}
        self._active: Skill | None = None
        self.warnings = 0

    def __call__(self, sid: str, step: int, skill: Skill) -> Skill:
        if step % self.macro_step:
            return self._active or skill
        space = self._space_of.get(sid)
        if space is None:  # built once per skill: a decision must not rebuild it
            space = self._space_of[sid] = RefinementSpace(skill)
        pos, quat = self.world.ee_pose()
        delta, warning = safe_delta(space, self.policy.act(
            RefinerObservation(sid, step, pos, quat, self.world.gripper_image())))
        if self.mask is not None:
            delta = delta * self.mask
        self.warnings += warning is not None
        self._active = space.apply(delta).skill
        return self._active


@dataclass
class SkillRun:
    skill: str
    success: bool
    steps: int
    start_scene: SceneState
    final_scene: SceneState
    ee_path: np.ndarray | None = None  # (steps + 1, 3) when recorded


@dataclass
class TaskRun:
    task: str
    seed: int
    runs: list[SkillRun] = field(default_factory=list)

    @property
    def completed(self) -> int:
        """Skills completed in order before the first failure (the paper's task metric)."""
        return completed_in_order(r.success for r in self.runs)


def run_skill(world: TabletopWorld, skill: Skill, max_steps: int = SKILL_STEP_LIMIT,
              hook: StepHook | None = None, record_path: bool = False) -> SkillRun:
    """Run ``skill`` from the world's current state until its detector fires or ``max_steps``."""
    sid = skill.skill_id
    start = world.scene_state()
    path = [world.ee_pose()[0]] if record_path else None
    now = start
    for step in range(max_steps):
        active = hook(sid, step, skill) if hook else skill
        pos = world.ee_pose()[0]
        target_pos, target_quat = active.step(pos)
        world.step(target_pos, target_quat, GRIPPER_CLOSED_M)
        now = world.scene_state()
        if path is not None:
            path.append(world.ee_pose()[0])
        if is_success(sid, start, now):
            return SkillRun(sid, True, step + 1, start, now, np.array(path) if path else None)
    return SkillRun(sid, False, max_steps, start, now, np.array(path) if path else None)


def reset_for(world: TabletopWorld, skills: list[str], seed: int,
              region: StartRegion = SSP_REGION) -> SceneState:
    """Seeded SSP start: EE pose in the start region, scene in the preconditions of ``skills``."""
    rng = make_rng(seed)
    pos, quat = region.sample(rng)
    scene = sample_precondition(skills, rng)
    world.reset(pos, quat, scene=scene)
    return world.scene_state()


def run_task(world: TabletopWorld, task: str, skills: Mapping[str, Skill], seed: int,
             max_steps: int = SKILL_STEP_LIMIT, stop_on_failure: bool = True,
             region: StartRegion = SSP_REGION, hook: StepHook | None = None) -> TaskRun:
    """Run a task string (e.g. ``"ABCD"``): one seeded start, skills back to back."""
    ids = parse_task(task)
    missing = [s for s in ids if s not in skills]
    if missing:
        raise KeyError(f"task {task}: no skill loaded for {missing}")
    reset_for(world, ids, seed, region)
    out = TaskRun(task, seed)
    for sid in ids:
        run = run_skill(world, skills[sid], max_steps, hook)
        out.runs.append(run)
        if not run.success and stop_on_failure:
            break
    return out


def skill_success_rate(world: TabletopWorld, skill: Skill, seeds, max_steps: int = SKILL_STEP_LIMIT,
                       region: StartRegion = SSP_REGION, hook: StepHook | None = None) -> list[SkillRun]:
    """Run one skill from each seeded SSP start (scene in its precondition)."""
    sid = canonical_skill_id(skill.skill_id)
    runs = []
    for seed in seeds:
        reset_for(world, [sid], seed, region)
        runs.append(run_skill(world, skill, max_steps, hook))
    return runs
