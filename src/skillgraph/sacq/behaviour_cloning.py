"""Behaviour cloning of one intention's policy head from recorded expert episodes.

The first rung of the SAC-Q diagnosis ladder: what the data, the observation and the
action interface allow. If a head trained by plain supervised learning on the expert's own
choices cannot do the task, no critic will teach it to; if it can, the failure is SAC-Q's.

The bags hold epsilon-soft experts: each action is the expert's with probability
1 - epsilon (+ epsilon / n its share of the uniform draw) and uniform otherwise, and the
recorded behaviour probability b(a|s) says which it was: the expert's action has
b > 1/2 for any epsilon <= 1/2, a uniform one b = epsilon / n. Only the expert's
actions are cloned (:func:`expert_steps`). Episodes, not steps, are split into training
and validation, so a validation state never has a near-twin in training.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import torch
import torch.nn.functional as F

from skillgraph.errors import SkillgraphError
from skillgraph.sacq.agent import SACQAgent
from skillgraph.sacq.bag import Trajectory
from skillgraph.sacq.trajectory_replay import EXPERT_PROBABILITY_MIN

__all__ = ["CloneResult", "clone_head", "confusions", "expert_steps", "split_episodes"]

@dataclass
class CloneResult:
    """Per-epoch cross-entropy and argmax accuracy on the training and validation steps."""

    train_loss: list[float] = field(default_factory=list)
    train_accuracy: list[float] = field(default_factory=list)
    val_accuracy: list[float] = field(default_factory=list)
    train_steps: int = 0
    val_steps: int = 0


def expert_steps(trajectories: Sequence[Trajectory]) -> tuple[np.ndarray, np.ndarray]:
    """(observations (N, obs_dim) float32, actions (N,) int64) of the steps whose action was the expert's."""
    obs, acts = [], []
    for t in trajectories:
        mine = t.behaviour_probs > EXPERT_PROBABILITY_MIN
        obs.append(t.obs[:-1][mine])
        acts.append(t.actions[mine])
    if not obs or sum(len(a) for a in acts) == 0:
        raise SkillgraphError("no expert steps: the episodes hold no action with b(a|s) > 0.5 (not an "
                              "epsilon-soft expert's recording?)")
    return np.concatenate(obs).astype(np.float32), np.concatenate(acts).astype(np.int64)


def split_episodes(trajectories: Sequence[Trajectory], val_fraction: float,
                   rng: np.random.Generator) -> tuple[list[Trajectory], list[Trajectory]]:
    """(training, validation) episodes, a ``val_fraction`` share of them held out at random."""
    if not 0.0 <= val_fraction < 1.0:
        raise SkillgraphError(f"validation fraction must be in [0, 1), got {val_fraction}")
    order = rng.permutation(len(trajectories))
    n_val = int(round(val_fraction * len(trajectories)))
    val = {int(i) for i in order[:n_val]}
    return ([t for i, t in enumerate(trajectories) if i not in val],
            [t for i, t in enumerate(trajectories) if i in val])


def _accuracy(agent: SACQAgent, head: int, obs: torch.Tensor, acts: torch.Tensor) -> float:
    with torch.no_grad():
        logits = agent.actor(agent.normalize(obs))[:, head]
        return float((logits.argmax(-1) == acts).float().mean()) if len(acts) else float("nan")


def confusions(agent: SACQAgent, head: int, steps: tuple[np.ndarray, np.ndarray],
               action_names: Sequence[str], top: int = 12) -> list[dict[str, object]]:
    """The clone's most frequent disagreements with the expert on ``steps``: which expert action
    it took for which (axis-order swaps are harmless, "up" for "down" is not), largest first."""
    with torch.no_grad():
        logits = agent.actor(agent.normalize(torch.as_tensor(steps[0])))[:, head]
    pred, acts = logits.argmax(-1).numpy(), steps[1]
    wrong = pred != acts
    pairs, counts = np.unique(np.stack([acts[wrong], pred[wrong]], 1), axis=0, return_counts=True)
    order = np.argsort(-counts, kind="stable")[:top]
    return [{"expert": action_names[int(pairs[i, 0])], "clone": action_names[int(pairs[i, 1])],
             "steps": int(counts[i]), "share_of_steps": round(float(counts[i]) / len(acts), 4)} for i in order]


def clone_head(agent: SACQAgent, head: int, train: tuple[np.ndarray, np.ndarray],
               val: tuple[np.ndarray, np.ndarray] | None, epochs: int, batch: int, lr: float,
               rng: np.random.Generator) -> CloneResult:
    """Fit ``agent``'s policy head ``head`` (and the shared torso) to the expert's actions by
    cross-entropy; the observation standardisation is fitted to the training observations."""
    if epochs < 1 or batch < 1 or lr <= 0:
        raise SkillgraphError(f"epochs and batch must be >= 1 and lr > 0, got {epochs}, {batch}, {lr}")
    obs, acts = torch.as_tensor(train[0]), torch.as_tensor(train[1])
    agent.fit_obs_normalizer(train[0])
    opt = torch.optim.Adam(agent.actor.parameters(), lr=lr)
    result = CloneResult(train_steps=len(acts), val_steps=0 if val is None else len(val[1]))
    val_t = None if val is None else (torch.as_tensor(val[0]), torch.as_tensor(val[1]))
    for _ in range(epochs):
        losses = []
        for idx in np.array_split(rng.permutation(len(acts)), max(1, len(acts) // batch)):
            logits = agent.actor(agent.normalize(obs[idx]))[:, head]
            loss = F.cross_entropy(logits, acts[idx])
            opt.zero_grad()
            loss.backward()  # type: ignore[no-untyped-call]  # unannotated in torch
            opt.step()
            losses.append(loss.item())
        result.train_loss.append(float(np.mean(losses)))
        result.train_accuracy.append(_accuracy(agent, head, obs, acts))
        if val_t is not None:
            result.val_accuracy.append(_accuracy(agent, head, *val_t))
    return result
