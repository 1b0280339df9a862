"""Learning from recorded episodes of other policies: the epsilon-soft expert, Retrace on mixed
data, and the trainer's --mix (issue 14).

The claim to check: mixing episodes recorded under a different behaviour policy into the
replay needs no special case, because Retrace's c = lambda min(1, pi/b) with each step's
recorded b keeps the critic's operator a contraction towards Q^pi of the policy being
learned, whoever acted. The test runs the project's own ``retrace_targets`` on windows from
its own ``TrajectoryReplay``, filled with episodes of two behaviour policies (an
epsilon-soft "expert" and a uniform one), and compares with Q^pi solved exactly.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from sim_bridge.stacking.expert import EpsilonSoftExpert, StackExpert
from skillgraph.sacq.bag import Trajectory
from skillgraph.sacq.retrace import retrace_targets
from skillgraph.sacq.train import check_mix, demo_replay
from skillgraph.sacq.trajectory_replay import TrajectoryReplay, concat_batches

# A chain MDP: states 0..S-1, action 1 moves right, action 0 moves left; reward 1 in the
# last state; a fixed horizon. The target policy pi prefers "left", the expert goes right:
# the recorded behaviour is far from pi, which is what the trace cut must handle.
S, A, GAMMA, LAM, HORIZON = 6, 2, 0.9, 1.0, 12
PI = np.tile([0.7, 0.3], (S, 1))  # pi(a|s)


def _next_state(s: int, a: int) -> int:
    return min(S - 1, s + 1) if a == 1 else max(0, s - 1)


def _reward(s: int, a: int) -> float:
    return 1.0 if _next_state(s, a) == S - 1 else 0.0


def _q_pi() -> np.ndarray:
    """Q^pi of the infinite-horizon chain (bootstrapping never stops), by a linear solve."""
    n = S * A
    P = np.zeros((n, n))
    r = np.zeros(n)
    for s in range(S):
        for a in range(A):
            s2 = _next_state(s, a)
            r[s * A + a] = _reward(s, a)
            for a2 in range(A):
                P[s * A + a, s2 * A + a2] = PI[s2, a2]
    return np.linalg.solve(np.eye(n) - GAMMA * P, r).reshape(S, A)


def _episodes(behaviour: np.ndarray, n: int, rng: np.random.Generator) -> list[Trajectory]:
    """``n`` episodes under ``behaviour`` (S, A), b(a|s) recorded; truncated at HORIZON."""
    out = []
    for ep in range(n):
        s = int(rng.integers(S))
        obs, actions, b, rewards = [s], [], [], []
        for _ in range(HORIZON):
            a = int(rng.choice(A, p=behaviour[s]))
            actions.append(a)
            b.append(behaviour[s, a])
            rewards.append([_reward(s, a)])
            s = _next_state(s, a)
            obs.append(s)
        trunc = np.zeros(HORIZON, bool)
        trunc[-1] = True
        out.append(Trajectory(ep, np.asarray(obs, np.float32)[:, None], np.asarray(actions), np.asarray(b),
                              np.zeros(HORIZON, np.int64), np.asarray(rewards, np.float32),
                              np.zeros(HORIZON, bool), trunc))
    return out


def _sweep(q: np.ndarray, batch, use_recorded_b: bool) -> np.ndarray:
    """One application of the sampled Retrace operator: every (s, a) gets the mean target of the
    windows starting there (windows that cannot bootstrap past truncation do, as in training)."""
    s = batch.obs[..., 0].astype(int)
    a = batch.actions
    s2 = batch.next_obs[..., 0].astype(int)
    q_taken = torch.tensor(q[s, a])[..., None]
    v_next = torch.tensor((PI[s2] * q[s2]).sum(-1))[..., None]
    pi_taken = torch.tensor(PI[s, a])[..., None]
    b = torch.tensor(batch.behaviour_probs if use_recorded_b else PI[s, a], dtype=torch.float64)
    targets = retrace_targets(q_taken, v_next, torch.tensor(batch.rewards, dtype=torch.float64), pi_taken, b,
                              torch.tensor(batch.terminated), torch.tensor(batch.mask), GAMMA, LAM)[:, 0, 0].numpy()
    new = q.copy()
    for si in range(S):
        for ai in range(A):
            sel = (s[:, 0] == si) & (a[:, 0] == ai)
            if sel.any():
                new[si, ai] = targets[sel].mean()
    return new


@pytest.fixture(scope="module")
def mixed_windows():
    rng = np.random.default_rng(0)
    expert = np.tile([0.05, 0.95], (S, 1))  # epsilon-soft "always right", b recorded
    uniform = np.full((S, A), 0.5)
    trajectories = _episodes(expert, 300, rng) + _episodes(uniform, 100, rng)
    replay = TrajectoryReplay(sum(len(t) for t in trajectories), 1, 1, A)
    for t in trajectories:
        replay.add_trajectory(t.obs[:-1], t.actions, t.behaviour_probs, t.rewards, t.intentions, t.terminated,
                              np.zeros(len(t), bool), t.obs[1:])  # never truncated: bootstrap everywhere
    return replay.sample(20_000, 8, np.random.default_rng(1))


def test_retrace_on_mixed_behaviour_data_contracts_to_q_pi(mixed_windows):
    q_pi = _q_pi()
    q = np.random.default_rng(2).uniform(0, 10, size=(S, A))  # far from Q^pi
    errors = [np.abs(q - q_pi).max()]
    for _ in range(60):
        q = _sweep(q, mixed_windows, use_recorded_b=True)
        errors.append(np.abs(q - q_pi).max())
    # A gamma-contraction every sweep (Munos et al. 2016, Theorem 1), on the sampled windows...
    ratios = np.array(errors[1:11]) / np.array(errors[:10])
    assert (ratios <= GAMMA + 1e-9).all(), ratios
    # ... and its fixed point is Q^pi of the learned policy, not of the policies that acted.
    assert errors[-1] < 1e-6, errors[-1]


def test_ignoring_the_recorded_b_loses_the_contraction(mixed_windows):
    """The same data with b taken as pi (the "on-policy" trace c = lambda): the expert's
    actions, rare under pi, keep their full trace and the operator expands."""
    q_pi = _q_pi()
    q = np.random.default_rng(2).uniform(0, 10, size=(S, A))
    errors = [np.abs(q - q_pi).max()]
    for _ in range(10):
        q = _sweep(q, mixed_windows, use_recorded_b=False)
        errors.append(np.abs(q - q_pi).max())
    ratios = np.array(errors[1:]) / np.array(errors[:-1])
    assert ratios.max() > GAMMA + 0.01, ratios  # slower than gamma at least once: the guarantee is gone


def test_epsilon_soft_expert_reports_the_probability_of_what_it_did():
    expert = StackExpert()
    policy = EpsilonSoftExpert(expert, 0.2)
    obs = np.zeros(29)
    obs[12] = 0.08  # open gripper, cubes at the origin: the expert moves or descends
    best = expert.act(obs)
    probs = policy.probs(obs)
    assert probs.sum() == pytest.approx(1.0)
    assert probs[best] == pytest.approx(0.8 + 0.2 / 8)
    rng = np.random.default_rng(0)
    draws = [policy.act(obs, rng) for _ in range(4000)]
    for action, b in draws[:50]:
        assert b == pytest.approx(probs[action])
    share = np.mean([a == best for a, _ in draws])
    assert share == pytest.approx(0.825, abs=0.03)
    assert EpsilonSoftExpert(expert, 0.0).act(obs, rng) == (best, 1.0)
    with pytest.raises(ValueError, match="epsilon"):
        EpsilonSoftExpert(expert, 1.5)


def test_mix_fraction_is_checked_and_batches_concatenate():
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        check_mix(1.5, [object()])
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        check_mix(-0.1, [object()])
    with pytest.raises(ValueError, match="from-bags"):
        check_mix(0.3, None)
    assert check_mix(0.0, None) == 0.0
    rng = np.random.default_rng(0)
    trajectories = _episodes(np.full((S, A), 0.5), 5, rng)
    from skillgraph.sacq.agent import SACQConfig

    cfg = SACQConfig(obs_dim=1, n_actions=A, intentions=("stack",), main_intention="stack")
    replay = demo_replay(trajectories, cfg)
    assert len(replay) == 5 * HORIZON
    a, b = replay.sample(3, 4, rng), replay.sample(5, 4, rng)
    both = concat_batches(a, b)
    assert both.obs.shape == (8, 4, 1) and both.mask.shape == (8, 4)
    np.testing.assert_array_equal(both.actions[3:], b.actions)
    with pytest.raises(Exception, match="observations"):
        demo_replay(trajectories, SACQConfig(obs_dim=3, n_actions=A, intentions=("stack",), main_intention="stack"))


def test_gif_from_a_bag_image_topic(tmp_path):
    from PIL import Image as PILImage

    from msgs_py import convert, qos
    from msgs_py import topics as T
    from skillgraph.bags.rosbag import BagWriter
    from skillgraph.errors import BagError
    from skillgraph.views.gif import write_gif
    from skillgraph_cli.bag import main as bag_main

    bag = tmp_path / "bag"
    with BagWriter(bag) as w:
        w.add_topic(T.STATIC_IMAGE, T.TOPIC_TYPES[T.STATIC_IMAGE], qos.offered_qos(T.STATIC_IMAGE))
        for i in range(6):
            img = np.zeros((8, 10, 3), np.uint8)
            img[:, i] = (255, 0, 0)  # a red column that moves: every frame differs
            w.write(T.STATIC_IMAGE, 1000 + i, convert.to_cdr(convert.image_to_msg(img, 1000 + i, "static_camera")))
    out = tmp_path / "run.gif"
    assert write_gif(bag, T.STATIC_IMAGE, out, fps=5, every=2) == 3
    gif = PILImage.open(out)
    assert gif.size == (10, 8) and gif.n_frames == 3
    first = np.asarray(gif.convert("RGB"))
    assert tuple(first[0, 0]) == (255, 0, 0) and tuple(first[0, 1]) == (0, 0, 0)  # rgb8 order kept
    with pytest.raises(BagError, match="no messages on /nope"):
        write_gif(bag, "/nope", out)
    assert bag_main(["gif", str(bag), "--out", str(tmp_path / "cli.gif"), "--fps", "0"]) == 2
    assert bag_main(["gif", str(bag), "--out", str(tmp_path / "cli.gif")]) == 0
