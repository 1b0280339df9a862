"""SAC-Q: Retrace targets, schedulers, trajectory replay, checkpoints, learning with an
auxiliary intention, and the training loop (toy chain env; the stacking env if present)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch

from skillgraph.errors import SkillgraphError
from skillgraph.rl.replay import NonFiniteError
from skillgraph.rl.sac import CheckpointError
from skillgraph.sacq.agent import SACQAgent, SACQConfig
from skillgraph.sacq.collect import EnvContractError, draw_expert_steps
from skillgraph.sacq.retrace import retrace_targets, retrace_targets_affine, retrace_window_numpy
from skillgraph.sacq.scheduler import (
    BoltzmannScheduler,
    FixedScheduler,
    UniformScheduler,
    scheduler_from_state,
    segment_returns,
)
from skillgraph.sacq.train import load_checkpoint, train_sacq
from skillgraph.sacq.trajectory_replay import BehaviourProbabilityError, TrajectoryReplay
from skillgraph.wire.intentions import INTENTIONS, MAIN_INDEX, N_ACTIONS, IntentionError

K = len(INTENTIONS)


class ChainEnv(gym.Env):
    """A 1-D chain 0..length-1 starting at 0: action 0 steps right, 1 steps left, the other
    six do nothing. reach/move/lift fire while x >= length/4, /2, 3/4; stack (main) at the
    far end. A random walk almost never gets there in ``horizon`` steps, so the main task
    alone gives no signal: the auxiliary intentions are what carries the agent there."""

    def __init__(self, length: int = 8, horizon: int = 20, nan_after: int | None = None) -> None:
        self.length, self.horizon, self.nan_after = length, horizon, nan_after
        # one rung per intention, evenly up the chain; the last (main) at the end
        self.thresholds = tuple(int(round((i + 1) * (length - 1) / K)) for i in range(K))
        self.observation_space = gym.spaces.Box(0.0, 1.0, (length,), np.float32)
        self.action_space = gym.spaces.Discrete(N_ACTIONS)
        self.total = 0

    def _obs(self) -> np.ndarray:
        o = np.zeros(self.length, np.float32)
        o[self.x] = 1.0
        return o

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.x, self.t = 0, 0
        return self._obs(), {}

    def step(self, action):
        a = int(action)
        self.x = min(self.length - 1, self.x + 1) if a == 0 else max(0, self.x - 1) if a == 1 else self.x
        self.t += 1
        self.total += 1
        r = np.array([self.x >= th for th in self.thresholds], np.float32)
        if self.nan_after is not None and self.total > self.nan_after:
            r[0] = np.nan
        return self._obs(), float(r[-1]), False, self.t >= self.horizon, {"rewards": r, "success": bool(r[-1])}


def chain_cfg(**kw) -> SACQConfig:
    base = dict(obs_dim=8, hidden=(32, 32), head_hidden=16, horizon=20, xi=5, learning_starts=200, update_every=1,
                lr_actor=1e-3, lr_critic=1e-3, gamma=0.9, alpha=0.05, batch=8, n_steps=8, seed=0)
    base.update(kw)
    return SACQConfig(**base)


# -- Retrace -------------------------------------------------------------------------------
def _t(x, shape=None):
    a = torch.as_tensor(np.asarray(x, np.float32))
    return a.reshape(shape) if shape is not None else a


def test_retrace_matches_a_hand_computed_example():
    gamma, lam = 0.9, 0.95
    q = [1.0, 2.0, 0.5, 1.5]     # Q(s_j, a_j)
    v = [1.8, 0.6, 1.2, 7.0]     # E_pi Q(s_{j+1}, .); v[3] is unused: step 3 is terminal
    r = [0.0, 1.0, 0.0, 1.0]
    pi = [0.5, 0.8, 0.2, 0.6]
    b = [0.25, 0.4, 0.4, 0.3]    # pi/b = 2 at steps 1 and 3: c clipped to lambda * 1
    term = [0, 0, 0, 1]
    c1, c2, c3 = 0.95 * 1.0, 0.95 * 0.5, 0.95 * 1.0
    d0 = 0.0 + 0.9 * 1.8 - 1.0   # 0.62
    d1 = 1.0 + 0.9 * 0.6 - 2.0   # -0.46
    d2 = 0.0 + 0.9 * 1.2 - 0.5   # 0.58
    d3 = 1.0 - 1.5               # -0.5: no bootstrap after the terminal step
    expected0 = 1.0 + d0 + 0.9 * c1 * d1 + 0.81 * c1 * c2 * d2 + 0.729 * c1 * c2 * c3 * d3
    assert expected0 == pytest.approx(1.28244065625)
    out = retrace_targets(_t(q, (1, 4, 1)), _t(v, (1, 4, 1)), _t(r, (1, 4, 1)), _t(pi, (1, 4, 1)), _t(b, (1, 4)),
                          _t(term, (1, 4)) > 0, torch.ones(1, 4, dtype=torch.bool), gamma, lam)[0, :, 0]
    assert out[0].item() == pytest.approx(expected0, abs=1e-6)
    assert out[2].item() == pytest.approx(0.5 + d2 + 0.9 * c3 * d3, abs=1e-6)  # 0.6525
    assert out[3].item() == pytest.approx(1.0, abs=1e-6)  # terminal: just the reward
    assert retrace_window_numpy(np.array(q), np.array(v), np.array(r), np.array(pi), np.array(b), np.array(term),
                                gamma, lam) == pytest.approx(expected0)
    # Without the terminal, the window's end (truncation) bootstraps from E_pi Q(s_4, .) = 7.
    d3t = 1.0 + 0.9 * 7.0 - 1.5
    out_t = retrace_targets(_t(q, (1, 4, 1)), _t(v, (1, 4, 1)), _t(r, (1, 4, 1)), _t(pi, (1, 4, 1)),
                            _t(b, (1, 4)), torch.zeros(1, 4, dtype=torch.bool), torch.ones(1, 4, dtype=torch.bool),
                            gamma, lam)[0, :, 0]
    assert out_t[0].item() == pytest.approx(expected0 - 0.729 * c1 * c2 * c3 * (d3 - d3t), abs=1e-5)
    # A window cut by the mask after step 1 bootstraps from v[1] and ignores steps 2, 3.
    mask = torch.tensor([[True, True, False, False]])
    out_m = retrace_targets(_t(q, (1, 4, 1)), _t(v, (1, 4, 1)), _t(r, (1, 4, 1)), _t(pi, (1, 4, 1)), _t(b, (1, 4)),
                            torch.zeros(1, 4, dtype=torch.bool), mask, gamma, lam)[0, :, 0]
    assert out_m[0].item() == pytest.approx(1.0 + d0 + 0.9 * c1 * d1, abs=1e-6)


def test_retrace_torch_matches_the_numpy_sum_for_random_windows():
    rng = np.random.default_rng(3)
    B, N = 6, 5
    q, v, r = rng.normal(size=(3, B, N, K))
    pi, b = rng.uniform(0.05, 1, size=(2, B, N, K))
    b = b[..., 0]
    term = np.zeros((B, N), bool)
    term[1, 2] = True  # a terminal inside a window: the rest of that window is another episode's
    lengths = np.array([5, 3, 4, 5, 1, 2])
    mask = np.arange(N)[None] < lengths[:, None]
    out = retrace_targets(_t(q), _t(v), _t(r), _t(pi), _t(b), torch.as_tensor(term), torch.as_tensor(mask),
                          0.95, 0.9).numpy()
    for i in range(B):
        for k in range(K):
            for j in range(lengths[i]):
                ref = retrace_window_numpy(q[i, :lengths[i], k], v[i, :lengths[i], k], r[i, :lengths[i], k],
                                           pi[i, :lengths[i], k], b[i, :lengths[i]], term[i, :lengths[i]], 0.95, 0.9,
                                           i=j)
                assert out[i, j, k] == pytest.approx(ref, abs=1e-4), (i, j, k)


def test_the_affine_scan_gives_the_loops_retrace_targets():
    rng = np.random.default_rng(5)
    B, N = 16, 8
    q, v = rng.uniform(0, 40, size=(2, B, N, K))
    r = (rng.random((B, N, K)) < 0.2).astype(float)
    pi, b = rng.uniform(0.02, 1, size=(2, B, N, K))
    b = b[..., 0]
    term = rng.random((B, N)) < 0.1
    mask = np.arange(N)[None] < rng.integers(1, N + 1, B)[:, None]
    args = [_t(q), _t(v), _t(r), _t(pi), _t(b), torch.as_tensor(term), torch.as_tensor(mask)]
    loop = retrace_targets(*args, 0.98, 0.95).numpy()
    scan = retrace_targets_affine(*args, 0.98, 0.95).numpy()
    assert np.abs(scan - loop)[mask].max() <= 1e-6 * max(1.0, np.abs(loop[mask]).max())
    with pytest.raises(ValueError, match="rewards has shape"):
        retrace_targets_affine(args[0], args[1], args[2][:, :-1], *args[3:], 0.98, 0.95)


def test_the_fast_update_matches_the_published_one_on_fixed_batches():
    cfg_kw = dict(obs_dim=6, hidden=(32, 32), head_hidden=16, bc_weight=1.0, seed=2)
    rng = np.random.default_rng(6)
    rp = _filled_replay(SACQConfig(**cfg_kw), rng)
    batches = [rp.sample(8, 8, rng) for _ in range(5)]
    published, fast = SACQAgent(SACQConfig(**cfg_kw)), SACQAgent(SACQConfig(**cfg_kw, fast_update=True))
    for batch in batches:
        a, b = published.update(batch, demo_windows=2), fast.update(batch, demo_windows=2)
        assert a.keys() == b.keys()
        for key in a:
            assert b[key] == pytest.approx(a[key], rel=1e-6, abs=1e-6), key
    pairs = [*zip(published.actor.parameters(), fast.actor.parameters(), strict=True),
             *zip(published.critic.parameters(), fast.critic.parameters(), strict=True)]
    assert max(float((x - y).detach().abs().max()) for x, y in pairs) <= 1e-6
    assert SACQConfig.from_json(fast.cfg.to_json()).fast_update  # saved with the agent, so --resume checks it
    assert not SACQConfig.from_json(dict(cfg_kw)).fast_update  # configs saved before the flag: published


def test_an_updates_stats_read_late_are_those_of_that_update():
    """The statistics wait for their first read: reading them after later updates must still
    give that update's values, and they serialise as a plain dict."""
    cfg = SACQConfig(obs_dim=6, hidden=(16,), head_hidden=8, seed=3)
    rng = np.random.default_rng(7)
    rp = _filled_replay(cfg, rng)
    batches = [rp.sample(8, 4, rng) for _ in range(3)]
    eager, lazy = SACQAgent(cfg), SACQAgent(cfg)
    first_eager = dict(eager.update(batches[0]))
    first_lazy = lazy.update(batches[0])
    for b in batches[1:]:
        eager.update(b)
        lazy.update(b)
    assert dict(first_lazy) == first_eager
    per_intention = {f"{stat}_{n}" for stat in ("entropy", "q") for n in cfg.intentions}
    assert set(first_eager) == {"critic_loss", "actor_loss", *per_intention}
    assert all(np.isfinite(v) for v in first_eager.values())
    assert json.loads(json.dumps(dict(first_lazy))) == first_eager


