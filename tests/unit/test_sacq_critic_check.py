"""The critic check (``skillgraph.sacq.critic_check``, ``python -m skillgraph_cli.sacq_critic``):
its returns by hand, its agreement counts on a critic rigged to know the recorded actions,
and its refusals."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from skillgraph.sacq.agent import SACQAgent, SACQConfig
from skillgraph.sacq.bag import Trajectory
from skillgraph.sacq.critic_check import critic_check, discounted_returns
from skillgraph.wire.intentions import INTENTIONS, N_ACTIONS
from skillgraph_cli.sacq_critic import main

STACK_BAG = Path("recordings/demos_stack")


def test_discounted_returns_by_hand():
    r = np.array([[0, 1], [1, 0], [1, 1]], np.float32)
    g = discounted_returns(r, 0.5)
    assert np.allclose(g[:, 0], [0 + 0.5 * (1 + 0.5 * 1), 1 + 0.5, 1])
    assert np.allclose(g[:, 1], [1 + 0.25, 0.5, 1])


def _episode(rng, t: int, obs_dim: int) -> Trajectory:
    return Trajectory(episode=0, obs=rng.normal(size=(t + 1, obs_dim)).astype(np.float32),
                      actions=rng.integers(0, N_ACTIONS, t), behaviour_probs=np.full(t, 0.5),
                      intentions=np.zeros(t, np.int64), rewards=np.ones((t, len(INTENTIONS)), np.float32),
                      terminated=np.zeros(t, bool), truncated=np.r_[np.zeros(t - 1, bool), True])


def test_a_critic_that_scores_the_recorded_actions_highest_agrees_always():
    cfg = SACQConfig(obs_dim=4, hidden=(8,), head_hidden=0, gamma=0.5, obs_norm=False)
    agent = SACQAgent(cfg)
    rng = np.random.default_rng(0)
    ep = _episode(rng, 10, 4)
    ep.obs[:, 0] = np.r_[ep.actions, 0]  # the recorded action is readable from the state, and
    # every head's Q(s, a) = -(a - obs[0])^2: highest, 0, at the recorded action
    real_min_q = agent.critic.min_q
    agent.critic.min_q = lambda o: -((torch.arange(N_ACTIONS).view(1, 1, -1) - o[:, :1, None]) ** 2).expand(
        len(o), len(INTENTIONS), N_ACTIONS).reshape(len(o), -1)
    try:
        res = critic_check(agent, [ep], episodes=5, first_steps=6)
    finally:
        agent.critic.min_q = real_min_q
    v = res["intentions"]["lift"]
    assert res["steps"] == 6 and res["episodes"] == 1 and res["chance"] == pytest.approx(1 / N_ACTIONS)
    assert v["q_agrees"] == 1.0 and v["q_taken"] == 0.0
    assert v["behaviour_return"] == pytest.approx(np.mean(discounted_returns(ep.rewards, 0.5)[:6, 0]), abs=1e-3)
    with pytest.raises(ValueError, match="at least one recorded episode"):
        critic_check(agent, [])
    other = _episode(rng, 5, 4)
    other.rewards = other.rewards[:, :3]
    with pytest.raises(ValueError, match="3 intentions, the agent 5"):
        critic_check(agent, [other])


def test_the_command_reads_the_shipped_stacking_bags_and_refuses_a_non_agent(tmp_path, capsys):
    cfg = SACQConfig(obs_dim=29, hidden=(16,), head_hidden=0)
    SACQAgent(cfg).save(tmp_path / "agent")
    bags = sorted(STACK_BAG.glob("*/bag"))
    assert bags, "the shipped stacking bags are missing"
    assert main([str(tmp_path / "agent"), "--bags", str(bags[0]), "--episodes", "2", "--first-steps", "5",
                 "--out", str(tmp_path / "c.json")]) == 0
    doc = json.loads((tmp_path / "c.json").read_text())
    assert doc["episodes"] == 2 and doc["steps"] == 10 and set(doc["intentions"]) == set(INTENTIONS)
    assert main([str(tmp_path), "--bags", str(bags[0])]) == 2
    assert "is not a SAC-Q agent folder" in capsys.readouterr().err
    assert main([str(tmp_path / "agent"), "--bags", str(tmp_path / "nothing")]) == 2
    assert "no such bag or folder" in capsys.readouterr().err
    SACQAgent(cfg).save(tmp_path / "shipped", acting_only=True)  # what sacq_ship writes: no critic
    assert main([str(tmp_path / "shipped"), "--bags", str(bags[0])]) == 2
    assert "saved for acting only: it has no critic to check" in capsys.readouterr().err
