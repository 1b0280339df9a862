"""Refiner policies: what turns an observation into a parameter delta for the active skill.

The ``skill_refiner`` node calls ``act`` once per macro-step. Policies here:

* ``ZeroPolicy`` — always the zero delta: the raw skills (N-GMM) through the full plumbing;
* ``ConstantPolicy`` — a fixed delta per skill read from a JSON file, e.g.
  ``{"format": "skillgraph-refiner-constant", "version": 1, "deltas": {"A": [0.0, ...]}}``
  (useful to test refinement end to end, and to replay a hand-tuned correction).

The learned SAC-N-GMM policy implements the same interface (its checkpoint loader comes
with the SAC issue). ``safe_delta`` is what the node publishes: NaN/inf falls back to
zero with a warning, anything out of bounds is clipped — a refiner never publishes a
delta the executor would have to reject.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np
import numpy.typing as npt

from skillgraph.errors import SkillgraphError
from skillgraph.jsonfile import read_json
from skillgraph.skill_ids import canonical_skill_id
from skillgraph.skills.refinement import RefinementSpace
from skillgraph.skills.skill import Skill

log = logging.getLogger(__name__)


class PolicyFileError(SkillgraphError, ValueError):
    """A refiner policy file that cannot be used; names the file and what is wrong."""


@dataclass(frozen=True)
class RefinerObservation:
    skill_id: str
    step: int  # control steps the skill has run
    ee_position: np.ndarray  # (3,)
    ee_quat_xyzw: np.ndarray  # (4,)
    gripper_image: np.ndarray | None  # (64, 64, 3) uint8


class RefinerPolicy(Protocol):
    name: str
    needs_image: bool  # True: act() raises without obs.gripper_image

    def act(self, obs: RefinerObservation) -> np.ndarray:
        """A flat delta (K * 10,) for ``obs.skill_id``."""


class ZeroPolicy:
    name = "zero"
    needs_image = False

    def __init__(self, skills: Mapping[str, Skill]) -> None:
        self._sizes = {sid: RefinementSpace(s).size for sid, s in skills.items()}

    def act(self, obs: RefinerObservation) -> np.ndarray:
        return np.zeros(self._sizes[obs.skill_id])


class ConstantPolicy:
    name = "constant"
    needs_image = False

    def __init__(self, path: Path, skills: Mapping[str, Skill]) -> None:
        doc = read_json(path, "refiner policy", PolicyFileError)
        if not isinstance(doc, dict) or doc.get("format") != "skillgraph-refiner-constant":
            raise PolicyFileError(f"refiner policy {path}: field 'format' must be 'skillgraph-refiner-constant'")
        deltas = doc.get("deltas")
        if not isinstance(deltas, dict):
            raise PolicyFileError(f"refiner policy {path}: field 'deltas' must map skill ids to lists")
        self._deltas: dict[str, np.ndarray] = {}
        for key, values in deltas.items():
            try:
                sid = canonical_skill_id(key)
            except SkillgraphError as exc:
                raise PolicyFileError(f"refiner policy {path}: deltas: {exc}") from exc
            arr = np.asarray(values, dtype=float)
            size = RefinementSpace(skills[sid]).size
            if arr.shape != (size,):
                raise PolicyFileError(f"refiner policy {path}: deltas[{key!r}] has {arr.size} values, "
                                      f"skill needs {size}")
            self._deltas[sid] = arr
        self._zero = ZeroPolicy(skills)

    def act(self, obs: RefinerObservation) -> np.ndarray:
        d = self._deltas.get(obs.skill_id)
        return d.copy() if d is not None else self._zero.act(obs)


class SACPolicy:
    """A trained SAC-N-GMM agent (``skillgraph-train`` output folder) as a refiner policy."""

    name = "sac-n-gmm"
    needs_image = True  # the agent's encoder reads the gripper image of every decision

    def __init__(self, folder: Path, skills: Mapping[str, Skill]) -> None:
        from skillgraph.sacngmm.agent import SACNGMMAgent, conditioning_vectors
        from skillgraph.sacngmm.macro_step import action_dim

        self._cond = conditioning_vectors(skills)
        self._spaces = {sid: RefinementSpace(s) for sid, s in skills.items()}
        act_dim = action_dim(self._spaces)
        cond_dim = next(iter(self._cond.values())).size
        self.agent = SACNGMMAgent.load(folder, act_dim=act_dim)
        if self.agent.cfg.conditioning == "params" and self.agent.cond_dim != cond_dim:
            raise PolicyFileError(f"refiner policy {folder}: trained with {self.agent.cond_dim} conditioning values, "
                                  f"these skills give {cond_dim}")

    def act(self, obs: RefinerObservation) -> np.ndarray:
        from skillgraph.sacngmm.agent import observation
        from skillgraph.sacngmm.macro_step import skill_action

        if obs.gripper_image is None:
            raise PolicyFileError("the SAC-N-GMM policy needs the gripper image (use_image:=true)")
        o = observation(obs.skill_id, obs.ee_position, obs.ee_quat_xyzw, obs.gripper_image, self._cond)
        space = self._spaces[obs.skill_id]
        return space.from_action(skill_action(space, self.agent.act(o, deterministic=True)))


class PerSkillSACPolicy:
    """N-SAC-GMM: one trained agent per skill (``skillgraph-train n-sac-gmm`` output: a folder
    with a ``skillgraph-train`` output folder per skill, named by the skill's file slug, each
    holding its ``agent/``)."""

    name = "n-sac-gmm"
    needs_image = True

    def __init__(self, folder: Path, skills: Mapping[str, Skill]) -> None:
        from skillgraph.skill_ids import skill_info

        self._policies: dict[str, SACPolicy] = {}
        for sid in skills:
            sub = Path(folder) / skill_info(sid).slug / "agent"
            if not (sub / "agent.json").is_file():
                raise PolicyFileError(f"refiner policy {folder}: no agent for skill {sid} (expected {sub}/agent.json)")
            self._policies[sid] = SACPolicy(sub, skills)

    def act(self, obs: RefinerObservation) -> np.ndarray:
        return self._policies[obs.skill_id].act(obs)


def load_policy(spec: str, skills: Mapping[str, Skill]) -> RefinerPolicy:
    """``"zero"``, a constant-delta ``.json`` policy file, a ``skillgraph-train`` agent folder,
    or a folder of per-skill agents (N-SAC-GMM)."""
    if spec == "zero":
        return ZeroPolicy(skills)
    path = Path(spec)
    if path.is_dir() and (path / "agent.json").is_file():
        return SACPolicy(path, skills)
    if path.is_dir() and (path / "A" / "agent" / "agent.json").is_file():
        return PerSkillSACPolicy(path, skills)
    if not path.is_file():
        raise PolicyFileError(f"refiner policy {spec!r}: not 'zero', not a policy file, not an agent folder")
    if path.suffix == ".json":
        return ConstantPolicy(path, skills)
    raise PolicyFileError(f"refiner policy {path}: unknown format (expected 'zero', a .json file or an agent folder)")


def safe_delta(space: RefinementSpace, delta: npt.ArrayLike) -> tuple[np.ndarray, str | None]:
    """A delta the executor will accept, and a warning when it had to be repaired."""
    d = np.asarray(delta, dtype=float).ravel()
    if d.shape != (space.size,):
        return space.zero(), f"policy returned {d.size} values for a {space.size}-value delta: zero delta sent"
    if not np.all(np.isfinite(d)):
        return space.zero(), "policy returned NaN/inf: zero delta sent"
    clipped, was_clipped = space.check(d, clip=True)
    return clipped.ravel(), ("policy delta out of bounds: clipped" if was_clipped else None)
