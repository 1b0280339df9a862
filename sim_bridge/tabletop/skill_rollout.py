"""Execute GMM skills (``skillgraph.skills.skill.Skill``) in the tabletop world: one skill, or a
task (a sequence of skills run back to back from wherever the previous one ended).

The in-process peer of the node graph: the loop steps the world and feeds the core's task
state machine (``skillgraph.task_machine``, which the ``sequencer`` node drives too), and a
refiner hook runs the core's macro-step routine (``skillgraph.sacngmm.macro_step``, as the
``skill_refiner`` and ``skill_executor`` nodes do), so both give the same outcome."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numpy as np

from sim_bridge.tabletop.skills import ENTRY, SKILL_STEP_LIMIT, SSP_REGION, StartRegion, is_success, sample_precondition
from sim_bridge.tabletop.world import SceneState, TabletopWorld
from skillgraph.sacngmm.macro_step import MACRO_STEP, MacroStepRefiner
from skillgraph.sacngmm.policies import RefinerObservation, RefinerPolicy
from skillgraph.seeding import make_rng
from skillgraph.skill_ids import canonical_skill_id, completed_in_order, parse_task
from skillgraph.skills.entry import SkillMotion, check_entry_mode
from skillgraph.skills.skill import Skill
from skillgraph.task_machine import TaskMachine

GRIPPER_CLOSED_M = 0.0

# Called before each control step with (skill id, step index); returns the skill to use
# for that step — the hook through which a refiner swaps in refined parameters.
StepHook = Callable[[str, int, Skill], Skill]


class RefinerHook:
    """A ``StepHook`` that asks a refiner policy for a delta at every macro-step decision
    (observation: EE pose + gripper image, rendered only then) and runs the refined skill
    until the next one: the routine of ``skillgraph.sacngmm.macro_step``, as on the graph."""

    def __init__(self, world: TabletopWorld, policy: RefinerPolicy, macro_step: int = MACRO_STEP,
                 mask: np.ndarray | None = None) -> None:
        self.world, self.policy = world, policy
        # mask: optional (K*10,) 0/1 array, the fields the refiner may change (ablations).
        self.refiner = MacroStepRefiner(policy, macro_step, mask)
        self._active: Skill | None = None

    @property
    def macro_step(self) -> int:
        return self.refiner.macro_step

    @property
    def mask(self) -> np.ndarray | None:
        return self.refiner.mask

    @property
    def warnings(self) -> int:
        """Policy answers repaired so far (zero delta or clipped)."""
        return self.refiner.warnings

    def __call__(self, sid: str, step: int, skill: Skill) -> Skill:
        if not self.refiner.is_decision(step):
            return self._active or skill
        pos, quat = self.world.ee_pose()
        decision = self.refiner.decide(RefinerObservation(sid, step, pos, quat, self.world.gripper_image()), skill)
        self._active = self.refiner.apply(sid, decision.delta)
        return self._active


@dataclass
class SkillRun:
    skill: str
    success: bool
    steps: int
    start_scene: SceneState
    final_scene: SceneState
    ee_path: np.ndarray | None = None  # (steps + 1, 3) when recorded
    entry_steps: int = 0  # of ``steps``, those of the entry move (0: started in the basin)


@dataclass
class TaskRun:
    task: str
    seed: int
    runs: list[SkillRun] = field(default_factory=list)

    @property
    def completed(self) -> int:
        """Skills completed in order before the first failure (the paper's task metric)."""
        return completed_in_order(r.success for r in self.runs)


def _drive(world: TabletopWorld, machine: TaskMachine, skills: Mapping[str, Skill],
           hook: StepHook | None = None, record_path: bool = False, entry: str = "auto") -> list[SkillRun]:
    """Step the world from its current state and feed ``machine`` each step until it is done:
    one ``SkillRun`` per skill that ended. The sequencer node drives the same machine; each
    skill makes its entry move first when ``entry`` (``skillgraph.skills.entry``) asks for one,
    as the executor node does."""
    check_entry_mode(entry)
    runs: list[SkillRun] = []
    now = machine.feed(0, world.scene_state())
    path = [world.ee_pose()[0]] if record_path else None
    motion = SkillMotion(*world.ee_pose(), ENTRY, entry)
    step = 0
    while not now.done:
        sid = now.active
        start = machine.start_scene
        active = hook(sid, now.skill_step, skills[sid]) if hook else skills[sid]
        target_pos, target_quat = motion.step(world.ee_pose()[0], active)
        world.step(target_pos, target_quat, GRIPPER_CLOSED_M)
        step += 1
        scene = world.scene_state()
        if path is not None:
            path.append(world.ee_pose()[0])
        now = machine.feed(step, scene)
        if now.ended is not None:
            r = now.ended
            runs.append(SkillRun(r.skill, r.success, r.steps, start, scene, np.array(path) if path else None,
                                 motion.entry_steps))
            path = [world.ee_pose()[0]] if record_path else None
            motion = SkillMotion(*world.ee_pose(), ENTRY, entry)  # the next skill starts here
    return runs


def run_skill(world: TabletopWorld, skill: Skill, max_steps: int = SKILL_STEP_LIMIT,
              hook: StepHook | None = None, record_path: bool = False, entry: str = "auto") -> SkillRun:
    """Run ``skill`` from the world's current state until its detector fires or ``max_steps``."""
    sid = skill.skill_id
    (run,) = _drive(world, TaskMachine([sid], is_success, max_steps), {sid: skill}, hook, record_path, entry)
    return run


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
             region: StartRegion = SSP_REGION, hook: StepHook | None = None, entry: str = "auto") -> TaskRun:
    """Run a task string (e.g. ``"ABCD"``): one seeded start, skills back to back."""
    ids = parse_task(task)
    missing = [s for s in ids if s not in skills]
    if missing:
        raise KeyError(f"task {task}: no skill loaded for {missing}")
    reset_for(world, ids, seed, region)
    machine = TaskMachine(ids, is_success, max_steps, stop_on_failure)
    return TaskRun(task, seed, _drive(world, machine, skills, hook, entry=entry))


def skill_success_rate(world: TabletopWorld, skill: Skill, seeds, max_steps: int = SKILL_STEP_LIMIT,
                       region: StartRegion = SSP_REGION, hook: StepHook | None = None,
                       entry: str = "auto") -> list[SkillRun]:
    """Run one skill from each seeded SSP start (scene in its precondition)."""
    sid = canonical_skill_id(skill.skill_id)
    runs = []
    for seed in seeds:
        reset_for(world, [sid], seed, region)
        runs.append(run_skill(world, skill, max_steps, hook, entry=entry))
    return runs
