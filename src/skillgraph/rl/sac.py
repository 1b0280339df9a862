"""Soft Actor-Critic (Haarnoja et al.), CleanRL-style: one readable file, every
hyperparameter in ``SACConfig``.

Twin critics with target networks (Polyak ``tau``), a tanh-squashed Gaussian actor,
fixed entropy temperature ``alpha`` (the SAC-N-GMM paper: 0.002) or automatic tuning
toward ``target_entropy`` (``autotune=True``). Bootstrapping stops at ``terminated``
only: a truncated episode's last transition still bootstraps from its next state.

Checkpoints are plain ``state_dict`` tensors saved with ``torch.save`` and read back with
``torch.load(weights_only=True)`` (no pickle of code), next to a JSON of the config; a
checkpoint of other dimensions is refused with a message naming the mismatch. Any
non-finite loss raises ``NonFiniteError`` before the network it would train is stepped.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
import torch
from torch import nn

# re-exported: callers (and tests) import CheckpointError from here
from skillgraph.errors import CheckpointError as CheckpointError
from skillgraph.jsonfile import read_json
from skillgraph.rl.replay import Batch, NonFiniteError
from skillgraph.rl.weights import require_finite

LOG_STD_MIN, LOG_STD_MAX = -5.0, 2.0

_ModuleT = TypeVar("_ModuleT", bound=nn.Module)


@dataclass
class SACConfig:
    obs_dim: int
    act_dim: int
    hidden: tuple[int, ...] = (1024, 1024)  # official sac_n_gmm: two 1024-unit layers
    gamma: float = 0.99
    lr_actor: float = 3e-5
    lr_critic: float = 3e-5
    lr_alpha: float = 3e-4
    tau: float = 0.005
    alpha: float = 0.002  # fixed temperature unless autotune
    autotune: bool = False
    target_entropy: float | None = None  # default -act_dim
    batch_size: int = 32
    seed: int = 0
    # If set: the actor starts at mean 0 with this log-std (a residual start: for SAC-N-GMM,
    # the raw skill plus small deltas) instead of the default init's std ~ 1.
    init_log_std: float | None = None
    # Weight of a penalty on the squared action norm |a|^2 in the actor loss (0: plain SAC). For a
    # residual refiner it keeps deltas small unless the critic finds them worth it.
    action_l2: float = 0.0
    extra: dict[str, Any] = field(default_factory=dict)  # free-form provenance saved with checkpoints


def freeze_as_target(target: _ModuleT, source: nn.Module) -> _ModuleT:
    """Make ``target`` a frozen copy of ``source``'s weights (a critic target: moved only by
    Polyak steps, never by gradients). Returns ``target``."""
    target.load_state_dict(source.state_dict())
    target.requires_grad_(False)
    return target


def mlp(sizes: list[int]) -> nn.Sequential:
    layers: list[nn.Module] = []
    for i in range(len(sizes) - 1):
        layers.append(nn.Linear(sizes[i], sizes[i + 1]))
        if i < len(sizes) - 2:
            layers.append(nn.ReLU())
    return nn.Sequential(*layers)


class Actor(nn.Module):
    def __init__(self, cfg: SACConfig) -> None:
        super().__init__()
        self.body = mlp([cfg.obs_dim, *cfg.hidden])
        self.body.append(nn.ReLU())
        self.mean = nn.Linear(cfg.hidden[-1], cfg.act_dim)
        self.log_std = nn.Linear(cfg.hidden[-1], cfg.act_dim)
        if cfg.init_log_std is not None:
            with torch.no_grad():
                for layer, bias in ((self.mean, 0.0), (self.log_std, cfg.init_log_std)):
                    layer.weight.mul_(1e-3)
                    layer.bias.fill_(bias)

    def forward(self, obs: torch.Tensor, deterministic: bool = False) -> tuple[torch.Tensor, torch.Tensor]:
        """Action in [-1, 1] and its log-probability (with the tanh change of variables)."""
        h = self.body(obs)
        mean = self.mean(h)
        log_std = torch.clamp(self.log_std(h), LOG_STD_MIN, LOG_STD_MAX)
        std = log_std.exp()
        u = mean if deterministic else mean + std * torch.randn_like(mean)
        a = torch.tanh(u)
        log_prob = (-0.5 * ((u - mean) / std) ** 2 - log_std - 0.5 * np.log(2 * np.pi)).sum(-1)
        log_prob = log_prob - torch.log(1.0 - a.pow(2) + 1e-6).sum(-1)
        return a, log_prob


class TwinQ(nn.Module):
    def __init__(self, cfg: SACConfig) -> None:
        super().__init__()
        self.q1 = mlp([cfg.obs_dim + cfg.act_dim, *cfg.hidden, 1])
        self.q2 = mlp([cfg.obs_dim + cfg.act_dim, *cfg.hidden, 1])

    def forward(self, obs: torch.Tensor, act: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        x = torch.cat([obs, act], dim=-1)
        return self.q1(x).squeeze(-1), self.q2(x).squeeze(-1)


class SAC:
    """The agent: ``act`` for rollouts, ``update`` for one gradient step on a batch."""

    def __init__(self, cfg: SACConfig) -> None:
        self.cfg = cfg
        torch.manual_seed(cfg.seed)
        self.actor = Actor(cfg)
        self.critic = TwinQ(cfg)
        self.critic_target = freeze_as_target(TwinQ(cfg), self.critic)
        self.critic_params: list[torch.Tensor] = list(self.critic.parameters())
        self.target_params: list[torch.Tensor] = list(self.critic_target.parameters())  # same order: the Polyak pairs
        # fused: one kernel per optimizer step instead of a Python loop of ops per tensor (CPU
        # default is the loop); the same Adam arithmetic.
        self.opt_actor = torch.optim.Adam(self.actor.parameters(), lr=cfg.lr_actor, fused=True)
        self.opt_critic = torch.optim.Adam(self.critic.parameters(), lr=cfg.lr_critic, fused=True)
        self.target_entropy = float(cfg.target_entropy if cfg.target_entropy is not None else -cfg.act_dim)
        self.log_alpha = torch.tensor(float(np.log(cfg.alpha)), requires_grad=cfg.autotune)
        self.opt_alpha = torch.optim.Adam([self.log_alpha], lr=cfg.lr_alpha) if cfg.autotune else None
        self.updates = 0

    @property
    def alpha(self) -> float:
        return float(self.log_alpha.detach().exp())

    @torch.no_grad()
    def act(self, obs: np.ndarray, deterministic: bool = False) -> np.ndarray:
        o = torch.as_tensor(np.asarray(obs, np.float32))
        single = o.ndim == 1
        a_t: torch.Tensor
        a_t, _ = self.actor(o[None] if single else o, deterministic)
        a: np.ndarray = a_t.numpy()
        return a[0] if single else a

    def update(self, batch: Batch) -> dict[str, float]:
        obs = torch.as_tensor(batch.obs)
        act = torch.as_tensor(batch.actions)
        rew = torch.as_tensor(batch.rewards)
        nxt = torch.as_tensor(batch.next_obs)
        not_done = 1.0 - torch.as_tensor(batch.terminated, dtype=torch.float32)
        alpha = self.log_alpha.exp().detach()
        with torch.no_grad():
            a2, logp2 = self.actor(nxt)
            q1t, q2t = self.critic_target(nxt, a2)
            target = rew + self.cfg.gamma * not_done * (torch.min(q1t, q2t) - alpha * logp2)
        q1, q2 = self.critic(obs, act)
        critic_loss = 0.5 * ((q1 - target) ** 2).mean() + 0.5 * ((q2 - target) ** 2).mean()
        self._check(critic_loss=critic_loss)
        self.opt_critic.zero_grad()
        critic_loss.backward()
        self.opt_critic.step()
        # The actor sees the critic just updated (CleanRL's order). The critic is frozen for this
        # pass: the backward then computes only dQ/da, not weight gradients nobody uses.
        a, logp = self.actor(obs)
        self._critic_grad(False)
        q1p, q2p = self.critic(obs, a)
        self._critic_grad(True)
        actor_loss = (alpha * logp - torch.min(q1p, q2p)).mean()
        if self.cfg.action_l2:
            actor_loss = actor_loss + self.cfg.action_l2 * a.pow(2).sum(-1).mean()
        self._check(actor_loss=actor_loss)
        self.opt_actor.zero_grad()
        actor_loss.backward()
        self.opt_actor.step()
        losses = {"critic_loss": critic_loss, "actor_loss": actor_loss}
        if self.opt_alpha is not None:
            alpha_loss = -(self.log_alpha * (logp.detach() + self.target_entropy)).mean()
            self._check(alpha_loss=alpha_loss)
            self.opt_alpha.zero_grad()
            alpha_loss.backward()
            self.opt_alpha.step()
            losses["alpha_loss"] = alpha_loss
        with torch.no_grad():  # in place, one foreach op: pt += tau (p - pt)
            torch._foreach_lerp_(self.target_params, self.critic_params, self.cfg.tau)
        self.updates += 1
        out = {k: float(v.detach()) for k, v in losses.items()}
        out.update(alpha=self.alpha, q_mean=float(q1.detach().mean()), entropy=float(-logp.detach().mean()))
        return out

    def _critic_grad(self, on: bool) -> None:
        for p in self.critic_params:
            p.requires_grad_(on)

    def _check(self, **losses: torch.Tensor) -> None:
        for name, value in losses.items():
            if not torch.isfinite(value):
                raise NonFiniteError(f"SAC update {self.updates}: {name} is {float(value.detach())}; not applied")

    # -- checkpoints ---------------------------------------------------------------------
    def state_dict(self) -> dict[str, torch.Tensor]:
        out = {}
        for prefix, module in (("actor", self.actor), ("critic", self.critic), ("critic_target", self.critic_target)):
            out.update({f"{prefix}.{k}": v.detach().clone() for k, v in module.state_dict().items()})
        out["log_alpha"] = self.log_alpha.detach().clone()
        out["updates"] = torch.tensor(self.updates)
        return out

    def save(self, path: str | Path) -> Path:
        """``path`` (.pt, tensors only) and ``path.with_suffix('.json')`` (config)."""
        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        tmp = p.with_suffix(p.suffix + ".tmp")
        blob = {"model": self.state_dict(), "opt_actor": self.opt_actor.state_dict(),
                "opt_critic": self.opt_critic.state_dict()}
        if self.opt_alpha is not None:
            blob["opt_alpha"] = self.opt_alpha.state_dict()
        torch.save(blob, tmp)
        tmp.replace(p)  # never leave half a checkpoint where the last good one was
        cfg = asdict(self.cfg)
        p.with_suffix(".json").write_text(json.dumps({"format": "skillgraph-sac", "version": 1, "config": cfg},
                                                     indent=1) + "\n")
        return p

    @classmethod
    def load(cls, path: str | Path, expect: SACConfig | None = None) -> SAC:
        """Load a checkpoint; with ``expect``, refuse one whose dimensions differ (CheckpointError)."""
        p = Path(path)
        # NaN allowed: the config's ``extra`` is free-form provenance, written by json.dumps
        meta = read_json(p.with_suffix(".json"), "SAC config", CheckpointError, allow_constants=True)
        try:
            cfg_dict = meta["config"]
            cfg_dict["hidden"] = tuple(cfg_dict["hidden"])
            cfg = SACConfig(**cfg_dict)
        except (ValueError, KeyError, TypeError) as exc:
            raise CheckpointError(f"checkpoint {p}: cannot read its config {p.with_suffix('.json')}: {exc}") from exc
        if expect is not None:
            for name in ("obs_dim", "act_dim", "hidden"):
                if getattr(cfg, name) != getattr(expect, name):
                    raise CheckpointError(f"checkpoint {p}: {name} is {getattr(cfg, name)}, this agent needs "
                                          f"{getattr(expect, name)}")
        try:
            blob = torch.load(p, weights_only=True)  # tensors and plain containers only: no code runs
            state = blob["model"]
        except Exception as exc:  # noqa: BLE001 - a corrupt file is reported by name
            raise CheckpointError(f"checkpoint {p}: cannot load tensors: {exc}") from exc
        require_finite(state, f"checkpoint {p}")
        agent = cls(cfg)
        try:
            for prefix, module in (("actor", agent.actor), ("critic", agent.critic),
                                   ("critic_target", agent.critic_target)):
                module.load_state_dict({k[len(prefix) + 1:]: v for k, v in state.items() if k.startswith(prefix + ".")})
            agent.opt_actor.load_state_dict(blob["opt_actor"])
            agent.opt_critic.load_state_dict(blob["opt_critic"])
            if agent.opt_alpha is not None and "opt_alpha" in blob:
                agent.opt_alpha.load_state_dict(blob["opt_alpha"])
            for opt in (agent.opt_actor, agent.opt_critic):  # checkpoints saved before fused Adam say False
                for group in opt.param_groups:
                    group["fused"] = True
        except (RuntimeError, KeyError, ValueError) as exc:
            raise CheckpointError(f"checkpoint {p}: tensors do not match the config: {exc}") from exc
        with torch.no_grad():
            agent.log_alpha.copy_(state["log_alpha"])
        agent.updates = int(state["updates"])
        return agent
