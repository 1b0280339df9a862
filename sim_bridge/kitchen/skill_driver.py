"""The executor's rule for one kitchen skill at a time, in process: entry move, GMR, gripper, safety.

``SkillDriver`` turns a (possibly refined) skill into one control step of the kitchen world as the
graph's executor does (``skillgraph.executor_machine``): a skill that starts outside its basin
makes the scene's entry move first with the gripper open; then GMR on the hand's position and,
with a gripper channel, the modelled opening (from its start at the skill's start); every target
through the scene's safety filter. The in-process task runs (``sim_bridge.kitchen.rollout``) and
the refinement env (``sim_bridge.kitchen.refine_env``) both step through it.
"""

from __future__ import annotations

from sim_bridge.kitchen.scene import FLAG_NAMES, KITCHEN, KitchenScene
from sim_bridge.kitchen.world import KitchenWorld
from skillgraph.safety import LIMIT_COUNTERS, SafetyFilter
from skillgraph.skills.entry import SkillMotion
from skillgraph.skills.skill import Skill

__all__ = ["SkillDriver", "scene_of"]


class SkillDriver:
    """One skill's control steps on ``world`` (see module docstring); ``counters`` count the
    safety filter's acts over every skill this driver ran."""

    def __init__(self, world: KitchenWorld, entry: str = "auto") -> None:
        self.world = world
        self.counters = dict.fromkeys(LIMIT_COUNTERS, 0)
        self._safety = SafetyFilter(KITCHEN.safety, self.counters)
        self._entry = entry
        self._motion: SkillMotion | None = None
        self._opening: float | None = None

    def start(self, skill: Skill) -> None:
        """A skill starts from where the hand is now: its entry move (if it needs one), its gripper."""
        self._motion = SkillMotion(*self.world.ee_pose(), KITCHEN.entry, self._entry)
        self._opening = skill.gripper.start_m if skill.gripper is not None else None

    def step(self, skill: Skill) -> None:
        """One control step of ``skill`` (the started one, or a refinement of it)."""
        if self._motion is None:
            raise RuntimeError("SkillDriver.step before start(): no skill started")
        pos, _ = self.world.ee_pose()
        if self._motion.entering:  # as the executor: the entry move, the gripper open
            target, quat = self._motion.step(pos, skill)
            grip = skill.gripper.start_m if skill.gripper is not None else None
        else:
            target, quat, grip = skill.act(pos, self._opening)
            if grip is not None and skill.gripper is not None and self._opening is not None:
                self._opening = skill.gripper.track(self._opening, grip)
        target = self._safety.filter(pos, target, self.world.sim_time_ns)
        self.world.step(target, quat, grip if grip is not None else self.world.gripper_opening_m())

    def safety_acts(self) -> dict[str, int]:
        return {k: v for k, v in self.counters.items() if v}


def scene_of(world: KitchenWorld) -> KitchenScene:
    """The world's scene as the sequencer judges it: the object joints and the env's flags now."""
    return KitchenScene(world.object_joints(),
                        frozenset(f for f, on in zip(FLAG_NAMES, world.flags(), strict=True) if on))
