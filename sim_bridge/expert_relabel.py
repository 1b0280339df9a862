"""The scripted expert's actions on the states a learner visits (DAgger's data).

A clone trained on the expert's own trajectories drifts off them: one wrong step leaves a
state the expert never recorded. The scripted experts are functions of the observation
alone, so they can label any state the clone reaches; cloning on those labels too (Ross et
al., 2011) measures whether the clone's failures are distribution shift or capacity.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass
class Visits:
    """What one round of learner roll-outs saw: the states, the expert's action in each, and
    how the learner did (placed or stacked at the end, per episode)."""

    obs: list[np.ndarray] = field(default_factory=list)
    expert_actions: list[int] = field(default_factory=list)
    agreed: int = 0
    successes: int = 0
    episodes: int = 0

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        return np.asarray(self.obs, dtype=np.float32), np.asarray(self.expert_actions, dtype=np.int64)


def relabel_visits(env: Any, learner: Callable[[np.ndarray], int], expert: Callable[[np.ndarray], int],
                   seeds: Sequence[int]) -> Visits:
    """Run ``learner`` for one episode per reset seed; label every state it visits with
    ``expert``'s action. The learner's action is the one executed."""
    out = Visits()
    for seed in seeds:
        obs, info = env.reset(seed=int(seed))
        done = False
        while not done:
            label = int(expert(obs))
            action = int(learner(obs))
            out.obs.append(np.asarray(obs, dtype=np.float32))
            out.expert_actions.append(label)
            out.agreed += action == label
            obs, _, terminated, truncated, info = env.step(action)
            done = terminated or truncated
        out.successes += bool(info["success"])
        out.episodes += 1
    return out
