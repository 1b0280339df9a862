"""Transition trials: skill Y run from where skill X, unrefined, left the world -- by the
policy under test and, on the very same start, by the scripted expert (the ceiling).

One trial for (X, Y) and a seed (``run_transition_trial``):

1. the start is built by ``transitions.transition_start`` with the raw GMM skill X as the
   prefix (as a task runs it); an infeasible start (X failed, or Y's precondition does not
   hold where X left the scene) is recorded with its reason and Y is not run -- it is
   never a failure of Y;
2. Y runs from there: the raw GMM skill, or the GMM refined through a ``RefinerHook``;
3. the start is rebuilt from the same seed (everything is deterministic from it) and the
   scripted expert for Y runs from there (``run_expert``: the demonstrations' expert loop,
   the same success detector). The expert is judged on the policy's step budget; it may run
   on to ``expert_max_steps`` so a record also tells a slow expert from a stuck one.

``summarize_pairs`` turns trial records into the per-pair counts of ``transitions.json``.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable, Mapping
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from sim_bridge.tabletop.expert_rollout import EXPERT_RNG_STREAM, MAX_EXPERT_STEPS, run_expert_from_current
from sim_bridge.tabletop.skill_rollout import SkillRun, StepHook, run_skill
from sim_bridge.tabletop.skills import SKILL_STEP_LIMIT, SSP_REGION, StartRegion
from sim_bridge.tabletop.transitions import PrefixRunner, raw_prefix, transition_start
from sim_bridge.tabletop.world import TabletopWorld
from skillgraph.errors import UnknownSkillError
from skillgraph.skill_ids import canonical_skill_id
from skillgraph.skills.skill import Skill

# The policy's and the expert's starts count as the same when the EE pose and the scene's
# joints agree this closely (m, rad, quaternion units). Not exactly: a reset does not clear
# PyBullet's contact cache, so the prefix X can end a few micrometres apart depending on what
# the world ran before (measured: 3 of 387 n-gmm starts, 2.8e-6 m and 7e-5 rad).
SAME_START_TOL = 1e-4


def run_expert(world: TabletopWorld, skill: str, seed: int, max_steps: int = MAX_EXPERT_STEPS) -> SkillRun:
    """Run the scripted expert for ``skill`` from the world's current state (EE pose and scene,
    wherever they are) until the skill's detector fires or ``max_steps`` control steps pass.
    The expert's noise is drawn from stream ``EXPERT_RNG_STREAM`` of ``seed``, as in
    ``expert_rollout.transition_episode``."""
    rng = np.random.default_rng([int(seed), EXPERT_RNG_STREAM])
    run = run_expert_from_current(world, skill, rng, seed, max_steps=max_steps, keep_frames=False)
    return run.as_skill_run()


@dataclass(frozen=True)
class TransitionTrial:
    """One trial of transition (prev, skill); the run fields are None when infeasible."""

    prev: str  # X, the prefix skill (raw GMM)
    skill: str  # Y
    seed: int
    feasible: bool
    why_infeasible: str  # "" when feasible
    prefix_steps: int
    policy_success: bool | None = None
    policy_steps: int | None = None
    policy_entry_steps: int | None = None  # of policy_steps, the entry move's (0: none made)
    expert_success: bool | None = None  # within the policy's step budget (max_steps)
    expert_steps: int | None = None
    expert_success_extended: bool | None = None  # within expert_max_steps
    same_start: bool | None = None  # the expert's start equalled the policy's within SAME_START_TOL
    start_diff: float | None = None  # the largest difference of EE pose and scene joints between them

    def to_dict(self) -> dict:
        return asdict(self)


def _start_vector(world: TabletopWorld) -> np.ndarray:
    """EE position (m), quaternion (x, y, z, w), scene joints (m / rad) and lights: a start's state."""
    pos, quat = world.ee_pose()
    scene = world.scene_state()
    return np.concatenate([pos, quat, scene.joint_positions(), scene.lights()]).astype(float)