def test_retrace_with_on_policy_data_and_lambda_1_is_the_n_step_return():
    """With b == pi and lambda = 1 the traces are 1 and the sum telescopes to the n-step
    return bootstrapped with E_pi Q at the window's last next-state, up to the terms
    gamma^j (E_pi Q(s_j, .) - Q(s_j, a_j)), which vanish in expectation over a_j ~ pi and
    exactly for a deterministic policy (pi = b = 1), used here."""
    rng = np.random.default_rng(4)
    B, N, gamma = 4, 6, 0.9
    q_all = rng.normal(size=(B, N + 1, K))  # Q(s_j, a_j) of the action the policy takes
    q, v, r = q_all[:, :N], q_all[:, 1:], rng.normal(size=(B, N, K))  # E_pi Q(s_{j+1}, .) = Q(s_{j+1}, a_{j+1})
    pi = np.ones((B, N, K))
    b = np.ones((B, N))
    term = np.zeros((B, N), bool)
    term[2, 3] = True
    mask = np.ones((B, N), bool)
    mask[2, 4:] = False
    mask[3, 2:] = False
    out = retrace_targets(_t(q), _t(v), _t(r), _t(pi), _t(b), torch.as_tensor(term), torch.as_tensor(mask),
                          gamma, 1.0).numpy()
    for i in range(B):
        n = int(mask[i].sum())
        for k in range(K):
            g = sum(gamma**j * r[i, j, k] for j in range(n))
            if not term[i, n - 1]:
                g += gamma**n * v[i, n - 1, k]  # bootstrapped with E_pi Q at the last next-state
            assert out[i, 0, k] == pytest.approx(g, abs=1e-5), (i, k)
    # lambda = 0 cuts every trace: the one-step target r + gamma E_pi Q(s', .), whatever pi/b.
    pi0 = rng.uniform(0.1, 1, size=(B, N, K))
    out0 = retrace_targets(_t(q), _t(v), _t(r), _t(pi0), _t(rng.uniform(0.1, 1, (B, N))), torch.as_tensor(term),
                           torch.as_tensor(mask), gamma, 0.0).numpy()
    one_step = r + gamma * (1 - term[..., None]) * v
    assert out0[mask] == pytest.approx(one_step[mask], abs=1e-5)


