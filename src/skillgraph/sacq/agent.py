"""SAC-Q / SAC-U (Scheduled Auxiliary Control, Riedmiller et al. 2018) for discrete actions,
CleanRL-style: one readable file, every hyperparameter in ``SACQConfig``.

With the fixes of the assembly report (section 5.1):

* actor: maximise E_{a~pi_T}[Q_T(s, a) - alpha log pi_T(a|s)] with alpha >= 0 (the
  entropy term with the corrected sign). With 8 discrete actions the expectation is
  exact: loss = sum_T E_s sum_a pi_T(a|s) (alpha log pi_T(a|s) - Q_T(s, a)).
* critic: Retrace with the original delta (E_pi Q at s_{j+1}; see ``skillgraph.sacq.retrace``),
  windows of ``n_steps`` from a random start in a random stored trajectory.
* scheduler: constant learning rate (``skillgraph.sacq.scheduler``).

Networks: the actor is a shared torso with one categorical head per intention; the critic
(twin by default, each with its own torso) gives Q_T(s, .) for all actions of every
intention at once, so E_pi Q is a dot product, not a sample. Every intention's critic is
trained on every stored trajectory, whichever intention acted (off-policy, as SAC-X); its
Retrace traces use that intention's policy pi_T against the stored behaviour probability b.
The targets use the target critic (min over the twins) and the current policy. The N
steps of a window and the next state of its last step go through each network in one
pass (``window_states``), so a window costs N+1 rows, not 2N. Observations are
standardised with statistics fixed from the random warm-up data (``obs_norm``).

The "main-only" method trains the main intention's heads only (a plain sparse-reward
agent); "sac-q" and "sac-u" train all of them and differ by the scheduler.

Checkpoints: a folder with ``weights.pt`` (tensors and optimiser state only, written by
``torch.save`` and read back with ``torch.load(weights_only=True)``: no code is unpickled)
and ``config.json`` beside it (config, seed, versions, update count); the observation
normaliser travels in ``weights.pt``. A checkpoint whose
architecture differs (obs_dim, actions, intentions, layer sizes) is refused with
``CheckpointError`` naming the field. Any non-finite loss raises ``NonFiniteError`` before
the optimiser step it would corrupt.
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from skillgraph.jsonfile import read_json
from skillgraph.rl.replay import NonFiniteError
from skillgraph.rl.sac import CheckpointError, freeze_as_target
from skillgraph.rl.weights import require_finite
from skillgraph.sacq.retrace import retrace_targets, retrace_targets_affine
from skillgraph.sacq.trajectory_replay import EXPERT_PROBABILITY_MIN, WindowBatch
from skillgraph.sacq.update_stats import UpdateStats
from skillgraph.seeding import check_seed, versions
from skillgraph.wire.intentions import INTENTIONS, MAIN_INTENTION, N_ACTIONS, IntentionError

CHECKPOINT_FORMAT = "skillgraph-sac-q"
# Floor of the normaliser's std: a feature that barely moved during warm-up (a resting
# box's height) must not turn a later 5 cm lift into an input of thousands.
OBS_STD_MIN = 0.01
OBS_CLIP = 10.0
METHODS = ("sac-q", "sac-u", "main-only")
TORSOS = ("shared", "per-intention")
# Fields that shape the networks: a checkpoint differing in any of them cannot be loaded.
ARCHITECTURE = ("obs_dim", "n_actions", "intentions", "hidden", "head_hidden", "torso", "twin")


@dataclass
class SACQConfig:
    obs_dim: int
    n_actions: int = N_ACTIONS
    intentions: tuple[str, ...] = INTENTIONS
    main_intention: str = MAIN_INTENTION
    hidden: tuple[int, ...] = (128, 128)  # shared torso (actor; each critic has its own)
    head_hidden: int = 32  # per-intention hidden layer in each head (0: linear heads)
    twin: bool = True  # two critics, min in targets and in the actor's objective
    # "shared": one torso, one head per intention (SAC-X's networks); "per-intention": every
    # intention its own network of the same layers (torso, then head), nothing shared.
    torso: str = "shared"
    lr_actor: float = 3e-4
    lr_critic: float = 3e-4
    # 0.98: an effective horizon of ~50 actions covers a segment of xi=40 and the ~30-60
    # actions a stack takes; the report's 0.993 (~140) suits its longer episodes but, with
    # 0/1 rewards that fire every step a condition holds, makes Q ~ 1/(1-gamma) = 140 large.
    gamma: float = 0.98
    retrace_lambda: float = 0.95
    n_steps: int = 8  # Retrace window
    batch: int = 32  # windows per update (32 x 8 = 256 steps)
    alpha: float = 0.05  # fixed entropy weight, >= 0 (max entropy of 8 actions: log 8 = 2.08)
    tau: float = 0.005  # Polyak step of the target critic per update ...
    target_period: int = 0  # ... or, if > 0, a hard copy every target_period updates instead
    grad_clip: float = 10.0  # max gradient norm per network (0: off)
    # Clamp the Retrace targets to [0, 1 / (1 - gamma)], the range of any return of 0/1
    # rewards. Early it lifts a random critic's negative targets to 0, later it holds Q
    # down: on the gear assembly (19 heads, 300-step episodes) online Q grew to 3.7x that
    # bound by 100K actions without it.
    clip_targets: bool = True
    # Conservative Q-learning (Kumar et al. 2020, discrete form): the critic's loss adds
    # cql x (logsumexp_a Q(s, a) - Q(s, a_taken)) per intention, pushing down the actions the
    # data never took. 0: off (SAC-Q as published). On the gear assembly's demonstrations the
    # plain critic valued the expert's early states at 58-75 for lifting spacer a, where the
    # expert's own discounted lift return is 6.8 and the greedy head never lifts.
    cql: float = 0.0
    # A supervised term on the demonstrations (DQfD / Nair et al. 2018): the actor's loss adds
    # bc_weight x the main head's cross-entropy to the expert's own actions (b > 1/2) in the
    # windows drawn from the recorded episodes. With bc_q_filter only where the critic rates
    # the expert's action at least as high as the head's policy (the Q-filter), so the term
    # fades where the learner already does better. 0: off (SAC-Q as published).
    bc_weight: float = 0.0
    bc_q_filter: bool = False
    # Standardise observations with the mean/std of the random warm-up data (fixed after
    # that, saved with the weights): the stacking state mixes radians with centimetre
    # offsets, and the offsets that matter would otherwise be tiny inputs.
    obs_norm: bool = True
    # The faster update: the actor's gradient pass over the N states of a window only (its
    # last next-state without gradient) and Retrace as an affine scan. The same losses;
    # the updates equal the published path's up to float rounding, not bit for bit. False:
    # SAC-Q as published.
    fast_update: bool = False
    seed: int = 0
    method: str = "sac-q"
    # Scheduler and collection (used by skillgraph.sacq.train; saved with the agent).
    xi: int = 40  # steps per scheduled intention: 3 scheduling points in a 120-step episode
    eta: float = 1.0  # Boltzmann temperature of the SAC-Q scheduler
    scheduler_lr: float = 0.1  # constant step of the scheduler's Monte-Carlo table
    horizon: int = 120  # env steps per episode (the scheduler's H = ceil(horizon / xi))
    update_every: int = 2  # env steps between update rounds ...
    updates_per_round: int = 1  # ... of this many updates: update-to-data ratio 1/2
    learning_starts: int = 2000  # stored steps before updates begin (random actions before)
    buffer_size: int = 300_000  # steps
    eval_greedy: bool = False  # evaluation acts by sampling each head (True: argmax)
    # Starts along the expert's trajectory (Nair et al. 2018's demonstration resets): this
    # fraction of training episodes begins after the scene's scripted expert acted k times,
    # k uniform in 1..expert_reset_steps (0: half the horizon), so the late phases of a long
    # task are practised from the first episodes. 0: off (SAC-Q as published).
    expert_resets: float = 0.0
    expert_reset_steps: int = 0
    extra: dict[str, Any] = field(default_factory=dict)  # free-form provenance saved with checkpoints

    def __post_init__(self) -> None:
        self.hidden = tuple(int(h) for h in self.hidden)
        self.intentions = tuple(self.intentions)
        self.seed = check_seed(self.seed, "SACQConfig.seed")
        if self.method not in METHODS:
            raise ValueError(f"method must be one of {', '.join(METHODS)}, got {self.method!r}")
        if self.main_intention not in self.intentions:
            raise IntentionError(f"main intention {self.main_intention!r} is not one of {self.intentions}")
        if self.obs_dim < 1 or self.n_actions < 2 or not self.hidden or min(self.hidden) < 1:
            raise ValueError(f"obs_dim >= 1, n_actions >= 2 and hidden sizes >= 1 needed, got obs_dim="
                             f"{self.obs_dim}, n_actions={self.n_actions}, hidden={self.hidden}")
        if not (self.alpha >= 0 and np.isfinite(self.alpha)):
            raise ValueError(f"alpha must be a finite number >= 0 (the entropy bonus weight), got {self.alpha}")
        if not 0 <= self.gamma < 1 or not 0 <= self.retrace_lambda <= 1:
            raise ValueError(f"gamma must be in [0, 1) and retrace_lambda in [0, 1], got {self.gamma}, "
                             f"{self.retrace_lambda}")
        if min(self.n_steps, self.batch, self.xi, self.horizon, self.update_every, self.updates_per_round) < 1:
            raise ValueError("n_steps, batch, xi, horizon, update_every and updates_per_round must be >= 1")
        if not 0 < self.tau <= 1:
            raise ValueError(f"tau must be in (0, 1], got {self.tau}")
        if not (self.bc_weight >= 0 and np.isfinite(self.bc_weight)):
            raise ValueError(f"bc_weight must be a finite number >= 0 (the demonstration term's weight), "
                             f"got {self.bc_weight}")
        if self.torso not in TORSOS:
            raise ValueError(f"torso must be one of {', '.join(TORSOS)}, got {self.torso!r}")
        if not 0 <= self.expert_resets <= 1:
            raise ValueError(f"expert_resets must be a fraction in [0, 1] (of the episodes), got {self.expert_resets}")
        if self.expert_reset_steps < 0:
            raise ValueError(f"expert_reset_steps must be >= 0 (0: half the horizon), got {self.expert_reset_steps}")
        if not (self.cql >= 0 and np.isfinite(self.cql)):
            raise ValueError(f"cql must be a finite number >= 0 (the conservative term's weight), got {self.cql}")

    @property
    def main_index(self) -> int:
        return self.intentions.index(self.main_intention)

    @property
    def trained_intentions(self) -> tuple[int, ...]:
        """Indices of the intentions whose heads learn (only the main one for main-only)."""
        return (self.main_index,) if self.method == "main-only" else tuple(range(len(self.intentions)))

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        d["hidden"] = list(self.hidden)
        d["intentions"] = list(self.intentions)
        return d

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> SACQConfig:
        known = {k: v for k, v in d.items() if k in cls.__dataclass_fields__}
        known.setdefault("clip_targets", False)  # saved before the clamp existed: those runs had none
        known.setdefault("cql", 0.0)
        return cls(**known)


def mlp(sizes: list[int]) -> nn.Sequential:
    """Linear layers with ReLU between them and after the last (a torso)."""
    layers: list[nn.Module] = []
    for i in range(len(sizes) - 1):
        layers += [nn.Linear(sizes[i], sizes[i + 1]), nn.ReLU()]
    return nn.Sequential(*layers)


class MultiHead(nn.Module):
    """K independent heads (Linear-ReLU-Linear, or one Linear) on one shared feature vector:
    (B, F) -> (B, K, out). Computed as two dense matmuls, not K small ones: the K first
    layers read the same input, so they are one Linear(F, K*hidden); the K second layers
    are one block-diagonal (K*hidden, K*out) matrix whose off-diagonal blocks are held at
    zero by a fixed mask (they get no gradient). On one CPU core this is several times
    faster than einsum/bmm over a head axis."""

    second: nn.Parameter | None
    block_mask: torch.Tensor  # a buffer (register_buffer), when there is a second layer

    def __init__(self, k: int, features: int, hidden: int, out: int) -> None:
        super().__init__()
        self.k, self.out = k, out
        if hidden <= 0:
            self.first = nn.Linear(features, k * out)
            self.second = None
            return
        self.first = nn.Linear(features, k * hidden)
        bound = 1.0 / np.sqrt(hidden)  # nn.Linear's default init, per head
        mask = torch.block_diag(*[torch.ones(hidden, out)] * k)  # type: ignore[no-untyped-call]  # unannotated in torch
        self.register_buffer("block_mask", mask, persistent=False)
        self.second = nn.Parameter(torch.empty(k * hidden, k * out).uniform_(-bound, bound) * mask)
        self.second_bias = nn.Parameter(torch.empty(k * out).uniform_(-bound, bound))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h: torch.Tensor = self.first(x)
        if self.second is not None:
            h = torch.addmm(self.second_bias, F.relu(h), self.second * self.block_mask)
        return h.view(-1, self.k, self.out)


class StackedLinear(nn.Module):
    """K independent Linear layers on K inputs in one batched matmul: (K, B, in) -> (K, B, out)."""

    def __init__(self, k: int, fan_in: int, fan_out: int) -> None:
        super().__init__()
        bound = 1.0 / np.sqrt(fan_in)  # nn.Linear's default init, per network
        self.weight = nn.Parameter(torch.empty(k, fan_in, fan_out).uniform_(-bound, bound))
        self.bias = nn.Parameter(torch.empty(k, 1, fan_out).uniform_(-bound, bound))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.baddbmm(self.bias, x, self.weight)


class PerIntentionNet(nn.Module):
    """One whole network per intention (torso layers, head layer, output), nothing shared:
    (B, obs_dim) -> (B, K, n_actions), the K networks evaluated together."""

    def __init__(self, cfg: SACQConfig) -> None:
        super().__init__()
        self.k = len(cfg.intentions)
        sizes = [cfg.obs_dim, *cfg.hidden, *([cfg.head_hidden] if cfg.head_hidden > 0 else []), cfg.n_actions]
        self.layers = nn.ModuleList(StackedLinear(self.k, a, b) for a, b in zip(sizes[:-1], sizes[1:], strict=True))

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        h = obs.unsqueeze(0).expand(self.k, -1, -1)
        for i, layer in enumerate(self.layers):
            h = layer(h)
            if i < len(self.layers) - 1:
                h = F.relu(h)
        return h.transpose(0, 1)


def intention_net(cfg: SACQConfig) -> nn.Module:
    """The actor's or one critic's network, as ``cfg.torso`` says."""
    return PerIntentionNet(cfg) if cfg.torso == "per-intention" else IntentionNet(cfg)


class IntentionNet(nn.Module):
    """Shared torso + one head per intention: (B, obs_dim) -> (B, K, n_actions)."""

    def __init__(self, cfg: SACQConfig) -> None:
        super().__init__()
        self.torso = mlp([cfg.obs_dim, *cfg.hidden])
        self.heads = MultiHead(len(cfg.intentions), cfg.hidden[-1], cfg.head_hidden, cfg.n_actions)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        out: torch.Tensor = self.heads(self.torso(obs))
        return out


def min_over_critics(qs: list[torch.Tensor]) -> torch.Tensor:
    """The pessimistic estimate: the elementwise minimum of twin critics (one critic: itself)."""
    return torch.minimum(qs[0], qs[1]) if len(qs) == 2 else qs[0]


class Critic(nn.Module):
    """Q_T(s, .) of every intention T; twin critics as two independent nets."""

    def __init__(self, cfg: SACQConfig) -> None:
        super().__init__()
        self.nets = nn.ModuleList([intention_net(cfg) for _ in range(2 if cfg.twin else 1)])

    def forward(self, obs: torch.Tensor) -> list[torch.Tensor]:
        return [net(obs) for net in self.nets]

    def min_q(self, obs: torch.Tensor) -> torch.Tensor:
        return min_over_critics(self.forward(obs))


class SACQAgent:
    """``act`` for rollouts with one intention's head, ``update`` for one gradient step."""

    def __init__(self, cfg: SACQConfig) -> None:
        self.cfg = cfg
        torch.manual_seed(cfg.seed)
        self.actor = intention_net(cfg)
        self.critic = Critic(cfg)
        self.critic_target = freeze_as_target(Critic(cfg), self.critic)
        # fused: one kernel per step instead of a dozen small ops per tensor (~2.5x faster on CPU)
        self.opt_actor = torch.optim.Adam(self.actor.parameters(), lr=cfg.lr_actor, fused=True)
        self.opt_critic = torch.optim.Adam(self.critic.parameters(), lr=cfg.lr_critic, fused=True)
        # The parameter lists, gathered once: walking the modules for them on every update
        # (gradient clipping, the Polyak step) cost ~4 % of an update. Loading a checkpoint
        # copies into these same tensors, so the lists stay valid.
        self._actor_params: list[torch.Tensor] = list(self.actor.parameters())
        self._critic_params: list[torch.Tensor] = list(self.critic.parameters())
        self._target_params: list[torch.Tensor] = list(self.critic_target.parameters())
        # Per-intention loss weights: main-only trains the main heads alone.
        w = torch.zeros(len(cfg.intentions))
        w[list(cfg.trained_intentions)] = 1.0
        self.intention_weight = w
        self.obs_mean = torch.zeros(cfg.obs_dim)
        self.obs_std = torch.ones(cfg.obs_dim)
        self.updates = 0
        self.acting_only = False  # loaded from an acting-only folder: no critic, no optimiser state

    def fit_obs_normalizer(self, obs: np.ndarray) -> None:
        """Fix the observation standardisation to the mean/std of ``obs`` (N, obs_dim)."""
        o = np.asarray(obs, np.float64)
        if o.ndim != 2 or o.shape[1] != self.cfg.obs_dim or len(o) < 2:
            raise ValueError(f"fit_obs_normalizer needs (N >= 2, {self.cfg.obs_dim}) observations, got {o.shape}")
        if not np.isfinite(o).all():
            raise NonFiniteError("fit_obs_normalizer: observations have NaN/inf")
        self.obs_mean = torch.as_tensor(o.mean(0), dtype=torch.float32)
        self.obs_std = torch.as_tensor(np.maximum(o.std(0), OBS_STD_MIN), dtype=torch.float32)

    def normalize(self, obs: torch.Tensor) -> torch.Tensor:
        if not self.cfg.obs_norm:
            return obs
        return torch.clamp((obs - self.obs_mean) / self.obs_std, -OBS_CLIP, OBS_CLIP)

    def intention(self, intention: str | int) -> int:
        if isinstance(intention, str):
            if intention not in self.cfg.intentions:
                raise IntentionError(f"unknown intention {intention!r}: expected one of "
                                     f"{', '.join(self.cfg.intentions)}")
            return self.cfg.intentions.index(intention)
        if isinstance(intention, (int, np.integer)) and not isinstance(intention, bool) \
                and 0 <= int(intention) < len(self.cfg.intentions):
            return int(intention)
        raise IntentionError(f"intention {intention!r} is not a name or an index 0..{len(self.cfg.intentions) - 1}")

    @torch.no_grad()
    def probabilities(self, obs: np.ndarray, intention: str | int) -> np.ndarray:
        """pi_T(. | obs) of one intention, float64 summing to 1."""
        o = self.normalize(torch.as_tensor(np.asarray(obs, np.float32)).reshape(1, -1))
        logits = self.actor(o)[0, self.intention(intention)]
        p: np.ndarray = torch.softmax(logits.double(), -1).numpy()
        normed: np.ndarray = p / p.sum()
        return normed

    def act(self, obs: np.ndarray, intention: str | int, rng: np.random.Generator,
            greedy: bool = False) -> tuple[int, float]:
        """(action, behaviour probability of that action). Sampled from pi_T with ``rng``;
        ``greedy`` takes the argmax, whose behaviour probability is 1 (a deterministic policy)."""
        p = self.probabilities(obs, intention)
        if not np.isfinite(p).all():
            raise NonFiniteError(f"policy of intention {intention!r} is NaN/inf for this observation")
        if greedy:
            return int(np.argmax(p)), 1.0
        a = int(min(int(np.searchsorted(np.cumsum(p), rng.random(), side="right")), len(p) - 1))
        return a, float(p[a])

    @staticmethod
    def window_states(batch: WindowBatch) -> np.ndarray:
        """s_0 .. s_N of each window, (B, N+1, obs_dim): the N observations, then the next
        state of the window's last valid step at the position after it. Within a trajectory
        next_obs[j] is obs[j+1] (``TrajectoryReplay`` checks it), so one pass over these
        N+1 states gives the networks' outputs at every s_j and every s_{j+1}: about half
        the rows of separate passes over obs and next_obs."""
        b_, n_ = batch.mask.shape
        states = np.concatenate([batch.obs, batch.next_obs[:, -1:]], axis=1)
        last = batch.mask.sum(1) - 1  # every window has its first step
        rows = np.arange(b_)
        states[rows, last + 1] = batch.next_obs[rows, last]
        return states

    def update(self, batch: WindowBatch, demo_windows: int = 0) -> UpdateStats:
        """One critic and one actor step on ``batch``; its last ``demo_windows`` windows come
        from the recorded episodes (what ``bc_weight`` clones)."""
        if self.acting_only:
            raise CheckpointError("this agent was saved for acting only (no critic, no optimiser state): "
                                  "train from a training run's agent/ or resume/ instead")
        cfg = self.cfg
        b_, n_ = batch.mask.shape
        k, a_ = len(cfg.intentions), cfg.n_actions
        states = self.normalize(torch.as_tensor(self.window_states(batch)).reshape(b_ * (n_ + 1), -1))
        actions = torch.as_tensor(batch.actions).reshape(b_, n_, 1, 1).expand(-1, -1, k, 1)
        mask = torch.as_tensor(batch.mask)
        maskf = mask.reshape(b_, n_, 1).float()
        n_valid = maskf.sum().clamp(min=1.0)
        weight = self.intention_weight
        obs = states.view(b_, n_ + 1, -1)[:, :n_].reshape(b_ * n_, -1)

        logp, pi, pi_all = self._window_policy(states, obs, b_, n_)
        with torch.no_grad():
            q_t = self.critic_target.min_q(states).view(b_, n_ + 1, k, a_)
            q_taken_t = q_t[:, :n_].gather(-1, actions).squeeze(-1)  # (B, N, K)
            v_next = (pi_all[:, 1:] * q_t[:, 1:]).sum(-1)  # E_pi Q(s_{j+1}, .) exactly
            pi_taken = pi_all[:, :n_].gather(-1, actions).squeeze(-1)
            targets_of = retrace_targets_affine if cfg.fast_update else retrace_targets
            target = targets_of(q_taken_t, v_next, torch.as_tensor(batch.rewards), pi_taken,
                                torch.as_tensor(batch.behaviour_probs), torch.as_tensor(batch.terminated),
                                mask, cfg.gamma, cfg.retrace_lambda)
            if cfg.clip_targets:
                target.clamp_(0.0, 1.0 / (1.0 - cfg.gamma))
        qs = [q.view(b_, n_, k, a_) for q in self.critic(obs)]
        critic_loss = torch.zeros(())
        for q in qs:
            q_taken = q.gather(-1, actions).squeeze(-1)
            per_intention = 0.5 * (((q_taken - target) ** 2) * maskf).sum((0, 1)) / n_valid  # (K,)
            if cfg.cql > 0:
                gap = torch.logsumexp(q, -1) - q_taken  # (B, N, K), >= 0
                per_intention = per_intention + cfg.cql * (gap * maskf).sum((0, 1)) / n_valid
            critic_loss = critic_loss + (per_intention * weight).sum()
        self._check(critic_loss=critic_loss)
        self._step(self.opt_critic, critic_loss, self._critic_params)

        # Actor: the critic's values from the pass above (before its step), detached; the
        # expectation over the 8 actions is exact, so no reparameterisation is needed.
        with torch.no_grad():
            q_pi = min_over_critics(qs)
        per_state = (pi * (cfg.alpha * logp - q_pi.detach())).sum(-1)  # (B, N, K)
        actor_loss = (((per_state * maskf).sum((0, 1)) / n_valid) * weight).sum()
        if cfg.bc_weight > 0 and demo_windows > 0:
            actor_loss = actor_loss + cfg.bc_weight * self._demo_term(logp, q_pi, batch, demo_windows)
        self._check(actor_loss=actor_loss)
        self._step(self.opt_actor, actor_loss, self._actor_params)

        self.updates += 1
        with torch.no_grad():
            if cfg.target_period > 0:
                if self.updates % cfg.target_period == 0:
                    self.critic_target.load_state_dict(self.critic.state_dict())
            else:
                torch._foreach_lerp_(self._target_params, self._critic_params, cfg.tau)
        return UpdateStats(cfg.intentions, critic_loss, actor_loss, pi, logp, q_taken_t, maskf, n_valid)

    def _window_policy(self, states: torch.Tensor, obs: torch.Tensor, b_: int,
                       n_: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """log pi and pi at s_0..s_{N-1} with gradient (the actor's loss) and pi at s_0..s_N
        detached (the targets). As published, one pass over the N+1 states with gradient on
        all of them; ``fast_update`` passes the N states with gradient and the last one
        without, so the backward pass skips the rows the loss never reads, and takes the
        exponential once."""
        k, a_ = len(self.cfg.intentions), self.cfg.n_actions
        if not self.cfg.fast_update:
            logp_all = F.log_softmax(self.actor(states).view(b_, n_ + 1, k, a_), -1)
            logp = logp_all[:, :n_]
            return logp, logp.exp(), logp_all.detach().exp()
        logp = F.log_softmax(self.actor(obs).view(b_, n_, k, a_), -1)
        pi = logp.exp()
        with torch.no_grad():
            last = states.view(b_, n_ + 1, -1)[:, n_]
            pi_last = F.softmax(self.actor(last).view(b_, 1, k, a_), -1)
            pi_all = torch.cat([pi.detach(), pi_last], 1)
        return logp, pi, pi_all

    def _demo_term(self, logp: torch.Tensor, q_pi: torch.Tensor, batch: WindowBatch, demo_windows: int) -> torch.Tensor:
        """The main head's mean cross-entropy to the expert's actions in the demonstration windows
        (the batch's last ``demo_windows``), Q-filtered when ``bc_q_filter``."""
        m, rows = self.cfg.main_index, slice(logp.shape[0] - demo_windows, None)
        acts = torch.as_tensor(batch.actions[rows])  # (D, N)
        chosen = torch.as_tensor(batch.mask[rows] & (batch.behaviour_probs[rows] > EXPERT_PROBABILITY_MIN))
        logp_m = logp[rows, :, m]  # (D, N, A)
        nll = -logp_m.gather(-1, acts.unsqueeze(-1)).squeeze(-1)
        if self.cfg.bc_q_filter:
            with torch.no_grad():
                q_m = q_pi[rows, :, m]
                q_expert = q_m.gather(-1, acts.unsqueeze(-1)).squeeze(-1)
                chosen = chosen & (q_expert >= (logp_m.exp() * q_m).sum(-1))
        n = chosen.float().sum()
        return (nll * chosen.float()).sum() / n.clamp(min=1.0)

    def _step(self, opt: torch.optim.Optimizer, loss: torch.Tensor, params: list[torch.Tensor]) -> None:
        """One gradient step of ``opt`` on ``loss``, the gradient norm of ``params`` clipped when ``grad_clip`` > 0."""
        opt.zero_grad()
        loss.backward()  # type: ignore[no-untyped-call]  # torch leaves Tensor.backward unannotated
        if self.cfg.grad_clip > 0:
            nn.utils.clip_grad_norm_(params, self.cfg.grad_clip)
        opt.step()

    def _check(self, **losses: torch.Tensor) -> None:
        for name, value in losses.items():
            if not torch.isfinite(value):
                raise NonFiniteError(f"SAC-Q update {self.updates}: {name} is {float(value.detach())}; not applied")

    # -- checkpoints ---------------------------------------------------------------------
    def save(self, path: str | Path, extra: dict[str, Any] | None = None, acting_only: bool = False) -> Path:
        """Write ``path/weights.pt`` and ``path/config.json``; returns the folder. ``acting_only``
        keeps the actor and the normaliser alone (what a robot runs, a tenth of the size): such
        an agent acts and is evaluated, but ``update`` refuses it."""
        d = Path(path)
        d.mkdir(parents=True, exist_ok=True)
        blob: dict[str, Any] = {"actor": self.actor.state_dict(), "updates": torch.tensor(self.updates),
                                "obs_mean": self.obs_mean, "obs_std": self.obs_std}
        if not acting_only:
            blob |= {"critic": self.critic.state_dict(), "critic_target": self.critic_target.state_dict(),
                     "opt_actor": self.opt_actor.state_dict(), "opt_critic": self.opt_critic.state_dict()}
        meta = {"format": CHECKPOINT_FORMAT, "version": 1, "config": self.cfg.to_json(), "seed": self.cfg.seed,
                "updates": self.updates, "versions": versions(), "extra": extra or {}, "acting_only": acting_only}
        # Both files are written aside and then renamed: a crash leaves the last good pair.
        tmp_w, tmp_c = d / "weights.pt.tmp", d / "config.json.tmp"
        torch.save(blob, tmp_w)
        tmp_c.write_text(json.dumps(meta, indent=1) + "\n")
        os.replace(tmp_w, d / "weights.pt")
        os.replace(tmp_c, d / "config.json")
        return d

    @staticmethod
    def read_config(path: str | Path) -> tuple[SACQConfig, dict[str, Any]]:
        """The config of a checkpoint folder and its whole ``config.json``."""
        d = Path(path)
        # NaN allowed: ``extra`` is free-form provenance, written by json.dumps
        meta = read_json(d / "config.json", "SAC-Q agent config", CheckpointError, allow_constants=True)
        try:
            if not isinstance(meta, dict):
                raise ValueError("the top level is not a JSON object")
            if meta.get("format") != CHECKPOINT_FORMAT:
                raise ValueError(f"format is {meta.get('format')!r}, expected {CHECKPOINT_FORMAT!r}")
            return SACQConfig.from_json(meta["config"]), meta
        except (ValueError, KeyError, TypeError) as exc:
            raise CheckpointError(f"checkpoint {d}: cannot read {d / 'config.json'}: {exc}") from exc

    @classmethod
    def load(cls, path: str | Path, expect: SACQConfig | None = None) -> SACQAgent:
        """Load a checkpoint folder; with ``expect``, refuse one of another architecture."""
        d = Path(path)
        cfg, meta = cls.read_config(d)
        acting_only = bool(meta.get("acting_only", False))
        if expect is not None:
            for name in ARCHITECTURE:
                got, want = getattr(cfg, name), getattr(expect, name)
                if got != want:
                    what = f"{len(got)} intention heads {got}" if name == "intentions" else got
                    need = f"{len(want)} {want}" if name == "intentions" else want
                    raise CheckpointError(f"checkpoint {d}: {name} is {what}, this agent needs {need}")
        try:
            blob = torch.load(d / "weights.pt", weights_only=True)  # tensors and plain containers: no code runs
        except Exception as exc:  # noqa: BLE001 - a missing or corrupt file is reported by name
            raise CheckpointError(f"checkpoint {d}: cannot load {d / 'weights.pt'}: {exc}") from exc
        for part in ("actor", "critic", "critic_target"):
            if isinstance(blob, dict) and isinstance(blob.get(part), dict):
                require_finite(blob[part], f"checkpoint {d} ({part})")
        agent = cls(cfg)
        agent.acting_only = acting_only
        try:
            agent.actor.load_state_dict(blob["actor"])
            if not acting_only:
                agent.critic.load_state_dict(blob["critic"])
                agent.critic_target.load_state_dict(blob["critic_target"])
                agent.opt_actor.load_state_dict(blob["opt_actor"])
                agent.opt_critic.load_state_dict(blob["opt_critic"])
            agent.updates = int(blob["updates"])
            mean, std = blob["obs_mean"], blob["obs_std"]
            if mean.shape != (cfg.obs_dim,) or std.shape != (cfg.obs_dim,):
                raise ValueError(f"observation normaliser has shape {tuple(mean.shape)}, expected ({cfg.obs_dim},)")
            agent.obs_mean, agent.obs_std = mean.float(), std.float()
        except (RuntimeError, KeyError, ValueError, TypeError) as exc:
            raise CheckpointError(f"checkpoint {d}: weights.pt does not match its config.json: {exc}") from exc
        return agent
