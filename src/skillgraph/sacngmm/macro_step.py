"""The macro-step refinement routine: when a refiner decides, what it decides, and what runs.

SAC-N-GMM refines the active skill once per macro-step: at steps 0, ``macro_step``,
2 * ``macro_step``, ... of the skill (control steps; the paper's 16) a policy looks at
the observation and answers a parameter delta, and the skill runs with that delta
applied to its *original* parameters until the next decision (non-cumulative,
``skillgraph.skills.refinement``). One ``MacroStepRefiner`` holds that routine for every
place that refines:

* the in-process evaluation's hook (``sim_bridge.tabletop.skill_rollout.RefinerHook``):
  ``is_decision`` -> ``decide`` -> ``apply``;
* the refinement env (``sim_bridge.tabletop.refine_env.RefineEnv``): its action is the
  decision, ``delta_from_action`` -> ``apply``;
* the graph: the ``skill_refiner`` node ``decide``s and publishes; the ``skill_executor``
  applies what arrives with the same rule (``skillgraph.skills.refinement``, which holds the
  schedule and the apply; this module adds the policy, the repair and the mask).

A policy that raises, or answers NaN/inf or the wrong length, gets the zero delta with a
warning (counted in ``warnings``); an out-of-bounds answer is clipped onto the bounds
(``skillgraph.sacngmm.policies.safe_delta``). An optional 0/1 field mask (ablations,
e.g. ``refinement.rotation_free_mask``) zeroes the fields the refiner may not change, on
both the policy and the action path.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from skillgraph.errors import DeltaError, UnknownSkillError
from skillgraph.sacngmm.policies import RefinerObservation, RefinerPolicy, safe_delta
from skillgraph.skills.refinement import MACRO_STEP, MacroStepError, RefinementSpace, check_macro_step, is_decision
from skillgraph.skills.skill import Skill

# MACRO_STEP and MacroStepError live with the apply rule (skillgraph.skills.refinement, which the
# executor uses without this learning module); re-exported here, where the refiners import them.
__all__ = ["MACRO_STEP", "MacroDecision", "MacroStepError", "MacroStepRefiner", "action_dim", "check_env_options",
           "checked_action", "padded_action", "skill_action"]


# One policy for skills of different K (the kitchen's: 8, 10 and 12 components): its action has the
# largest skill's size and a skill with fewer components reads the action's first entries (component
# order), the rest unused. Where every skill has one K (the tabletop) nothing is padded.
def action_dim(spaces: Mapping[str, RefinementSpace]) -> int:
    """The policy's action size over these skills' refinement spaces: the largest delta's."""
    if not spaces:
        raise MacroStepError("no skills: a refiner's action size needs at least one")
    return max(sp.size for sp in spaces.values())


def skill_action(space: RefinementSpace, action: np.ndarray) -> np.ndarray:
    """The part of a (padded) policy action that is this skill's: its first ``space.size`` entries."""
    a = np.asarray(action)
    if a.ndim != 1 or a.size < space.size:
        raise DeltaError(f"{space.original.skill_id}: action has shape {a.shape}, the skill needs at least "
                         f"({space.size},)")
    return a[: space.size]


def check_env_options(who: str, skills: Mapping[str, Skill], ids: tuple[str, ...], *, skill: str | None,
                      task: object, chain_prob: float, macro_step: int, max_skill_steps: int,
                      success_reward: float) -> None:
    """A refinement env's constructor arguments (ValueError, KeyError for a missing skill): one rule for every scene."""
    if not 0.0 <= chain_prob <= 1.0:
        raise ValueError(f"chain_prob must be in [0, 1], got {chain_prob!r}")
    if task is not None and (skill is not None or chain_prob > 0):
        raise ValueError("a task episode fixes its own skills and starts: no skill or chain_prob with task")
    missing = [s for s in ids if s not in skills]
    if missing:
        raise KeyError(f"{who} needs all {len(ids)} skills of its scene; missing {missing}")
    if macro_step < 1 or max_skill_steps < macro_step:
        raise ValueError(f"need 1 <= macro_step <= max_skill_steps, got {macro_step}, {max_skill_steps}")
    if not np.isfinite(success_reward):
        raise ValueError(f"success_reward must be finite, got {success_reward!r}")