def run_transition_trial(world: TabletopWorld, skills: Mapping[str, Skill], prev: str, skill: str, seed: int,
                         hook: StepHook | None = None, max_steps: int = SKILL_STEP_LIMIT,
                         region: StartRegion = SSP_REGION, expert_max_steps: int = MAX_EXPERT_STEPS,
                         prefix: PrefixRunner | None = None, entry: str = "auto") -> TransitionTrial:
    """One transition trial (module docstring). ``hook`` refines Y (None: the raw GMM);
    ``prefix`` replaces the raw-GMM prefix runner (tests force infeasible starts with it);
    ``entry`` is Y's entry-move mode (``skillgraph.skills.entry``; the expert transits its own way)."""
    prefix = prefix or raw_prefix(skills)
    start = transition_start(world, prev, skill, seed, prefix, region, max_steps)
    base: dict[str, Any] = dict(prev=start.prev, skill=start.skill, seed=start.seed, feasible=start.feasible,
                                why_infeasible=start.why_infeasible, prefix_steps=start.prefix.steps)
    if not start.feasible:
        return TransitionTrial(**base)
    policy_start = _start_vector(world)
    policy = run_skill(world, skills[start.skill], max_steps, hook, entry=entry)

    again = transition_start(world, prev, skill, seed, prefix, region, max_steps)
    diff = float(np.max(np.abs(_start_vector(world) - policy_start)))
    expert = run_expert(world, start.skill, seed, max(expert_max_steps, max_steps))
    return TransitionTrial(**base, policy_success=policy.success, policy_steps=policy.steps,
                           policy_entry_steps=policy.entry_steps,
                           expert_success=bool(expert.success and expert.steps <= max_steps),
                           expert_steps=expert.steps, expert_success_extended=expert.success,
                           same_start=bool(again.feasible and diff <= SAME_START_TOL), start_diff=diff)


def pair_key(prev: str, skill: str) -> str:
    """The name of a transition in results and on the command line: ``"A>D"``, ``"A'>B"``."""
    return f"{canonical_skill_id(prev)}>{canonical_skill_id(skill)}"


def parse_pair(text: str) -> tuple[str, str]:
    """``"A>D"`` (any skill spellings around one ``>``) -> ``("A", "D")``; ValueError otherwise."""
    parts = text.split(">")
    if len(parts) != 2:
        raise ValueError(f"transition {text!r}: expected two skills joined by '>', e.g. \"A>D\"")
    try:
        x, y = (canonical_skill_id(p) for p in parts)
    except UnknownSkillError as exc:
        raise ValueError(f"transition {text!r}: {exc.args[0]}") from exc
    if x == y:
        raise ValueError(f"transition {text!r}: a skill does not follow itself")
    return x, y


def _rate(successes: int, feasible: int) -> float | None:
    return successes / feasible if feasible else None


def summarize_pairs(trials: Iterable[dict]) -> dict[str, dict]:
    """Per pair (``pair_key``, in first-seen order): trials, feasible, the policy's and the
    expert's successes over the feasible starts and their rates (None with no feasible start),
    and the infeasible starts counted by reason. Input: ``TransitionTrial.to_dict()`` records."""
    grouped: dict[str, list[dict]] = {}
    for t in trials:
        grouped.setdefault(pair_key(t["prev"], t["skill"]), []).append(t)
    out = {}
    for key, ts in grouped.items():
        ok = [t for t in ts if t["feasible"]]
        policy = sum(bool(t["policy_success"]) for t in ok)
        expert = sum(bool(t["expert_success"]) for t in ok)
        extended = sum(bool(t["expert_success_extended"]) for t in ok)
        wins = [t["policy_steps"] for t in ok if t["policy_success"]]
        out[key] = {
            "prev": ts[0]["prev"], "skill": ts[0]["skill"], "trials": len(ts), "feasible": len(ok),
            "policy_successes": policy, "policy_rate": _rate(policy, len(ok)),
            "expert_successes": expert, "expert_rate": _rate(expert, len(ok)),
            "expert_successes_extended": extended, "expert_rate_extended": _rate(extended, len(ok)),
            "policy_mean_steps_when_successful": float(np.mean(wins)) if wins else None,
            "mean_prefix_steps": float(np.mean([t["prefix_steps"] for t in ts])),
            "start_mismatches": sum(t["same_start"] is False for t in ok),
            "max_start_diff": max((t.get("start_diff") or 0.0 for t in ok), default=None),
            "infeasible": dict(Counter(t["why_infeasible"] for t in ts if not t["feasible"])),
        }
    return out
