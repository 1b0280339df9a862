"""Episodes stepped in several envs at once, and as the trajectories a bag would give."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass
class Lockstep:
    """One env's side of ``lockstep``: every observation (the reset's first), every step's rewards, the last info."""

    observations: list[np.ndarray] = field(default_factory=list)
    rewards: list[np.ndarray] = field(default_factory=list)
    returned: list[float] = field(default_factory=list)
    info: dict[str, Any] = field(default_factory=dict)


def lockstep(envs: list[Any], act: Any, seed: int, steps: int) -> tuple[list[int], list[Lockstep]]:
    """Reset every env with ``seed`` and step them all with the action ``act`` picks from the
    first env's observation; (the actions, one ``Lockstep`` per env)."""
    sides = [Lockstep() for _ in envs]
    for env, side in zip(envs, sides, strict=True):
        obs, side.info = env.reset(seed=seed)
        side.observations.append(obs)
    actions = []
    for _ in range(steps):
        a = act(sides[0].observations[-1])
        actions.append(a)
        for env, side in zip(envs, sides, strict=True):
            obs, r, _, _, side.info = env.step(a)
            side.observations.append(obs)
            side.rewards.append(side.info["rewards"])
            side.returned.append(r)
    return actions, sides


def as_trajectory(side: Lockstep, actions: list[int]) -> Any:
    """``side``'s episode as ``skillgraph.sacq.bag`` reads one from a bag (every action the expert's)."""
    from skillgraph.sacq.bag import Trajectory

    n = len(actions)
    return Trajectory(0, np.array(side.observations), np.array(actions), np.full(n, 0.9), np.zeros(n, np.int64),
                      np.array(side.rewards), np.zeros(n, bool), np.eye(1, n, n - 1, dtype=bool)[0])
