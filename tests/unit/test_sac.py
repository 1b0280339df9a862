"""SAC: learns a tiny known task, target networks and entropy tuning behave, checkpoints."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from skillgraph.rl.replay import NonFiniteError, ReplayBuffer
from skillgraph.rl.sac import SAC, CheckpointError, SACConfig

GOAL = 0.5


def reach_1d(agent: SAC, buffer: ReplayBuffer, rng, episodes: int, train: bool, horizon: int = 15) -> list[float]:
    """x' = clip(x + 0.2 a); reward -|x' - 0.5|; returns the final distance of each episode."""
    finals = []
    for _ in range(episodes):
        x = rng.uniform(-1, 1)
        for t in range(horizon):
            obs = np.array([x], np.float32)
            a = agent.act(obs, deterministic=not train) if train is not None else rng.uniform(-1, 1, 1)
            if train and len(buffer) < 200:
                a = rng.uniform(-1, 1, 1)
            x2 = float(np.clip(x + 0.2 * a[0], -1, 1))
            buffer.add(obs, a, -abs(x2 - GOAL), [x2], False, t == horizon - 1)
            x = x2
            if train and len(buffer) >= 200:
                agent.update(buffer.sample(64, rng))
        finals.append(abs(x - GOAL))
    return finals


def small(**kw) -> SACConfig:
    base = dict(obs_dim=1, act_dim=1, hidden=(64, 64), lr_actor=3e-3, lr_critic=3e-3, alpha=0.01, gamma=0.9,
                batch_size=64, seed=0)
    base.update(kw)
    return SACConfig(**base)


@pytest.mark.slow  # trains for tens of seconds
def test_sac_learns_a_1d_reach():
    rng = np.random.default_rng(0)
    agent = SAC(small())
    buf = ReplayBuffer(20_000, 1, 1)
    before = np.mean(reach_1d(agent, ReplayBuffer(1000, 1, 1), np.random.default_rng(1), 20, train=False))
    reach_1d(agent, buf, rng, 100, train=True)  # ~1,300 updates
    after = reach_1d(agent, ReplayBuffer(1000, 1, 1), np.random.default_rng(1), 20, train=False)
    assert np.mean(after) < 0.08, (before, np.mean(after))
    assert np.mean(after) < before


def test_target_networks_trail_the_critic_by_tau():
    agent = SAC(small(tau=0.1))
    rng = np.random.default_rng(2)
    buf = ReplayBuffer(100, 1, 1)
    for _ in range(64):
        buf.add([rng.uniform()], [rng.uniform(-1, 1)], 1.0, [rng.uniform()], False, False)
    before_t = [p.clone() for p in agent.critic_target.parameters()]
    agent.update(buf.sample(32, rng))
    for p, pt, b in zip(agent.critic.parameters(), agent.critic_target.parameters(), before_t, strict=True):
        torch.testing.assert_close(pt, 0.9 * b + 0.1 * p)


def test_entropy_tuning_moves_alpha_toward_the_target_and_fixed_alpha_stays():
    rng = np.random.default_rng(3)
    buf = ReplayBuffer(200, 1, 1)
    for _ in range(200):
        buf.add([rng.uniform()], [rng.uniform(-1, 1)], 0.0, [rng.uniform()], False, False)
    fixed = SAC(small())
    tuned = SAC(small(autotune=True, alpha=1.0, target_entropy=5.0))  # unreachably high target: alpha must rise
    for _ in range(50):
        fixed.update(buf.sample(32, rng))
        tuned.update(buf.sample(32, rng))
    assert fixed.alpha == pytest.approx(0.01)
    assert tuned.alpha > 1.0


def test_terminated_stops_bootstrapping_truncated_does_not():
    agent = SAC(small(gamma=0.5))
    with torch.no_grad():
        for p in agent.critic_target.parameters():
            p.zero_()
        agent.critic_target.q1[-1].bias.fill_(10.0)
        agent.critic_target.q2[-1].bias.fill_(10.0)
    buf = ReplayBuffer(4, 1, 1)
    buf.add([0.0], [0.0], 1.0, [0.0], True, False)
    buf.add([0.0], [0.0], 1.0, [0.0], False, True)
    batch = buf.contents()
    obs = torch.as_tensor(batch.next_obs)
    with torch.no_grad():
        a2, logp = agent.actor(obs)
        q = torch.min(*agent.critic_target(obs, a2))
    target = torch.as_tensor(batch.rewards) + 0.5 * (1 - torch.as_tensor(batch.terminated, dtype=torch.float32)) * (
        q - agent.alpha * logp)
    assert float(target[0]) == pytest.approx(1.0)
    assert float(target[1]) > 5.0


def test_checkpoint_round_trip_and_mismatch(tmp_path):
    rng = np.random.default_rng(4)
    agent = SAC(small())
    buf = ReplayBuffer(100, 1, 1)
    for _ in range(64):
        buf.add([rng.uniform()], [rng.uniform(-1, 1)], 1.0, [rng.uniform()], False, False)
    for _ in range(3):
        agent.update(buf.sample(32, rng))
    path = agent.save(tmp_path / "sac.pt")
    loaded = SAC.load(path, expect=small())
    obs = np.array([[0.3], [-0.2]], np.float32)
    np.testing.assert_array_equal(agent.act(obs, deterministic=True), loaded.act(obs, deterministic=True))
    assert loaded.updates == 3
    # Resuming continues identically: same optimiser state, same next update.
    torch.manual_seed(9)
    a = agent.update(buf.sample(32, np.random.default_rng(5)))
    torch.manual_seed(9)
    b = loaded.update(buf.sample(32, np.random.default_rng(5)))
    assert a["critic_loss"] == pytest.approx(b["critic_loss"], rel=1e-6)
    with pytest.raises(CheckpointError, match="obs_dim is 1, this agent needs 3"):
        SAC.load(path, expect=small(obs_dim=3))
    # All-NaN weights load shape-wise; they are refused, naming the file and the tensor.
    blob = torch.load(path, weights_only=True)
    blob["model"] = {k: (torch.full_like(v, float("nan")) if v.is_floating_point() else v)
                     for k, v in blob["model"].items()}
    torch.save(blob, tmp_path / "nan.pt")
    (tmp_path / "nan.json").write_text((tmp_path / "sac.json").read_text())
    with pytest.raises(CheckpointError, match=r"nan\.pt: tensor '.*' holds \d+ NaN/inf"):
        SAC.load(tmp_path / "nan.pt")
    (tmp_path / "bad.pt").write_bytes(b"not a checkpoint")
    (tmp_path / "bad.json").write_text((tmp_path / "sac.json").read_text())
    with pytest.raises(CheckpointError, match="bad.pt"):
        SAC.load(tmp_path / "bad.pt")


def test_non_finite_input_is_refused():
    buf = ReplayBuffer(10, 1, 1)
    with pytest.raises(NonFiniteError):
        buf.add([np.nan], [0.0], 0.0, [0.0], False, False)
    with pytest.raises(NonFiniteError):
        buf.add([0.0], [0.0], float("inf"), [0.0], False, False)
    assert len(buf) == 0
    agent = SAC(small())
    good = ReplayBuffer(10, 1, 1)
    good.add([0.0], [0.0], 0.0, [0.0], False, False)
    batch = good.sample(4, np.random.default_rng(0))
    batch.rewards[:] = np.nan
    before = [p.clone() for p in agent.critic.parameters()]
    with pytest.raises(NonFiniteError, match="critic_loss"):
        agent.update(batch)
    for p, b in zip(agent.critic.parameters(), before, strict=True):
        torch.testing.assert_close(p, b)