# -- Schedulers ----------------------------------------------------------------------------
def test_segment_returns_discount_from_each_scheduling_point():
    r = np.zeros(10)
    r[[1, 6, 9]] = 1.0
    got = segment_returns(r, xi=4, gamma=0.5)
    assert got == pytest.approx([0.5 + 0.5**6 + 0.5**9, 0.5**2 + 0.5**5, 0.5**1])
    with pytest.raises(NonFiniteError):
        segment_returns([0.0, np.nan], 2, 0.9)


def test_boltzmann_probabilities_follow_the_formula_and_the_constant_step():
    s = BoltzmannScheduler(xi=2, horizon=4, eta=0.5, lr=0.25, gamma=1.0)
    assert s.probabilities([]) == pytest.approx(np.full(K, 1.0 / K))
    s.update(["lift", "reach"], [0.0, 0.0, 2.0, 0.0])  # returns from h=0: 2, from h=1: 2
    s.update(["lift", "reach"], [0.0, 0.0, 2.0, 0.0])
    q_lift = 2.0 * (1 - 0.75**2)  # constant step: Q <- Q + lr (R - Q), twice from 0
    assert s.values([])[INTENTIONS.index("lift")] == pytest.approx(q_lift)
    z = np.exp(s.values([]) / 0.5)
    assert s.probabilities([]) == pytest.approx(z / z.sum())
    assert s.probabilities(["lift"]) == pytest.approx(np.exp(s.values(["lift"]) / 0.5) /
                                                      np.exp(s.values(["lift"]) / 0.5).sum())
    assert s.values([2])[0] == pytest.approx(q_lift)  # index and name address the same history
    with pytest.raises(IntentionError, match="grasp"):
        s.probabilities(["grasp"])
    with pytest.raises(IntentionError):
        s.update(["reach", 7], [0.0] * 4)
    with pytest.raises(IntentionError):
        FixedScheduler("grasp")


def test_boltzmann_scheduler_moves_to_the_intention_that_pays_on_a_bandit():
    s = BoltzmannScheduler(xi=5, horizon=5, eta=0.2, lr=0.1, gamma=1.0)
    rng = np.random.default_rng(0)
    good = INTENTIONS.index("move")
    picks = []
    for _ in range(300):
        t = s.choose([], rng)
        picks.append(t)
        s.update([t], [1.0 if t == good else 0.0] + [0.0] * 4)
    p = s.probabilities([])
    assert p[good] > 0.9 and np.argmax(p) == good
    assert np.mean(np.array(picks[-100:]) == good) > 0.85
    # JSON round trip keeps the table and therefore the distribution.
    again = scheduler_from_state(json.loads(json.dumps(s.state_dict())))
    assert again.probabilities([]) == pytest.approx(p)


def test_uniform_and_fixed_schedulers():
    rng = np.random.default_rng(1)
    u = UniformScheduler(xi=40, horizon=120)
    assert u.n_points == 3
    picks = [u.choose(["reach"], rng) for _ in range(4000)]
    assert np.bincount(picks, minlength=K) / 4000 == pytest.approx(np.full(K, 1.0 / K), abs=0.03)
    f = FixedScheduler()
    assert all(f.choose(h, rng) == MAIN_INDEX for h in ([], ["reach"], ["stack", "lift"]))
    assert f.probabilities([]) == pytest.approx(np.eye(K)[MAIN_INDEX])
    f.update(["stack"] * 3, np.ones(120))  # learns nothing, validates names
    for sched in (u, f):
        assert scheduler_from_state(json.loads(json.dumps(sched.state_dict()))).probabilities([]) == \
            pytest.approx(sched.probabilities([]))


# -- Trajectory replay -----------------------------------------------------------------------
def _traj(rng, t: int, marker: float, obs_dim: int = 3, **overrides) -> dict:
    d = dict(obs=np.full((t, obs_dim), marker, np.float32), actions=rng.integers(0, N_ACTIONS, t),
             behaviour_probs=rng.uniform(0.1, 1, t), rewards=np.zeros((t, K)), intentions=rng.integers(0, K, t),
             terminated=np.zeros(t, bool), truncated=np.r_[np.zeros(t - 1, bool), True],
             next_obs=np.full((t, obs_dim), marker, np.float32))
    d.update(overrides)
    return d


def test_replay_refuses_missing_or_bad_behaviour_probabilities_and_nan():
    rng = np.random.default_rng(0)
    rp = TrajectoryReplay(100, 3, K, N_ACTIONS)
    with pytest.raises(BehaviourProbabilityError, match="behaviour probabilities"):
        rp.add_trajectory(**_traj(rng, 5, 1.0, behaviour_probs=None))
    with pytest.raises(NonFiniteError, match="behaviour_probs .*step 2"):
        rp.add_trajectory(**_traj(rng, 5, 1.0, behaviour_probs=[0.5, 0.5, np.nan, 0.5, 0.5]))
    with pytest.raises(BehaviourProbabilityError, match="step 1"):
        rp.add_trajectory(**_traj(rng, 5, 1.0, behaviour_probs=[0.5, 0.0, 0.5, 0.5, 0.5]))
    obs = np.zeros((5, 3), np.float32)
    obs[3, 1] = np.inf
    with pytest.raises(NonFiniteError, match="obs .*step 3"):
        rp.add_trajectory(**_traj(rng, 5, 1.0, obs=obs))
    with pytest.raises(IntentionError):
        rp.add_trajectory(**_traj(rng, 5, 1.0, actions=[0, 1, 8, 0, 0]))
    with pytest.raises(ValueError, match="rewards"):
        rp.add_trajectory(**_traj(rng, 5, 1.0, rewards=np.zeros((5, K - 1))))
    nxt = np.zeros((5, 3), np.float32)
    nxt[1] = 0.5  # step 1 ends somewhere step 2 does not start: a dropped step
    with pytest.raises(ValueError, match="not contiguous: next_obs of step 1"):
        rp.add_trajectory(**_traj(rng, 5, 0.0, next_obs=nxt))
    assert len(rp) == 0  # nothing stored by a refused trajectory


def test_replay_windows_never_cross_episode_ends_even_after_wrapping():
    rng = np.random.default_rng(1)
    rp = TrajectoryReplay(50, 3, K, N_ACTIONS)
    for e in range(7):  # 7 x 12 steps through a ring of 50: overwrites the oldest
        rp.add_trajectory(**_traj(rng, 12, float(e)))
    batch = rp.sample(400, 8, rng)
    assert batch.obs.shape == (400, 8, 3) and batch.rewards.shape == (400, 8, K)
    assert batch.mask[:, 0].all()
    short = 0
    for i in range(400):
        m = batch.mask[i]
        assert (batch.obs[i, m, 0] == batch.obs[i, 0, 0]).all()  # one trajectory per window
        assert m[: m.sum()].all()  # valid steps form a prefix
        short += m.sum() < 8
        assert not batch.truncated[i, m][:-1].any()  # an episode's end is only ever a window's last step
    assert short > 0  # windows that start near an episode's end are shorter, masked
    assert set(np.unique(batch.obs[..., 0][batch.mask])) <= {2.0, 3.0, 4.0, 5.0, 6.0}  # the 50 newest steps


