"""In-process kitchen episodes: a scripted expert on one subtask, or skills on a task, judged as the sequencer does.

A skill succeeds at the first step the env's completion test of its subtask holds (the task
machine's rule); the episode also reports every subtask the env counted on the way, which is
how an expert that knocks another object is caught.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numpy as np

from sim_bridge.kitchen.experts import expert_for
from sim_bridge.kitchen.scene import KITCHEN, SKILL_STEP_LIMIT, env_task
from sim_bridge.kitchen.skill_driver import SkillDriver, scene_of
from sim_bridge.kitchen.world import KitchenWorld
from skillgraph.sacngmm.macro_step import MacroStepRefiner
from skillgraph.sacngmm.policies import RefinerObservation, RefinerPolicy
from skillgraph.skills.refinement import MACRO_STEP
from skillgraph.skills.skill import Skill
from skillgraph.task_machine import SkillResult, TaskMachine

__all__ = ["ExpertEpisode", "Frame", "TaskRun", "expert_episode", "refiner_hook", "run_task"]


@dataclass(frozen=True)
class Frame:
    """One control step as a demonstration records it (base frame)."""

    ee_position: np.ndarray
    ee_quat_xyzw: np.ndarray
    target_position: np.ndarray
    target_quat_xyzw: np.ndarray
    gripper_command_m: float
    gripper_opening_m: float


@dataclass
class ExpertEpisode:
    skill: str
    seed: int
    success: bool
    steps: int  # control steps until success (or the budget)
    env_completed: list[str]  # every subtask the env counted during the episode, in order
    frames: list[Frame] = field(default_factory=list)

    @property
    def side_effects(self) -> list[str]:
        return [t for t in self.env_completed if t != env_task(self.skill)]


def expert_episode(world: KitchenWorld, skill: str, seed: int, max_steps: int = SKILL_STEP_LIMIT,
                   record: bool = False, on_step: Callable[[KitchenWorld], None] | None = None) -> ExpertEpisode:
    """Reset to ``seed`` (a randomised arm start) and run the expert until the env counts its subtask."""
    world.reset(seed)
    expert = expert_for(skill, world)
    frames: list[Frame] = []
    task = env_task(skill)
    for step in range(1, max_steps + 1):
        pos, quat = world.ee_pose()
        cmd = expert.command(world)
        if record:
            frames.append(Frame(pos, quat, cmd[0], cmd[1], cmd[2], world.gripper_opening_m()))
        world.step(*cmd)
        if on_step is not None:
            on_step(world)
        if task in world.completed:
            return ExpertEpisode(skill, seed, True, step, list(world.ever_completed), frames)
    return ExpertEpisode(skill, seed, False, max_steps, list(world.ever_completed), frames)


@dataclass
class TaskRun:
    """A kitchen task in process: the sequencer's count (in order) and the env's (any order)."""

    task: list[str]
    seed: int
    results: list[SkillResult]
    completed: int  # skills completed in order before the first failure (the paper's metric)
    env_completed: list[str]  # subtasks of the task the env counted complete, in any order
    safety: dict[str, int] = field(default_factory=dict)  # the executor's safety filter's acts

    def as_dict(self) -> dict:
        return {"task": self.task, "seed": self.seed, "completed": self.completed,
                "env_completed": len(self.env_completed), "env_completed_tasks": self.env_completed,
                "safety": self.safety,
                "skills": [{"skill": r.skill, "success": r.success, "steps": r.steps} for r in self.results]}


def run_task(world: KitchenWorld, skills: dict[str, Skill], task: list[str], seed: int,
             max_steps: int = SKILL_STEP_LIMIT, refine: Callable[[str, int, KitchenWorld], Skill] | None = None,
             stop_on_failure: bool = True) -> TaskRun:
    """Run ``task`` from the seed's reset with the skills as the executor runs them
    (``sim_bridge.kitchen.skill_driver``), judged by the task machine on the env's flags.
    ``refine(skill, step, world)``, when given, is asked for the skill to run at each of its
    macro-steps (a refiner's choice)."""
    world.reset(seed)
    machine = TaskMachine(task, KITCHEN.is_success, max_steps, stop_on_failure)
    driver = SkillDriver(world)
    now = machine.feed(0, scene_of(world))
    current = None
    step = 0
    while not now.done:
        if now.started or current is None:
            current = skills[now.active]
            driver.start(current)
        if refine is not None and now.skill_step % MACRO_STEP == 0:
            current = refine(now.active, now.skill_step, world)
        driver.step(current)
        step += 1
        now = machine.feed(step, scene_of(world))
    in_task = [t for t in world.ever_completed if t in {env_task(s) for s in task}]
    return TaskRun(list(task), seed, list(machine.results), machine.completed, in_task, driver.safety_acts())


def refiner_hook(policy: RefinerPolicy, skills: Mapping[str, Skill]) -> Callable[[str, int, KitchenWorld], Skill]:
    """``run_task``'s ``refine``: at each decision the policy sees the hand's pose and camera image
    and its delta is applied to the skill's original parameters (``skillgraph.sacngmm.macro_step``,
    the graph's routine); ``.refiner.warnings`` counts the answers it had to repair."""
    refiner = MacroStepRefiner(policy, skills=skills)

    def refine(skill_id: str, step: int, world: KitchenWorld) -> Skill:
        pos, quat = world.ee_pose()
        decision = refiner.decide(RefinerObservation(skill_id, step, pos, quat, world.gripper_image()))
        return refiner.apply(skill_id, decision.delta)

    refine.refiner = refiner  # type: ignore[attr-defined]
    return refine
