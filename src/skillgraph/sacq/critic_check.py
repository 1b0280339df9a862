"""Does a SAC-Q critic know what its data shows? A check of a trained agent on recorded episodes.

For each intention, on the first ``first_steps`` steps of the first ``episodes`` recorded
episodes (an expert's bags, typically):

* ``q_taken``: the critic's value (min over the twins) of the recorded action;
* ``behaviour_return``: the recorded behaviour's own discounted return of that intention's
  rewards from the same steps, cut at the episode's end (so a lower bound of the behaviour's
  value). A learned head that cannot do what the behaviour did has a lower true value still,
  so ``q_taken`` far above it says the critic overestimates;
* ``q_agrees`` / ``pi_agrees``: how often the critic's argmax and the head's most likely
  action are the recorded action; chance is 1 / n_actions. For the heads the behaviour
  serves (an expert's lift of the part it goes for), near chance says the critic does not
  tell the expert's actions from the others.

Used on the gear assembly, where no head learned even to lift (README, "Learning the assembly").
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch

from skillgraph.sacq.agent import SACQAgent
from skillgraph.sacq.bag import Trajectory

__all__ = ["critic_check", "discounted_returns"]


def discounted_returns(rewards: np.ndarray, gamma: float) -> np.ndarray:
    """G_t = r_t + gamma G_{t+1} for every step of one episode (T, K) -> (T, K), G after the end = 0."""
    out = np.zeros_like(rewards, dtype=np.float64)
    acc = np.zeros(rewards.shape[1:], np.float64)
    for t in range(len(rewards) - 1, -1, -1):
        acc = rewards[t] + gamma * acc
        out[t] = acc
    return out


@torch.no_grad()
def critic_check(agent: SACQAgent, trajectories: Sequence[Trajectory], episodes: int = 20,
                 first_steps: int = 40) -> dict[str, Any]:
    """Per intention: mean ``q_taken``, mean ``behaviour_return``, ``q_agrees``, ``pi_agrees`` (see the module)."""
    cfg = agent.cfg
    k, a_ = len(cfg.intentions), cfg.n_actions
    used = [t for t in trajectories[:episodes] if len(t) > 0]
    if not used:
        raise ValueError("critic_check needs at least one recorded episode with steps")
    for t in used:
        if t.rewards.shape[1] != k:
            raise ValueError(f"episode {t.episode} of {t.bag or 'the episodes given'}: its rewards have "
                             f"{t.rewards.shape[1]} intentions, the agent {k}")
    # per episode, concatenated below
    q_taken_parts: list[np.ndarray] = []
    ret_parts: list[np.ndarray] = []
    q_hit_parts: list[np.ndarray] = []
    pi_hit_parts: list[np.ndarray] = []
    for t in used:
        n = min(first_steps, len(t))
        obs = agent.normalize(torch.as_tensor(np.asarray(t.obs[:n], np.float32)))
        q = agent.critic.min_q(obs).view(n, k, a_)
        logits = agent.actor(obs).view(n, k, a_)
        act = torch.as_tensor(t.actions[:n]).view(n, 1, 1).expand(n, k, 1)
        q_taken_parts.append(q.gather(-1, act).squeeze(-1).numpy())
        q_hit_parts.append((q.argmax(-1) == act[..., 0]).numpy())
        pi_hit_parts.append((logits.argmax(-1) == act[..., 0]).numpy())
        ret_parts.append(discounted_returns(t.rewards, cfg.gamma)[:n])
    q_taken, ret = np.concatenate(q_taken_parts), np.concatenate(ret_parts)
    q_hit, pi_hit = np.concatenate(q_hit_parts), np.concatenate(pi_hit_parts)
    per = {name: {"q_taken": round(float(q_taken[:, i].mean()), 3),
                  "behaviour_return": round(float(ret[:, i].mean()), 3),
                  "q_agrees": round(float(q_hit[:, i].mean()), 3),
                  "pi_agrees": round(float(pi_hit[:, i].mean()), 3)}
           for i, name in enumerate(cfg.intentions)}
    return {"episodes": len(used), "first_steps": first_steps, "steps": int(len(q_taken)), "gamma": cfg.gamma,
            "chance": round(1.0 / a_, 3), "intentions": per}