def test_window_states_put_each_next_state_after_its_step():
    cfg = chain_cfg(obs_dim=6)
    rng = np.random.default_rng(2)
    batch = _filled_replay(cfg, rng).sample(64, 8, rng)
    assert not batch.mask.all()  # some windows end early
    states = SACQAgent.window_states(batch)
    assert states.shape == (64, 9, 6)
    for i in range(64):
        n = int(batch.mask[i].sum())
        assert np.array_equal(states[i, :n], batch.obs[i, :n])
        assert np.array_equal(states[i, 1:n + 1], batch.next_obs[i, :n])  # s_{j+1} of every valid step


# -- Agent ---------------------------------------------------------------------------------
def _filled_replay(cfg: SACQConfig, rng) -> TrajectoryReplay:
    rp = TrajectoryReplay(1000, cfg.obs_dim, K, N_ACTIONS)
    for _ in range(4):
        t = 30
        states = rng.normal(size=(t + 1, cfg.obs_dim))
        rp.add_trajectory(states[:-1], rng.integers(0, N_ACTIONS, t), rng.uniform(0.1, 1, t),
                          (rng.random((t, K)) < 0.2).astype(np.float32), rng.integers(0, K, t), np.zeros(t, bool),
                          np.r_[np.zeros(t - 1, bool), True], states[1:])
    return rp


