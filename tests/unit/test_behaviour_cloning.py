"""Behaviour cloning of a SAC-Q head (the diagnosis ladder's first rung): only the expert's own
actions are cloned, episodes are split whole, and a rule the data show is learned."""

from __future__ import annotations

import numpy as np
import pytest

from skillgraph.errors import SkillgraphError
from skillgraph.sacq.agent import SACQAgent, SACQConfig
from skillgraph.sacq.bag import Trajectory
from skillgraph.sacq.behaviour_cloning import clone_head, expert_steps, split_episodes

OBS_DIM, N_ACTIONS, EPSILON = 8, 8, 0.2


def _episode(rng: np.random.Generator, i: int, t: int = 40) -> Trajectory:
    # The "expert": the index of the largest of the 8 observation values; epsilon-soft around it.
    obs = rng.normal(size=(t + 1, OBS_DIM)).astype(np.float32)
    expert = obs[:-1].argmax(1)
    uniform = rng.random(t) < EPSILON
    actions = np.where(uniform, rng.integers(0, N_ACTIONS, t), expert)
    b = np.where(actions == expert, 1 - EPSILON + EPSILON / N_ACTIONS, EPSILON / N_ACTIONS)
    return Trajectory(episode=i, obs=obs, actions=actions.astype(np.int64), behaviour_probs=b,
                      intentions=np.zeros(t, np.int64), rewards=np.zeros((t, 1), np.float32),
                      terminated=np.zeros(t, bool), truncated=np.zeros(t, bool))


def test_only_the_experts_actions_are_cloned_and_a_visible_rule_is_learned():
    rng = np.random.default_rng(0)
    episodes = [_episode(rng, i) for i in range(60)]
    train, val = split_episodes(episodes, 0.2, rng)
    assert len(val) == 12 and {t.episode for t in train}.isdisjoint({t.episode for t in val})
    obs, acts = expert_steps(train)
    assert np.array_equal(acts, obs.argmax(1))  # the uniform draws that missed the expert are gone
    cfg = SACQConfig(obs_dim=OBS_DIM, intentions=("main",), main_intention="main", hidden=(64,), head_hidden=0,
                     seed=0, method="main-only")
    agent = SACQAgent(cfg)
    fit = clone_head(agent, 0, (obs, acts), expert_steps(val), epochs=40, batch=64, lr=3e-3, rng=rng)
    assert fit.train_loss[-1] < fit.train_loss[0]
    assert fit.val_accuracy[-1] > 0.8, fit.val_accuracy  # chance: 1/8


def test_a_recording_without_expert_actions_is_refused():
    rng = np.random.default_rng(1)
    t = _episode(rng, 0)
    t.behaviour_probs[:] = 1.0 / N_ACTIONS  # a uniform policy's recording
    with pytest.raises(SkillgraphError, match="no expert steps"):
        expert_steps([t])
    with pytest.raises(SkillgraphError, match="validation fraction"):
        split_episodes([t], 1.0, rng)
