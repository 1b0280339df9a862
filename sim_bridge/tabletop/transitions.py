"""Transition starts: where a task leaves the world for its next skill.

In a task every skill but the first starts wherever the previous skill stopped the robot
and the scene. A *transition* (X, Y) is skill Y started right after skill X. Its start is
made from one seed, always the same way:

1. the seeded SSP start of the pair (``skill_rollout.reset_for(world, [X, Y], seed)``:
   EE in the SSP box, the scene in X's precondition, Y's joint in Y's precondition unless
   X already decided it, every other articulation random, as in the tasks);
2. X run to its end by a *prefix runner* (the raw GMM skill, or the scripted expert);
3. the start counts only if X succeeded and Y's precondition holds in the scene X left
   (:func:`sim_bridge.tabletop.skills.precondition_holds`). Otherwise it is *infeasible*
   for that seed: a start no skill can be asked to handle, reported apart, never a
   failure of Y.

Every ordered pair of two different skills is a candidate (:data:`TRANSITION_PAIRS`);
a skill never follows itself (its effect is already done). Used by the transition matrix
(``skillgraph-eval --transitions``), the demonstrations recorded from transition starts
and the SAC-N-GMM chained starts (``refine_env``), so all three mean the same start.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

from sim_bridge.tabletop.skill_rollout import SkillRun, reset_for, run_skill
from sim_bridge.tabletop.skills import SKILL_STEP_LIMIT, SSP_REGION, StartRegion, precondition_holds
from sim_bridge.tabletop.world import SceneState, TabletopWorld
from skillgraph.skill_ids import SKILL_IDS, canonical_skill_id
from skillgraph.skills.skill import Skill

# Every ordered pair (X, Y) of two different skills, in SKILL_IDS order.
TRANSITION_PAIRS: tuple[tuple[str, str], ...] = tuple((x, y) for x in SKILL_IDS for y in SKILL_IDS if x != y)

# prefix(world, skill id, max control steps) -> SkillRun: runs one skill from the world's state.
PrefixRunner = Callable[[TabletopWorld, str, int], SkillRun]


def raw_prefix(skills: Mapping[str, Skill]) -> PrefixRunner:
    """The prefix runner tasks imply: skill X, unrefined, from the world's current state."""

    def run(world: TabletopWorld, sid: str, max_steps: int) -> SkillRun:
        return run_skill(world, skills[sid], max_steps)

    return run


@dataclass(frozen=True)
class TransitionStart:
    """The world after the prefix skill X, ready (or not) for Y."""

    prev: str  # X
    skill: str  # Y
    seed: int
    feasible: bool  # X succeeded and Y's precondition holds where X left the scene
    prefix: SkillRun  # X's run (success, steps, start and final scene)

    @property
    def scene(self) -> SceneState:
        """The scene Y starts from (where X left it)."""
        return self.prefix.final_scene

    @property
    def why_infeasible(self) -> str:
        if self.feasible:
            return ""
        if not self.prefix.success:
            return f"{self.prev} failed after {self.prefix.steps} steps"
        return f"{self.skill}'s precondition does not hold after {self.prev}"


def transition_start(world: TabletopWorld, prev: str, skill: str, seed: int, prefix: PrefixRunner,
                     region: StartRegion = SSP_REGION, max_steps: int = SKILL_STEP_LIMIT) -> TransitionStart:
    """Build the start of transition (``prev``, ``skill``) for ``seed`` (module docstring):
    the world is left where ``prev`` ended, whether or not the start is feasible."""
    x, y = canonical_skill_id(prev), canonical_skill_id(skill)
    if x == y:
        raise ValueError(f"a skill does not follow itself: ({x}, {y}) is not a transition")
    reset_for(world, [x, y], seed, region)
    run = prefix(world, x, max_steps)
    feasible = bool(run.success and precondition_holds(y, run.final_scene))
    return TransitionStart(x, y, int(seed), feasible, run)