def checked_action(action: object, shape: tuple[int, ...]) -> np.ndarray:
    """A refinement env's action as floats: ValueError when its shape is not ``shape`` or it holds NaN/inf."""
    a = np.asarray(action, dtype=float)
    if a.shape != shape:
        raise ValueError(f"action must have shape {shape}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError("action has NaN/inf")
    return a


def padded_action(space: RefinementSpace, delta: np.ndarray, dim: int) -> np.ndarray:
    """The policy action (``dim`` long, zero-padded) that gives this skill's ``delta``."""
    action = np.zeros(dim, np.float32)
    action[: space.size] = space.to_action(delta)
    return action


@dataclass(frozen=True)
class MacroDecision:
    skill_id: str
    delta: np.ndarray  # (K * 10,) within the bounds, mask applied
    warning: str | None  # why the policy's answer was repaired, if it was


class MacroStepRefiner:
    """The decision schedule, one ``RefinementSpace`` per skill, the guarded policy call,
    the field mask and the non-cumulative apply (see module docstring)."""

    def __init__(self, policy: RefinerPolicy | None = None, macro_step: int = MACRO_STEP,
                 mask: np.ndarray | None = None, skills: Mapping[str, Skill] | None = None) -> None:
        self.macro_step = check_macro_step(macro_step)
        self.policy = policy
        self.mask = None if mask is None else np.asarray(mask, dtype=float)
        if self.mask is not None and not np.isin(self.mask, (0.0, 1.0)).all():
            raise MacroStepError("macro-step refiner: the field mask must hold only 0 and 1")
        # Built once per skill: a decision must not rebuild it.
        self._spaces: dict[str, RefinementSpace] = {sid: RefinementSpace(s) for sid, s in (skills or {}).items()}
        self.action_dim = action_dim(self._spaces) if self._spaces else None
        self.warnings = 0  # policy answers repaired (zero delta or clipped)

    @property
    def spaces(self) -> Mapping[str, RefinementSpace]:
        return self._spaces

    def is_decision(self, skill_step: int) -> bool:
        """A decision falls at this control step of a skill (0, macro_step, 2 * macro_step, ...)."""
        return is_decision(skill_step, self.macro_step)

    def space(self, skill_id: str, skill: Skill | None = None) -> RefinementSpace:
        """The skill's refinement space; built from ``skill`` the first time one is given."""
        space = self._spaces.get(skill_id)
        if space is None:
            if skill is None:
                raise UnknownSkillError(f"macro-step refiner: no skill {skill_id!r} loaded "
                                        f"(loaded: {sorted(self._spaces)})")
            space = self._spaces[skill_id] = RefinementSpace(skill)
        return space

    def decide(self, obs: RefinerObservation, skill: Skill | None = None) -> MacroDecision:
        """Ask the policy for ``obs.skill_id``'s delta: repaired if need be, masked."""
        if self.policy is None:
            raise MacroStepError("macro-step refiner: decide() needs a policy")
        space = self.space(obs.skill_id, skill)  # before the policy: an unknown skill is not its fault
        warning: str | None
        try:
            raw = self.policy.act(obs)
        except Exception as exc:  # noqa: BLE001 - a failing policy must not end the run
            delta, warning = space.zero(), f"policy {self.policy.name} failed: {exc!r}: zero delta sent"
        else:
            delta, warning = safe_delta(space, raw)
        self.warnings += warning is not None
        return MacroDecision(obs.skill_id, self._masked(space, delta), warning)

    def delta_from_action(self, skill_id: str, action: np.ndarray) -> np.ndarray:
        """A policy action in [-1, 1]^action_dim as the skill's bounded, masked delta (the env's decision)."""
        space = self.space(skill_id)
        a = np.asarray(action)
        if self.action_dim is not None and a.shape != (self.action_dim,):
            raise DeltaError(f"{skill_id}: action has shape {a.shape}, expected ({self.action_dim},)")
        return self._masked(space, space.from_action(skill_action(space, a)))

    def apply(self, skill_id: str, delta: np.ndarray) -> Skill:
        """The skill's original parameters with ``delta`` applied; DeltaError when it is
        malformed or out of bounds."""
        return self.space(skill_id).apply(delta).skill

    def _masked(self, space: RefinementSpace, delta: np.ndarray) -> np.ndarray:
        if self.mask is None:
            return delta
        if self.mask.shape != (space.size,):
            raise DeltaError(f"{space.original.skill_id}: field mask has shape {self.mask.shape}, "
                             f"the delta ({space.size},)")
        masked: np.ndarray = delta * self.mask
        return masked
