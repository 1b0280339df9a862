"""SAC-Q episodes collected away from the learner: by worker processes or Ray actors.

The split follows RLlib's EnvRunner design: each worker owns one environment and a copy of
the policy; the learner (one process) sends it a job -- which episode, its reset seed and
its action seed -- with a snapshot of the current policy (actor weights, the input
standardisation and the scheduler's table), and gets back the whole episode with every
step's behaviour probability b(a|s), which is what Retrace needs from whoever acted.

An episode is a pure function of (job, snapshot): the worker's own generator is seeded
from the job, never shared, so which worker ran it, on which engine or node, and in which
order the results arrived never changes it. The learner merges results by job index.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from skillgraph.errors import SkillgraphError
from skillgraph.rl.replay import NonFiniteError
from skillgraph.sacq.agent import SACQAgent, SACQConfig
from skillgraph.sacq.scheduler import Scheduler, make_scheduler
from skillgraph.seeding import make_rng

if TYPE_CHECKING:
    import gymnasium as gym


class EnvContractError(SkillgraphError, ValueError):
    """The environment does not offer what SAC-Q needs (discrete actions, info["rewards"])."""


def step_rewards(info: Mapping[str, Any], k: int, step: int) -> np.ndarray:
    """The K rewards of one env step from ``info["rewards"]``, checked: K finite values in [0, 1]."""
    r = info.get("rewards")
    if r is None:
        raise EnvContractError(f"env step {step}: info has no 'rewards' (one reward per intention needed)")
    r = np.asarray(r, np.float32)
    if r.shape != (k,):
        raise EnvContractError(f"env step {step}: info['rewards'] has shape {r.shape}, expected ({k},)")
    if not np.isfinite(r).all():
        raise NonFiniteError(f"env step {step}: info['rewards'] has NaN/inf: {r}")
    if r.min() < 0.0 or r.max() > 1.0:  # the critic's targets are bounded by 1 / (1 - gamma)
        raise EnvContractError(f"env step {step}: info['rewards'] outside [0, 1] (SAC-Q's sparse rewards): {r}")
    return r


def draw_expert_steps(cfg: SACQConfig, rng: np.random.Generator) -> int:
    """How many expert actions start the next episode (0: a plain reset). Draws nothing when
    expert resets are off, so the published recipe's generator stream stays as it was."""
    if cfg.expert_resets <= 0:
        return 0
    longest = cfg.expert_reset_steps or max(1, cfg.horizon // 2)
    return int(rng.integers(1, longest + 1)) if rng.random() < cfg.expert_resets else 0


def reset_options(expert_steps: int) -> dict[str, int] | None:
    """The env's reset options for a start after ``expert_steps`` expert actions (None: plain)."""
    return {"expert_steps": expert_steps} if expert_steps else None


STEP_FIELDS = ("obs", "actions", "b", "rewards", "intentions", "terminated", "truncated", "next_obs")


@dataclass(frozen=True)
class EpisodeJob:
    index: int  # the run's episode number: results are merged in this order
    reset_seed: int
    action_seed: int  # seeds the worker's generator for the scheduler and the actions
    random: bool = False  # warm-up: uniform actions (b = 1/n_actions), no policy needed
    expert_steps: int = 0  # start after the scene's expert acted this often (SACQConfig.expert_resets)


@dataclass
class PolicySnapshot:
    """What a worker needs to act like the learner's current policy."""

    actor: dict[str, np.ndarray]
    obs_mean: np.ndarray
    obs_std: np.ndarray
    scheduler: dict[str, Any]


@dataclass
class Episode:
    job: EpisodeJob
    steps: dict[str, np.ndarray]  # STEP_FIELDS, one row per step
    schedule: list[int]  # the intention of each xi-step segment
    success: bool
    info: dict[str, Any] = field(default_factory=dict)  # the last step's info, minus the rewards

    def __len__(self) -> int:
        return len(self.steps["actions"])


def take_snapshot(agent: SACQAgent, scheduler: Scheduler) -> PolicySnapshot:
    return PolicySnapshot(actor={k: v.detach().numpy().copy() for k, v in agent.actor.state_dict().items()},
                          obs_mean=agent.obs_mean.numpy().copy(), obs_std=agent.obs_std.numpy().copy(),
                          scheduler=scheduler.state_dict())


def load_snapshot(agent: SACQAgent, scheduler: Scheduler, snap: PolicySnapshot) -> None:
    agent.actor.load_state_dict({k: torch.as_tensor(v) for k, v in snap.actor.items()})
    agent.obs_mean = torch.as_tensor(snap.obs_mean)
    agent.obs_std = torch.as_tensor(snap.obs_std)
    scheduler.load_state_dict(snap.scheduler)


def collect_episode(env: gym.Env[np.ndarray, int], agent: SACQAgent, scheduler: Scheduler, job: EpisodeJob) -> Episode:
    """One whole episode of ``env`` from ``job``'s seeds with ``agent``'s policy (or uniform
    actions for a warm-up job) and ``scheduler``'s intentions every xi steps."""
    cfg = agent.cfg
    rng = make_rng(job.action_seed, "EpisodeJob.action_seed")
    obs, _ = env.reset(seed=job.reset_seed, options=reset_options(job.expert_steps))
    ep: dict[str, list[Any]] = {n: [] for n in STEP_FIELDS}
    schedule: list[int] = []
    info: dict[str, Any]
    done, t, info = False, 0, {}
    while not done:
        if t % cfg.xi == 0:
            schedule.append(scheduler.choose(schedule, rng))
        intention = schedule[-1]
        if job.random:
            action, b = int(rng.integers(cfg.n_actions)), 1.0 / cfg.n_actions
        else:
            action, b = agent.act(obs, intention, rng)
        next_obs, _, terminated, truncated, info = env.step(action)
        r = step_rewards(info, len(cfg.intentions), t)
        for name, v in zip(STEP_FIELDS, (obs, action, b, r, intention, terminated, truncated, next_obs),
                           strict=True):
            ep[name].append(v)
        obs = next_obs
        t += 1
        done = bool(terminated or truncated)
    steps = {"obs": np.asarray(ep["obs"], np.float32), "actions": np.asarray(ep["actions"]),
             "b": np.asarray(ep["b"]), "rewards": np.asarray(ep["rewards"], np.float32),
             "intentions": np.asarray(ep["intentions"]), "terminated": np.asarray(ep["terminated"]),
             "truncated": np.asarray(ep["truncated"]), "next_obs": np.asarray(ep["next_obs"], np.float32)}
    success = bool(info.get("success", steps["rewards"][:, cfg.main_index].max() > 0))
    return Episode(job=job, steps=steps, schedule=schedule, success=success,
                   info={k: v for k, v in info.items() if k != "rewards"})


# -- the worker side: one env and one policy copy per process --------------------------------
_WORKER: dict[str, Any] = {}


def init_worker(env_fn: Callable[[], Any], cfg: SACQConfig) -> None:
    """Run once in each worker process (pool initializer / Ray actor constructor)."""
    torch.set_num_threads(1)
    _WORKER.clear()
    _WORKER.update(env=env_fn(), agent=SACQAgent(cfg),
                   scheduler=make_scheduler(cfg.method, cfg.xi, cfg.horizon, cfg.eta, cfg.scheduler_lr, cfg.gamma,
                                            intentions=cfg.intentions, main=cfg.main_intention))


def run_job(job: EpisodeJob, snap: PolicySnapshot | None) -> Episode:
    """The worker's job: load ``snap`` (the round's policy; a warm-up job has none), collect one episode."""
    if not _WORKER:
        raise RuntimeError("run_job: this process has no env (init_worker was not run)")
    if snap is not None:
        load_snapshot(_WORKER["agent"], _WORKER["scheduler"], snap)
    elif not job.random:
        raise ValueError(f"episode {job.index}: a policy job needs a snapshot")
    return collect_episode(_WORKER["env"], _WORKER["agent"], _WORKER["scheduler"], job)


def submit(pool: Any, jobs: list[EpisodeJob], snap: PolicySnapshot | None) -> list[Any]:
    """Send ``jobs`` to ``pool`` (``skillgraph.scale.engines.job_pool``) with one shared copy of
    ``snap``; their futures, in job order."""
    shared = pool.share(snap) if hasattr(pool, "share") else snap
    return [pool.submit(run_job, job, shared) for job in jobs]


def collect(pool: Any, jobs: list[EpisodeJob], snap: PolicySnapshot | None) -> list[Episode]:
    """Run ``jobs`` on ``pool`` with one shared copy of ``snap``; the episodes in job order,
    whatever order they finished in."""
    return [f.result() for f in submit(pool, jobs, snap)]
