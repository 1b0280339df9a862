"""A skill: a Riemannian GMM on R^3 x R^3 x S^3 executed as a dynamical system by GMR.

Model (SAC-N-GMM, Phase I): the joint density of (current position, next position
target, next orientation) with positions goal-centred (relative to the skill's goal,
the mean end position of its demonstrations). At execution, GMR conditioned on the
current EE position gives the next pose target:

    x = p_ee - goal;   (dx_next, q_next) = GMR(x);   target = (goal + dx_next, q_next)

The "next position" is the pose target the expert commanded at that step (recorded
in the demonstration bags on /skill/pose_target), so the learned system commands what
the controller needs; the orientation output is absolute (not goal-centred).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from skillgraph.skill_ids import canonical_skill_id
from skillgraph.skills.gmm import ManifoldGMM
from skillgraph.skills.gmr import GMRModel

N_IN = 3  # GMR input: goal-centred current position
MANIFOLD = "R3 x R3 x S3"  # (current position, next position target, next orientation)


@dataclass
class Skill:
    """A GMM skill; ``step`` maps the current EE position to the next pose target."""

    skill_id: str
    gmm: ManifoldGMM
    goal: np.ndarray  # (3,) m, base frame
    metadata: dict[str, Any] = field(default_factory=dict)
    _gmr: GMRModel | None = field(default=None, init=False, repr=False)

    def __post_init__(self) -> None:
        self.skill_id = canonical_skill_id(self.skill_id)
        self.goal = np.asarray(self.goal, dtype=float)
        if self.gmm.dim_e != 2 * N_IN:
            raise ValueError(f"a skill's mixture has 6 Euclidean dimensions, got {self.gmm.dim_e}")

    @property
    def n_components(self) -> int:
        return self.gmm.n_components

    @property
    def gmr(self) -> GMRModel:
        if self._gmr is None:
            self._gmr = GMRModel.from_gmm(self.gmm, n_in=N_IN)
        return self._gmr

    def with_gmm(self, gmm: ManifoldGMM) -> Skill:
        """A copy with other mixture parameters (the refinement rule builds these)."""
        return Skill(self.skill_id, gmm, self.goal.copy(), dict(self.metadata))

    def step(self, position: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Next pose target (position (3,) m, quaternion (4,) xyzw) from the EE position (3,)."""
        out_e, q, _ = self.gmr.predict(np.asarray(position, dtype=float) - self.goal)
        return out_e + self.goal, q

    def step_batch(self, positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``step`` for many EE positions at once: (N, 3) -> (N, 3), (N, 4)."""
        out_e, q, _ = self.gmr.predict(np.asarray(positions, dtype=float) - self.goal)
        return out_e + self.goal, q

    def conditioning_vector(self) -> np.ndarray:
        """The skill's initial GMM parameters, flattened (what SAC-N-GMM conditions on)."""
        g = self.gmm
        return np.concatenate([g.priors, g.means_e.ravel(), g.means_q.ravel()])