def test_checkpoint_round_trip_and_refusals(tmp_path):
    cfg = chain_cfg(obs_dim=6)
    agent = SACQAgent(cfg)
    rng = np.random.default_rng(0)
    rp = _filled_replay(cfg, rng)
    agent.fit_obs_normalizer(rp.obs[: len(rp)] * 3.0 + 1.0)
    for _ in range(3):
        agent.update(rp.sample(8, 4, rng))
    agent.save(tmp_path / "agent", {"env_steps": 12})
    meta = json.loads((tmp_path / "agent" / "config.json").read_text())
    assert meta["seed"] == 0 and meta["updates"] == 3 and "torch" in meta["versions"]
    back = SACQAgent.load(tmp_path / "agent", expect=cfg)
    assert torch.equal(back.obs_std, agent.obs_std) and back.obs_mean.abs().max() > 0.5
    obs = rng.normal(size=6).astype(np.float32)
    for t in range(K):
        assert back.probabilities(obs, t) == pytest.approx(agent.probabilities(obs, t))
    batch = rp.sample(8, 4, np.random.default_rng(5))
    assert back.update(batch) == pytest.approx(agent.update(batch))  # optimiser state came back too
    three = SACQConfig(**{**cfg.to_json(), "intentions": ("reach", "move", "stack"), "main_intention": "stack"})
    with pytest.raises(CheckpointError, match=f"intentions .*{K} intention heads.*needs 3"):
        SACQAgent.load(tmp_path / "agent", expect=three)
    with pytest.raises(CheckpointError, match="obs_dim is 6, this agent needs 29"):
        SACQAgent.load(tmp_path / "agent", expect=chain_cfg(obs_dim=29))
    with pytest.raises(CheckpointError, match="torso is shared, this agent needs per-intention"):
        SACQAgent.load(tmp_path / "agent", expect=chain_cfg(obs_dim=6, torso="per-intention"))
    (tmp_path / "agent" / "weights.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match="weights.pt"):
        SACQAgent.load(tmp_path / "agent")


def test_act_probabilities_and_non_finite_losses():
    cfg = chain_cfg(obs_dim=6)
    agent = SACQAgent(cfg)
    rng = np.random.default_rng(0)
    obs = np.zeros(6, np.float32)
    p = agent.probabilities(obs, "lift")
    a, prob = agent.act(obs, "lift", rng)
    assert 0 <= a < N_ACTIONS and prob == pytest.approx(p[a])
    assert agent.act(obs, 2, rng, greedy=True) == (int(np.argmax(p)), 1.0)
    with pytest.raises(IntentionError):
        agent.act(obs, "grasp", rng)
    batch = _filled_replay(cfg, rng).sample(8, 4, rng)
    batch.rewards[0, 0, 1] = np.nan
    before = [x.clone() for x in agent.critic.parameters()]
    with pytest.raises(NonFiniteError, match="critic_loss"):
        agent.update(batch)
    assert all(torch.equal(x, y) for x, y in zip(before, agent.critic.parameters(), strict=True))  # not applied


def test_critic_targets_are_clamped_to_the_range_of_0_1_returns():
    """A target critic that has run away (Q = 1e4 everywhere) pulls the critic towards
    1 / (1 - gamma) at most with clip_targets, towards 1e4 without; old configs had no clamp."""
    rng = np.random.default_rng(0)
    losses = {}
    for clip in (True, False):
        cfg = chain_cfg(obs_dim=6, clip_targets=clip, gamma=0.9)
        agent = SACQAgent(cfg)
        with torch.no_grad():
            for net in agent.critic_target.nets:
                for x in net.parameters():
                    x.zero_()
                net.heads.second_bias.fill_(1e4)
        batch = _filled_replay(cfg, np.random.default_rng(1)).sample(8, 4, rng)
        losses[clip] = agent.update(batch)["critic_loss"]
    k = len(chain_cfg(obs_dim=6).intentions)
    # twin critics near 0: 2 x 0.5 x K x target^2, target 10 (= 1 / (1 - 0.9)) or ~1e4
    assert losses[True] == pytest.approx(k * 10.0 ** 2, rel=0.3)
    assert losses[False] > 1e4 * losses[True]
    assert SACQConfig.from_json({"obs_dim": 6}).clip_targets is False
    assert SACQConfig(obs_dim=6).clip_targets is True


def test_the_conservative_term_pushes_down_the_actions_the_data_never_took():
    """With cql > 0 the critic learns Q(s, a) of the actions in the data above the others (all
    recorded actions are 0 or 1 here); with cql = 0 nothing separates them. Zero weight is the
    published loss exactly, and configs saved before the option read as off."""
    def trained(cql: float) -> tuple[float, float]:
        cfg = chain_cfg(obs_dim=6, cql=cql)
        agent = SACQAgent(cfg)
        rng = np.random.default_rng(0)
        rp = TrajectoryReplay(1000, cfg.obs_dim, K, N_ACTIONS)
        for _ in range(4):
            t = 30
            states = rng.normal(size=(t + 1, cfg.obs_dim))
            rp.add_trajectory(states[:-1], rng.integers(0, 2, t), np.full(t, 0.5), np.zeros((t, K), np.float32),
                              rng.integers(0, K, t), np.zeros(t, bool), np.r_[np.zeros(t - 1, bool), True],
                              states[1:])
        for _ in range(300):
            agent.update(rp.sample(8, 4, rng))
        with torch.no_grad():
            q = agent.critic.min_q(agent.normalize(torch.as_tensor(rp.obs[: len(rp)]))).view(len(rp), K, N_ACTIONS)
        return float(q[..., :2].mean()), float(q[..., 2:].mean())

    seen, unseen = trained(1.0)
    assert seen - unseen > 0.5, (seen, unseen)
    seen0, unseen0 = trained(0.0)
    assert abs(seen0 - unseen0) < 0.2 * (seen - unseen), (seen0, unseen0)
    assert SACQConfig.from_json({"obs_dim": 6}).cql == 0.0
    with pytest.raises(ValueError, match="cql must be a finite number >= 0"):
        chain_cfg(cql=-1.0)


def _expert_replay(cfg: SACQConfig, expert_action: int, b: float, rng: np.random.Generator) -> TrajectoryReplay:
    rp = TrajectoryReplay(1000, cfg.obs_dim, K, N_ACTIONS)
    for _ in range(4):
        t = 30
        states = rng.normal(size=(t + 1, cfg.obs_dim))
        rp.add_trajectory(states[:-1], np.full(t, expert_action), np.full(t, b), np.zeros((t, K), np.float32),
                          rng.integers(0, K, t), np.zeros(t, bool), np.r_[np.zeros(t - 1, bool), True], states[1:])
    return rp


def _main_head_prob(agent: SACQAgent, rp: TrajectoryReplay, action: int) -> float:
    with torch.no_grad():
        logits = agent.actor(agent.normalize(torch.as_tensor(rp.obs[: len(rp)])))[:, agent.cfg.main_index]
        return float(torch.softmax(logits, -1)[:, action].mean())


def test_the_demonstration_term_clones_the_experts_actions_into_the_main_head():
    """bc_weight > 0 pulls the main head toward the expert's actions (b > 1/2) in the windows
    marked as demonstrations; with weight 0, or no demonstration windows, or only uniform
    draws (b < 1/2) in them, the same updates leave the head near uniform."""
    def trained(bc_weight: float, demo_windows: int, b: float = 0.9) -> float:
        cfg = chain_cfg(obs_dim=6, bc_weight=bc_weight)
        agent = SACQAgent(cfg)
        rng = np.random.default_rng(0)
        rp = _expert_replay(cfg, 3, b, rng)
        for _ in range(150):
            agent.update(rp.sample(8, 4, rng), demo_windows=demo_windows)
        return _main_head_prob(agent, rp, 3)

    cloned = trained(1.0, 8)
    assert cloned > 0.8, cloned
    for off in (trained(0.0, 8), trained(1.0, 0), trained(1.0, 8, b=0.1)):
        assert off < 0.35, off
    assert trained(1.0, 4) > 0.6  # half the windows are demonstrations: still cloned
    assert SACQConfig.from_json({"obs_dim": 6}).bc_weight == 0.0
    with pytest.raises(ValueError, match="bc_weight must be a finite number >= 0"):
        chain_cfg(bc_weight=-1.0)


def test_the_q_filter_keeps_the_term_only_where_the_critic_rates_the_expert_higher():
    cfg = chain_cfg(obs_dim=6, bc_weight=1.0, bc_q_filter=True)
    agent = SACQAgent(cfg)
    rng = np.random.default_rng(0)
    batch = _expert_replay(cfg, 3, 0.9, rng).sample(8, 4, rng)
    logp = torch.log_softmax(torch.zeros(8, 4, K, N_ACTIONS), -1)  # a uniform policy
    q_low = torch.zeros(8, 4, K, N_ACTIONS)
    q_low[..., 0] = 5.0  # the critic prefers action 0: the expert's 3 is below the policy's value
    assert float(agent._demo_term(logp, q_low, batch, 8)) == 0.0
    q_high = torch.zeros(8, 4, K, N_ACTIONS)
    q_high[..., 3] = 5.0
    assert float(agent._demo_term(logp, q_high, batch, 8)) == pytest.approx(np.log(N_ACTIONS), rel=1e-5)


def test_rewards_outside_0_1_are_refused_with_the_step():
    from skillgraph.sacq.collect import EnvContractError, step_rewards

    assert step_rewards({"rewards": [0, 1]}, 2, 3).tolist() == [0.0, 1.0]
    with pytest.raises(EnvContractError, match=r"env step 7: .*outside \[0, 1\]"):
        step_rewards({"rewards": [0, 2]}, 2, 7)


@pytest.mark.slow  # trains for tens of seconds
def test_auxiliary_intentions_carry_sac_q_to_the_main_reward_where_main_only_fails(tmp_path):
    results = {}
    for method in ("sac-q", "main-only"):
        s = train_sacq(chain_cfg(method=method), lambda: ChainEnv(), 1500, tmp_path / method, eval_every=10_000,
                       eval_episodes=10, progress=False)
        results[method] = s["final_eval"]["results"]
    assert results["sac-q"]["stack"]["success_rate"] >= 0.8, results
    assert results["sac-q"]["reach"]["success_rate"] >= 0.8, results
    assert results["main-only"]["stack"]["success_rate"] <= 0.2, results
    assert set(results["main-only"]) == {"stack"}  # main-only trains and evaluates the main head only


# -- Training loop ---------------------------------------------------------------------------
@pytest.mark.slow  # a training run
def test_train_sacq_writes_logs_curve_and_a_loadable_checkpoint(tmp_path):
    cfg = chain_cfg(method="sac-u", learning_starts=60)
    train_sacq(cfg, lambda: ChainEnv(), 200, tmp_path, eval_every=100, eval_episodes=2, progress=False)
    for name in ("log.csv", "eval.csv", "summary.json", "curve.png", "agent/weights.pt", "agent/config.json",
                 "agent/scheduler.json"):
        assert (tmp_path / name).stat().st_size > 0, name
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["env_steps"] == 200 and summary["episodes"] == 10 and summary["seed"] == 0
    assert summary["actions_per_s"] > 0 and summary["stopped"] is None and "numpy" in summary["versions"]
    assert [e["env_steps"] for e in [summary["final_eval"]]] == [200]
    assert len((tmp_path / "log.csv").read_text().splitlines()) == 11
    assert len((tmp_path / "eval.csv").read_text().splitlines()) == 1 + 3 * K  # evals at 0, 100, 200
    agent, sched = load_checkpoint(tmp_path / "agent", expect=cfg)
    assert agent.updates == summary["updates"] > 0 and sched.kind == "uniform"


def _rows(path: Path) -> list[list[str]]:
    """A training CSV without its wall-clock column (the only thing a resumed run may change)."""
    rows = [r.split(",") for r in path.read_text().splitlines()]
    wall = rows[0].index("wall_s")
    return [r[:wall] + r[wall + 1:] for r in rows]


def test_a_resumed_run_equals_one_that_was_never_stopped(tmp_path):
    cfg = chain_cfg(method="sac-q", learning_starts=60)
    kw = dict(eval_every=100, eval_episodes=2, progress=False, save_every=100)
    whole = train_sacq(cfg, lambda: ChainEnv(), 400, tmp_path / "whole", **kw)
    train_sacq(cfg, lambda: ChainEnv(), 200, tmp_path / "split", **kw)
    # what a run killed after its last checkpoint leaves behind: rows past it, to be done again
    with open(tmp_path / "split" / "log.csv", "a") as f:
        f.write("99,999,0,x,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0\n")
    resumed = train_sacq(cfg, lambda: ChainEnv(), 400, tmp_path / "split", resume=True, **kw)
    assert (resumed["env_steps"], resumed["episodes"], resumed["updates"]) == \
           (whole["env_steps"], whole["episodes"], whole["updates"]) == (400, 20, whole["updates"])
    for name in ("log.csv", "eval.csv"):
        assert _rows(tmp_path / "split" / name) == _rows(tmp_path / "whole" / name), name
    a = torch.load(tmp_path / "whole" / "agent" / "weights.pt", weights_only=True)
    b = torch.load(tmp_path / "split" / "agent" / "weights.pt", weights_only=True)
    for part in ("actor", "critic"):
        for key, value in a[part].items():
            assert torch.equal(value, b[part][key]), (part, key)
    assert resumed["final_eval"] == whole["final_eval"]
    # the rate and wall time are each process's own: the resumed one collected 200 of the 400
    assert whole["resumed_at"] == 0 and resumed["resumed_at"] == 200 and resumed["actions_per_s"] > 0
    again = train_sacq(cfg, lambda: ChainEnv(), 400, tmp_path / "split", resume=True, **kw)
    assert again["resumed_at"] == 400 and again["actions_per_s"] is None  # nothing collected: no rate
    # refused: other settings, or nothing to resume from
    with pytest.raises(SkillgraphError, match="other settings.*gamma"):
        train_sacq(chain_cfg(method="sac-q", learning_starts=60, gamma=0.5), lambda: ChainEnv(), 500,
                   tmp_path / "split", resume=True, **kw)
    with pytest.raises(SkillgraphError, match="no readable"):
        train_sacq(cfg, lambda: ChainEnv(), 100, tmp_path / "fresh", resume=True, **kw)


def test_a_run_killed_while_saving_resumes_from_a_whole_checkpoint(tmp_path, monkeypatch):
    """The resume checkpoint is one unit: a kill in the middle of writing one leaves the
    previous checkpoint whole (agent, replay and counters of the same moment), and the resumed
    run still equals one that was never stopped."""
    cfg = chain_cfg(method="sac-q", learning_starts=60)
    kw = dict(eval_every=100, eval_episodes=2, progress=False, save_every=100)
    whole = train_sacq(cfg, lambda: ChainEnv(), 400, tmp_path / "whole", **kw)
    calls = {"n": 0}
    real_save = TrajectoryReplay.save

    def dies_on_the_third_save(self, path):
        calls["n"] += 1
        if calls["n"] == 3:  # the third checkpoint: its agent is written, then the process "dies"
            raise KeyboardInterrupt
        return real_save(self, path)

    monkeypatch.setattr(TrajectoryReplay, "save", dies_on_the_third_save)
    with pytest.raises(KeyboardInterrupt):
        train_sacq(cfg, lambda: ChainEnv(), 400, tmp_path / "killed", **kw)
    monkeypatch.setattr(TrajectoryReplay, "save", real_save)
    state = json.loads((tmp_path / "killed" / "resume" / "state.json").read_text())
    assert state["env_steps"] == 200, "the last whole checkpoint is the second one"
    assert (tmp_path / "killed" / "resume" / "agent" / "weights.pt").is_file()
    resumed = train_sacq(cfg, lambda: ChainEnv(), 400, tmp_path / "killed", resume=True, **kw)
    assert (resumed["env_steps"], resumed["updates"]) == (whole["env_steps"], whole["updates"])
    assert _rows(tmp_path / "killed" / "eval.csv") == _rows(tmp_path / "whole" / "eval.csv")
    # killed between the two renames: resume/ gone, resume.new/ complete -- found and used
    (tmp_path / "killed" / "resume").rename(tmp_path / "killed" / "resume.new")
    again = train_sacq(cfg, lambda: ChainEnv(), 500, tmp_path / "killed", resume=True, **kw)
    assert again["env_steps"] == 500 and not (tmp_path / "killed" / "resume.new").exists()


def test_replay_file_round_trip_and_a_corrupt_one_is_named(tmp_path):
    replay = TrajectoryReplay(50, 3, K, N_ACTIONS)
    rng = np.random.default_rng(0)
    states = rng.random((11, 3))
    replay.add_trajectory(states[:-1], rng.integers(0, N_ACTIONS, 10), np.full(10, 0.5), np.zeros((10, K)),
                          np.zeros(10, np.int64), np.zeros(10, bool), np.eye(10, dtype=bool)[9], states[1:])
    replay.save(tmp_path / "r.npz")
    back = TrajectoryReplay.load(tmp_path / "r.npz")
    assert (back.size, back.pos, back.trajectories, back.capacity) == (10, 10, 1, 50)
    np.testing.assert_array_equal(back.obs, replay.obs)
    (tmp_path / "bad.npz").write_bytes(b"not a zip")
    with pytest.raises(SkillgraphError, match="bad.npz"):
        TrajectoryReplay.load(tmp_path / "bad.npz")


@pytest.mark.slow  # a training run
def test_training_stops_on_nan_and_keeps_the_last_good_checkpoint(tmp_path):
    cfg = chain_cfg(learning_starts=40)
    s = train_sacq(cfg, lambda: ChainEnv(nan_after=130), 400, tmp_path, eval_every=60, eval_episodes=0,
                   progress=False)
    assert s["stopped"] and "NaN" in s["stopped"] and s["checkpoint_env_steps"] == 120
    meta = json.loads((tmp_path / "agent" / "config.json").read_text())
    assert meta["extra"]["env_steps"] == 120
    SACQAgent.load(tmp_path / "agent", expect=cfg)
    assert json.loads((tmp_path / "summary.json").read_text())["stopped"] == s["stopped"]


def _stack_env_available() -> bool:
    try:
        import sim_bridge.envs  # noqa: F401
        import sim_bridge.stacking.env  # noqa: F401
    except ImportError:
        return False
    return "skillgraph/Stack-v0" in gym.registry


@pytest.mark.skipif(not _stack_env_available(), reason="skillgraph/Stack-v0 is not registered yet")
@pytest.mark.slow  # trains for tens of seconds
def test_cli_trains_briefly_on_the_stacking_env(tmp_path):
    import argparse

    from sim_bridge.stacking.env import STATE_SIZE
    from skillgraph_cli.train_sacq import add_parser

    parser = argparse.ArgumentParser(prog="skillgraph-train")
    add_parser(parser.add_subparsers(dest="algorithm", required=True))

    def command(steps: int, *extra: str) -> list[str]:
        return ["sac-q", "--steps", str(steps), "--seed", "1", "--out", str(tmp_path / "run"), "--learning-starts",
                "120", "--eval-every", "100000", "--eval-episodes", "1", "--hidden", "32", "32", "--save-every",
                "120", "--no-progress", *extra]

    args = parser.parse_args(command(240))
    assert args.func(args) == 0
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["env_steps"] == 240 and summary["episodes"] == 2 and summary["updates"] > 0
    assert summary["config"]["obs_dim"] == STATE_SIZE and summary["env"] == "skillgraph/Stack-v0"
    assert set(summary["final_eval"]["results"]) == set(INTENTIONS)
    load_checkpoint(tmp_path / "run" / "agent")
    # A second run into the same folder is refused unless --overwrite.
    assert args.func(args) == 2
    # --resume continues it from its last checkpoint (240) to the new total; not with --overwrite.
    more = parser.parse_args(command(360, "--resume"))
    assert more.func(more) == 0
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["env_steps"] == 360 and summary["episodes"] == 3
    both = parser.parse_args(command(480, "--resume", "--overwrite"))
    assert both.func(both) == 2


def _walk_right(steps: int):
    """One recorded chain episode of ``steps`` steps right from 0 (a uniform behaviour policy)."""
    from skillgraph.sacq.bag import Trajectory

    obs = np.zeros((steps + 1, 8), np.float32)
    obs[np.arange(steps + 1), np.minimum(np.arange(steps + 1), 7)] = 1.0
    truncated = np.zeros(steps, bool)
    truncated[-1] = True
    return Trajectory(0, obs, np.zeros(steps, np.int64), np.full(steps, 1 / N_ACTIONS), np.zeros(steps, np.int64),
                      np.zeros((steps, K), np.float32), np.zeros(steps, bool), truncated)


def test_fewer_recorded_steps_than_one_batch_is_an_error_offline_and_a_warning_online(tmp_path, capsys,
                                                                                       monkeypatch):
    import skillgraph.sacq.bag as sacq_bag
    from skillgraph.sacq.train import train_sacq_from_bags
    from skillgraph_cli.train import main as train_main

    cfg, episode = chain_cfg(batch=8), _walk_right(5)
    with monkeypatch.context() as m:
        m.setattr(sacq_bag, "read_many", lambda bags, intentions, pool=None: ([episode], 0))
        with pytest.raises(SkillgraphError, match=r"the bags hold 5 recorded steps, fewer than one batch \(8 "
                                                  r"windows\): few-steps; record more episodes or give a smaller"):
            train_sacq_from_bags(cfg, [Path("few-steps")], 10, tmp_path / "offline", progress=False)
    assert not (tmp_path / "offline" / "agent").exists()
    # online, the recorded steps stay as few as they are: said once, and the run goes on
    s = train_sacq(cfg, lambda: ChainEnv(), 40, tmp_path / "online", eval_every=10_000, eval_episodes=0,
                   progress=False, demos=[episode], mix=1.0)
    err = capsys.readouterr().err
    assert err.count("warning:") == 1 and ("warning: the recorded episodes hold 5 steps, fewer than the 8 windows "
                                           "every update draws from them (--mix 1 of --batch 8)") in err, err
    assert s["env_steps"] == 40
    # the command, on a shipped bag of 12000 steps with a batch larger than that: one line, exit 2
    bag = Path(__file__).resolve().parents[2] / "recordings" / "demos_stack" / "expert_eps0.2_seed100000" / "bag"
    assert train_main(["sac-q", "--from-bags", str(bag), "--batch", "20000", "--steps", "1", "--no-progress",
                       "--out", str(tmp_path / "cli")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "the bags hold 12000 recorded steps, fewer than one batch (20000" in err, err


def test_the_demonstration_term_needs_demonstrations(tmp_path, capsys):
    from skillgraph_cli.train import main as train_main

    assert train_main(["sac-q", "--bc-weight", "1", "--steps", "10", "--out", str(tmp_path / "x")]) == 2
    assert "--bc-weight needs --from-bags" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


# -- Starts along the expert's trajectory -----------------------------------------------------
class ExpertChainEnv(ChainEnv):
    """ChainEnv whose reset may start after k actions of its expert (who steps right)."""

    supports_expert_resets = True

    def __init__(self, **kw) -> None:
        super().__init__(**kw)
        self.starts: list[int] = []

    def reset(self, *, seed=None, options=None):
        obs, info = super().reset(seed=seed)
        k = int((options or {}).get("expert_steps", 0))
        self.starts.append(k)
        self.x = min(self.length - 1, k)
        return self._obs(), info


def test_expert_starts_teach_the_main_head_alone_to_reach_the_end_from_the_plain_start(tmp_path):
    """main-only fails the chain from scratch (test above); with half of its training episodes
    started along the expert's path it learns the way from the plain start, where it is evaluated."""
    envs: list[ExpertChainEnv] = []

    def make() -> ExpertChainEnv:
        envs.append(ExpertChainEnv())
        return envs[-1]

    cfg = chain_cfg(method="main-only", expert_resets=0.5, expert_reset_steps=7)
    s = train_sacq(cfg, make, 1500, tmp_path, eval_every=10_000, eval_episodes=10, progress=False)
    assert s["final_eval"]["results"]["stack"]["success_rate"] >= 0.8, s["final_eval"]
    trained = [env for env in envs if any(env.starts)]
    assert len(trained) == 1  # the other envs (evaluation) start plainly
    train_starts = trained[0].starts
    assert 0 in train_starts and set(train_starts) - {0} <= set(range(1, 8)) and len(set(train_starts)) > 3
    with open(tmp_path / "log.csv", newline="") as f:
        logged = [int(row["expert_steps"]) for row in csv.DictReader(f)]
    assert [k for k in logged if k] == [k for k in train_starts if k]  # the env also serves plain resets
    assert s["train_success_rate_last_20"] is not None  # from the plain starts only


def test_expert_starts_off_draw_nothing_and_need_an_env_that_takes_them(tmp_path):
    rng = np.random.default_rng(3)
    before = rng.bit_generator.state
    assert draw_expert_steps(chain_cfg(), rng) == 0 and rng.bit_generator.state == before
    draws = [draw_expert_steps(chain_cfg(expert_resets=1.0), rng) for _ in range(200)]
    assert min(draws) == 1 and max(draws) == 10  # default: up to half the horizon of 20
    with pytest.raises(EnvContractError, match="expert resets need an env whose reset takes options"):
        train_sacq(chain_cfg(expert_resets=0.5), lambda: ChainEnv(), 40, tmp_path, eval_episodes=0, progress=False)
    for bad, says in (({"expert_resets": 1.5}, "expert_resets must be a fraction in"),
                      ({"expert_reset_steps": -1}, "expert_reset_steps must be >= 0")):
        with pytest.raises(ValueError, match=says):
            chain_cfg(**bad)


def test_the_cli_refuses_expert_starts_out_of_range(tmp_path, capsys):
    from skillgraph_cli.train import main as train_main

    assert train_main(["sac-q", "--expert-resets", "2", "--steps", "10", "--out", str(tmp_path / "x")]) == 2
    assert "expert_resets must be a fraction in [0, 1]" in capsys.readouterr().err


def test_per_intention_networks_share_nothing_between_intentions():
    """With torso="per-intention" a gradient through one intention's output reaches only that
    intention's own weights; the shared torso carries it to every intention's features."""
    obs = torch.randn(5, 8)
    for torso, others_move in (("per-intention", False), ("shared", True)):
        agent = SACQAgent(chain_cfg(torso=torso))
        out = agent.actor(obs)
        assert out.shape == (5, len(INTENTIONS), N_ACTIONS)
        out[:, 0].sum().backward()
        before = agent.actor(obs).detach().clone()
        with torch.no_grad():
            for p in agent.actor.parameters():
                if p.grad is not None:
                    p -= 0.1 * p.grad
        after = agent.actor(obs).detach()
        assert not torch.allclose(after[:, 0], before[:, 0])
        assert (not torch.allclose(after[:, 1:], before[:, 1:])) == others_move, torso
    with pytest.raises(ValueError, match="torso must be one of shared, per-intention"):
        chain_cfg(torso="split")


@pytest.mark.slow  # a training run
def test_per_intention_networks_learn_the_chain_and_round_trip_a_checkpoint(tmp_path):
    cfg = chain_cfg(method="sac-q", torso="per-intention")
    s = train_sacq(cfg, lambda: ChainEnv(), 1500, tmp_path, eval_every=10_000, eval_episodes=10, progress=False)
    assert s["final_eval"]["results"]["stack"]["success_rate"] >= 0.8, s["final_eval"]
    agent, _ = load_checkpoint(tmp_path / "agent", expect=cfg)
    assert isinstance(agent.actor, type(SACQAgent(cfg).actor)) and agent.cfg.torso == "per-intention"


def test_a_fixed_schedule_of_heads_runs_each_for_its_steps_and_bad_items_are_named(tmp_path, capsys, monkeypatch):
    from sim_bridge.stacking.env import STATE_SIZE
    from skillgraph_cli import sacq_eval

    SACQAgent(SACQConfig(obs_dim=STATE_SIZE, hidden=(16, 16), head_hidden=8)).save(tmp_path / "agent")
    heads, act = [], SACQAgent.act

    def counting_act(self, obs, intention, rng, greedy=False):
        heads.append(intention)
        return act(self, obs, intention, rng, greedy)

    monkeypatch.setattr(SACQAgent, "act", counting_act)
    out = tmp_path / "eval"
    assert sacq_eval.main([str(tmp_path / "agent"), "--schedule", "reach:3", "stack:2", "--episodes", "2",
                           "--first-seed", "800000", "--out", str(out)]) == 0
    reach, stack = INTENTIONS.index("reach"), INTENTIONS.index("stack")
    assert heads == [reach] * 3 + [stack] * 2 + [reach] * 3 + [stack] * 2 + ([reach] * 3 + [stack] * 2) * 2
    doc = json.loads((out / "results.json").read_text())
    assert doc["protocol"]["schedule"] == ["reach:3", "stack:2"]
    for mode in ("greedy", "sampled"):
        fired = doc["results"][0]["modes"][mode]["fired"]
        assert set(fired) == set(INTENTIONS) and all(0.0 <= v <= 1.0 for v in fired.values())
    for bad, why in ((["hover:x"], "steps must be an integer"), (["grasp:3"], "'grasp' is not an intention"),
                     (["stack:0"], "steps must be an integer >= 1")):
        assert sacq_eval.main([str(tmp_path / "agent"), "--schedule", *bad, "--episodes", "1"]) == 2
        assert why in capsys.readouterr().err


def test_a_shipped_agent_acts_like_its_run_but_refuses_to_train(tmp_path, capsys):
    from skillgraph.sacq.scheduler import make_scheduler
    from skillgraph.sacq.train import save_checkpoint
    from skillgraph_cli.sacq_ship import main as ship_main

    cfg = chain_cfg(obs_dim=6)
    rng = np.random.default_rng(8)
    agent = SACQAgent(cfg)
    rp = _filled_replay(cfg, rng)
    for _ in range(3):
        agent.update(rp.sample(8, 8, rng))
    run = tmp_path / "run"
    scheduler = make_scheduler(cfg.method, cfg.xi, cfg.horizon, cfg.eta, cfg.scheduler_lr, cfg.gamma,
                               intentions=cfg.intentions, main=cfg.main_intention)
    save_checkpoint(agent, scheduler, run / "agent", {"env_id": "x"})
    (run / "summary.json").write_text('{"env_steps": 3}\n')
    assert ship_main([str(run), "--out", str(tmp_path / "shipped")]) == 0
    shipped, scheduler = load_checkpoint(tmp_path / "shipped" / "agent")
    assert shipped.acting_only and scheduler is not None
    assert SACQAgent.read_config(tmp_path / "shipped" / "agent")[1]["extra"] == {"env_id": "x"}
    assert shipped.cfg == agent.cfg
    obs = rng.normal(size=6)
    for k in range(len(cfg.intentions)):
        assert np.array_equal(shipped.probabilities(obs, k), agent.probabilities(obs, k))
    full, small = ((run / "agent" / "weights.pt").stat().st_size,
                   (tmp_path / "shipped" / "agent" / "weights.pt").stat().st_size)
    assert small < full / 3
    assert json.loads((tmp_path / "shipped" / "training_summary.json").read_text()) == {"env_steps": 3}
    with pytest.raises(CheckpointError, match="acting only"):
        shipped.update(rp.sample(8, 8, rng))
    assert ship_main([str(tmp_path / "shipped"), "--out", str(tmp_path / "again")]) == 2
    assert "already an acting-only agent" in capsys.readouterr().err
    assert ship_main([str(tmp_path / "nothing"), "--out", str(tmp_path / "again")]) == 2
    assert "no config.json" in capsys.readouterr().err
