"""The SAC-Q / SAC-U / main-only training loop, generic over an environment factory.

The env: Gymnasium API, ``Discrete`` actions, a flat float observation, and
``info["rewards"]`` (float, one 0/1 reward per intention in ``INTENTIONS`` order) after
every step; ``info["success"]`` (the main task) is read if present. Episodes end by
truncation at a fixed horizon (``terminated`` is honoured: no bootstrap past it).

Collection: the scheduler picks an intention at steps 0, xi, 2 xi, ... of each episode
(SAC-Q's Boltzmann table, SAC-U's uniform draw, or always the main task); that
intention's head samples the actions, and the probability of each taken action (the
behaviour probability b Retrace needs) is stored with it. The first ``learning_starts``
stored steps act uniformly at random (b = 1/n_actions); their observations fix the
agent's input standardisation (``cfg.obs_norm``) before the first update. Every ``update_every`` env steps
``updates_per_round`` updates run on windows of ``n_steps`` from the trajectory replay.
A finished episode goes into the replay and into the scheduler's table.

Evaluation (every ``eval_every`` env steps, at the next episode boundary, and at the
start and end): ``eval_episodes`` episodes per trained intention, each acting with its
own head for the whole episode (sampled actions unless ``cfg.eval_greedy``), from reset
seeds fixed by the training seed so every evaluation sees the same starts. Success of an
intention = its reward fired at least once during the episode. Evaluation steps are not
counted in the env steps of the curves.

Written to ``out``: ``log.csv`` (one row per training episode), ``eval.csv`` (one row
per evaluation and intention), ``summary.json`` (config, seed, versions, actions/s, wall
time, final success rates), ``curve.png`` (success rate of each intention vs env steps)
and ``agent/`` (``weights.pt``, ``config.json``, ``scheduler.json``), saved every
``save_every`` env steps and at the end. On NaN/inf the run stops, the last good
checkpoint is kept (nothing is saved after the failure) and ``summary["stopped"]`` says why.

The run is a ``SACQTrainer`` (setup/resume, collect, update, evaluate, save, the loop in
``learn``); ``train_sacq`` builds one and runs it.
"""

from __future__ import annotations

import csv
import json
import shutil
import sys
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from skillgraph.errors import SkillgraphError
from skillgraph.jsonfile import read_json
from skillgraph.rl.replay import NonFiniteError
from skillgraph.sacq.agent import SACQAgent, SACQConfig
from skillgraph.sacq.bag import Trajectory
from skillgraph.sacq.collect import (
    STEP_FIELDS,
    EnvContractError,
    EpisodeJob,
    draw_expert_steps,
    reset_options,
    step_rewards,
    submit,
    take_snapshot,
)
from skillgraph.sacq.scheduler import Scheduler, make_scheduler, read_scheduler
from skillgraph.sacq.trajectory_replay import TrajectoryReplay, concat_batches
from skillgraph.seeding import make_rng, versions

if TYPE_CHECKING:
    import gymnasium as gym
    from tqdm import tqdm

EVAL_SEED_OFFSET = 1_000_003  # eval resets are seeded apart from the training resets




def placed_rates(placed: list[set[str]], env: gym.Env[np.ndarray, int]) -> dict[str, float]:
    """Each part's rate of being placed at the end of the episodes whose placed sets are
    ``placed``, in the scene's part order (``env.part_names``; parts it does not name after)."""
    names = list(getattr(env.unwrapped, "part_names", ()))
    names += sorted(set().union(*placed) - set(names))
    return {p: float(np.mean([p in s for s in placed])) for p in names}


def evaluate(agent: SACQAgent, env: gym.Env[np.ndarray, int], seeds: list[int], rng: np.random.Generator,
             greedy: bool, intentions: tuple[int, ...]) -> dict[str, dict[str, Any]]:
    """Per intention: success rate (its reward fired at least once), mean return, mean main
    success; for a scene that reports the parts placed at the end of an episode
    (``info["placed"]``, the assembly), also each part's rate of being placed then."""
    cfg = agent.cfg
    # success_rate, mean_return, main_success_rate: float; placed_at_end: dict[str, float]
    out: dict[str, dict[str, Any]] = {}
    for t in intentions:
        fired, returns, main_success, placed = [], [], [], []
        for seed in seeds:
            obs, _ = env.reset(seed=int(seed))
            done, total, hit, success = False, 0.0, False, False
            step = 0
            while not done:
                a, _ = agent.act(obs, t, rng, greedy=greedy)
                obs, _, terminated, truncated, info = env.step(a)
                r = step_rewards(info, len(cfg.intentions), step)
                total += float(r[t])
                hit = hit or r[t] > 0
                success = success or bool(info.get("success", r[cfg.main_index] > 0))
                done = terminated or truncated
                step += 1
            fired.append(hit)
            returns.append(total)
            main_success.append(success)
            if "placed" in info:
                placed.append(set(info["placed"]))
        out[cfg.intentions[t]] = {"success_rate": float(np.mean(fired)), "mean_return": float(np.mean(returns)),
                                  "main_success_rate": float(np.mean(main_success))}
        if placed:
            out[cfg.intentions[t]]["placed_at_end"] = placed_rates(placed, env)
    return out


def _plot(evals: list[dict[str, Any]], intentions: tuple[str, ...], path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")  # headless
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 3.4))
    styles = [("-", "o"), ("--", "s"), ("-.", "^"), (":", "D")]  # lines at 0 or 1 often coincide
    for i, name in enumerate(intentions):
        pts = [(e["env_steps"], e["results"][name]["success_rate"]) for e in evals if name in e["results"]]
        if pts:
            x, y = zip(*pts, strict=True)
            ls, marker = styles[i % len(styles)]
            ax.plot(x, y, ls=ls, marker=marker, ms=4, lw=1.6, label=name, alpha=0.85)
    ax.set_xlabel("env steps (actions)")
    ax.set_ylabel("success rate (own head)")
    ax.set_ylim(-0.02, 1.02)
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    if evals:
        ax.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def save_checkpoint(agent: SACQAgent, scheduler: Scheduler, path: Path, extra: dict[str, Any]) -> None:
    agent.save(path, extra)
    tmp = path / "scheduler.json.tmp"
    tmp.write_text(json.dumps(scheduler.state_dict(), indent=1) + "\n")
    tmp.replace(path / "scheduler.json")


def load_checkpoint(path: str | Path, expect: SACQConfig | None = None) -> tuple[SACQAgent, Scheduler | None]:
    """The agent of a ``train_sacq`` folder's ``agent/`` and its scheduler (None if absent)."""
    p = Path(path)
    agent = SACQAgent.load(p, expect)
    s = p / "scheduler.json"
    return agent, (read_scheduler(s) if s.exists() else None)


def demo_replay(demos: list[Trajectory], cfg: SACQConfig) -> TrajectoryReplay:
    """A replay holding every step of ``demos`` (recorded episodes with their behaviour probabilities)."""
    if not demos:
        raise SkillgraphError("no recorded episodes to learn from")
    dims = {tr.obs.shape[1] for tr in demos}
    if dims != {cfg.obs_dim}:
        raise EnvContractError(f"the recorded episodes' observations have {sorted(dims)} values, the agent takes "
                               f"{cfg.obs_dim}")
    bad = [i for i, tr in enumerate(demos) if tr.rewards.size and (tr.rewards.min() < 0 or tr.rewards.max() > 1)]
    if bad:
        raise EnvContractError(f"recorded episodes {bad[:5]} have rewards outside [0, 1] (SAC-Q's sparse rewards)")
    replay = TrajectoryReplay(max(sum(len(tr) for tr in demos), 2), cfg.obs_dim, len(cfg.intentions), cfg.n_actions)
    for tr in demos:
        replay.add_trajectory(tr.obs[:-1], tr.actions, tr.behaviour_probs, tr.rewards, tr.intentions,
                              tr.terminated, tr.truncated, tr.obs[1:])
    return replay


def check_mix(mix: float, demos: list[Trajectory] | None) -> float:
    """``mix`` as a fraction of each update's windows drawn from ``demos``; refused outside [0, 1]."""
    mix = float(mix)
    if not 0.0 <= mix <= 1.0 or not np.isfinite(mix):
        raise ValueError(f"mix must be a fraction in [0, 1] (the share of each batch drawn from the bags), got {mix}")
    if mix > 0 and not demos:
        raise ValueError(f"mix {mix} needs recorded episodes to draw from (--from-bags)")
    return mix


RESUME_DIR = "resume"


def _save_resume(out: Path, agent: SACQAgent, scheduler: Scheduler, replay: TrajectoryReplay, cfg: SACQConfig,
                 demo_info: dict[str, Any] | None, state: dict[str, Any], extra: dict[str, Any]) -> None:
    """One checkpoint to resume from (at an episode boundary), written as ONE unit: the agent
    with its scheduler, the replay and the loop's counters go to ``resume.new/`` (the counters
    last), which then replaces ``resume/``. A run killed while saving leaves the previous
    checkpoint whole, or the new one complete beside it (found by ``_resume_dir``) -- never an
    agent of one checkpoint with the replay or counters of another."""
    new, cur, old = out / (RESUME_DIR + ".new"), out / RESUME_DIR, out / (RESUME_DIR + ".old")
    for d in (new, old):
        if d.exists():
            shutil.rmtree(d)
    new.mkdir()
    save_checkpoint(agent, scheduler, new / "agent", extra)
    replay.save(new / "replay.npz")
    doc = {**state, "updates": agent.updates, "config": cfg.to_json(), "demonstrations": demo_info}
    (new / "state.json").write_text(json.dumps(doc) + "\n")  # last: marks the unit complete
    if cur.exists():
        cur.rename(old)
    new.rename(cur)
    if old.exists():
        shutil.rmtree(old)


def _resume_dir(out: Path) -> Path:
    """The folder of ``out``'s last complete checkpoint: ``resume/``, or ``resume.new/`` when the
    run was killed between the two renames of ``_save_resume``."""
    cur, new = out / RESUME_DIR, out / (RESUME_DIR + ".new")
    if (cur / "state.json").is_file():
        return cur
    if (new / "state.json").is_file() and (new / "replay.npz").is_file():
        return new
    return cur


def _load_resume(out: Path, cfg: SACQConfig, demo_info: dict[str, Any] | None) -> tuple[dict[str, Any], Path]:
    """The state of ``out``'s last checkpoint and its folder; SkillgraphError when there is none
    or it was made otherwise."""
    d = _resume_dir(out)
    try:
        # NaN allowed: the loop's counters hold eval results, written by json.dumps
        state = read_json(d / "state.json", "resume state", allow_constants=True)
        saved = SACQConfig.from_json(state["config"])
    except (SkillgraphError, KeyError, TypeError, ValueError) as exc:
        raise SkillgraphError(f"cannot resume {out}: no readable checkpoint ({exc}); start without --resume") from exc
    if saved.to_json() != cfg.to_json():
        diff = sorted(k for k, v in cfg.to_json().items() if saved.to_json().get(k) != v)
        raise SkillgraphError(f"cannot resume {out}: its run had other settings ({', '.join(diff)}); resume with "
                              "the same ones")
    if state.get("demonstrations") != demo_info:
        raise SkillgraphError(f"cannot resume {out}: its run mixed in {state.get('demonstrations')}, this one "
                              f"{demo_info}; give the same --from-bags, --mix and --demo-episodes")
    return state, d


def _truncate_csv(path: Path, keep: Callable[[dict[str, str]], bool]) -> None:
    """Rewrite ``path`` (a CSV with a header) with only the rows ``keep(row)`` accepts."""
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        fields, rows = reader.fieldnames, [r for r in reader if keep(r)]
    assert fields is not None, f"{path} has no header row"  # our CSVs are always written with one
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=fields)
        w.writeheader()
        w.writerows(rows)


def train_sacq(cfg: SACQConfig, env_fn: Callable[[], Any], steps: int, out: str | Path, eval_every: int = 10_000,
               eval_episodes: int = 10, progress: bool = True, save_every: int | None = None,
               env_name: str = "", demos: list[Trajectory] | None = None, mix: float = 0.0,
               demo_sources: list[str] | None = None, resume: bool = False,
               eval_intentions: tuple[int, ...] | None = None, pool: Any = None,
               workers: int = 0, collect_ahead: bool = False) -> dict[str, Any]:
    """Train for ``steps`` env steps; write log.csv, eval.csv, summary.json, curve.png, agent/.

    Evaluation runs ``eval_episodes`` episodes with each head of ``eval_intentions`` (default:
    every trained one); a scene reporting placed parts also gets ``eval_parts.csv`` (the rate
    of each part placed at the end of an evaluation episode, per head).

    ``demos`` (recorded episodes, e.g. an epsilon-soft expert's bags) with ``mix`` > 0: every
    update draws ``round(mix * batch)`` of its windows from them and the rest from the online
    replay. Nothing else changes: Retrace's c = lambda min(1, pi/b) with each step's recorded
    b corrects for the policy that acted, whoever it was. The input standardisation is then
    fitted on the warm-up data and the demonstrations together.

    Every checkpoint also writes ``out/resume/`` (the replay as NPZ, the counters, the
    evaluations so far and both generators' states). ``resume=True`` continues from there
    with the same settings, up to ``steps`` in all: the run then equals one that was never
    stopped (tested), whatever happened after the checkpoint (rows logged after it are
    dropped and done again).

    ``pool`` (``skillgraph.scale.engines.job_pool`` of ``workers`` processes or Ray actors,
    each initialised with ``skillgraph.sacq.collect.init_worker``) collects instead of this
    process: rounds of ``workers`` whole episodes, each a pure function of its seeds and of
    the policy snapshot taken at the round's start, merged in job order; then the updates
    those steps are due (``update_every``), evaluation and checkpoints at round ends. The run
    is the same on every engine (tested); it differs from the in-process collection, where
    the policy changes within an episode. ``collect_ahead``: the next round goes out to the
    workers before this round's updates run (its snapshot is the policy before them, one
    round of lag, as an asynchronous actor-learner has), so collection and learning overlap;
    never across a checkpoint, so a resumed run still equals one never stopped.

    A thin front of ``SACQTrainer``, which holds the run's state and its steps.
    """
    trainer = SACQTrainer(cfg, env_fn, out, eval_every=eval_every, eval_episodes=eval_episodes, progress=progress,
                          save_every=save_every, env_name=env_name, demos=demos, mix=mix, demo_sources=demo_sources,
                          eval_intentions=eval_intentions, pool=pool, workers=workers,
                          collect_ahead=collect_ahead)
    return trainer.learn(steps, resume=resume)


class SACQTrainer:
    """One ``train_sacq`` run as an object, in the shape of ``SSPTrainer`` and of stable-baselines3's
    ``learn``: the arguments are ``train_sacq``'s (``steps`` and ``resume`` go to ``learn``) and
    everything the loop carries lives in attributes.

    ``learn`` = ``setup`` (checks, env, agent/scheduler/replay made or restored from the resume
    checkpoint, CSVs opened), then until ``steps`` env steps: ``collect`` (one episode in this
    process, running the ``update`` rounds due within it, or one round of ``workers`` episodes
    on ``pool`` followed by the rounds their steps are due), ``evaluate`` and ``save`` when due
    at that episode (round) boundary; then the final evaluation, ``close`` and ``finish``
    (final checkpoint, summary.json, curve.png). The order of every generator draw, update,
    evaluation and write is the module docstring's.
    """

    # made by setup() (attributes, not arguments: the state of the run)
    steps: int
    demo: TrajectoryReplay | None  # the demonstrations' replay (``demos`` with their b), or None
    n_demo: int  # windows of every update drawn from ``demo``
    demo_info: dict[str, Any] | None  # what a resumed run must mix in again
    rng: np.random.Generator  # actions, resets, scheduler and replay draws
    eval_rng: np.random.Generator  # evaluation actions: own stream
    env: gym.Env[np.ndarray, int]
    agent: SACQAgent
    scheduler: Scheduler
    replay: TrajectoryReplay
    state: dict[str, Any] | None  # the resume checkpoint's counters, or None for a fresh run
    save_period: int  # env steps between checkpoints
    heads: tuple[int, ...]  # the intentions evaluated
    eval_seeds: list[int]
    evals: list[dict[str, Any]]
    bar: tqdm
    # the loop's counters
    env_steps: int
    episode: int
    saved_at: int | None  # env steps of the last checkpoint
    next_eval: int
    next_save: int
    successes: list[bool]  # main-task success of every training episode
    last: Mapping[str, float]  # the last update's losses
    normalized: bool  # the input standardisation is fitted (updates may run)
    stopped: str | None
    t0: float
    eval_time: float
    collect_wait: float

    def __init__(self, cfg: SACQConfig, env_fn: Callable[[], Any], out: str | Path, *, eval_every: int = 10_000,
                 eval_episodes: int = 10, progress: bool = True, save_every: int | None = None, env_name: str = "",
                 demos: list[Trajectory] | None = None, mix: float = 0.0, demo_sources: list[str] | None = None,
                 eval_intentions: tuple[int, ...] | None = None, pool: Any = None, workers: int = 0,
                 collect_ahead: bool = False) -> None:
        self.cfg, self.env_fn, self.out = cfg, env_fn, Path(out)
        self.collect_ahead = bool(collect_ahead)
        self._ahead: tuple[list[EpisodeJob], list[Any]] | None = None  # the round out on the workers
        self.eval_every, self.eval_episodes, self.progress = eval_every, eval_episodes, progress
        self.save_every, self.env_name = save_every, env_name
        self.demos, self.mix, self.demo_sources = demos, mix, demo_sources
        self.eval_intentions, self.pool, self.workers = eval_intentions, pool, workers
        self.run_info = {"env": env_name, "method": cfg.method}

    # -- setup / resume ---------------------------------------------------------------------
    def setup(self, steps: int, resume: bool = False) -> None:
        """Check the settings and the env, make the agent, scheduler and replay (or restore them,
        the counters and both generators from ``out``'s last checkpoint when ``resume``) and open
        the CSVs."""
        torch.set_num_threads(1)  # small nets on 2 shared cores: one intra-op thread is far faster
        if steps < 1:
            raise ValueError(f"steps must be >= 1, got {steps}")
        self.steps = steps
        self._setup_demos()
        self.out.mkdir(parents=True, exist_ok=True)
        self.rng = make_rng(self.cfg.seed, "SACQConfig.seed")
        self.eval_rng = make_rng(self.cfg.seed + 1, "eval seed")  # own stream: evaluations do not shift training draws
        self.env = self.env_fn()
        self._check_env()
        if self.pool is not None and self.workers < 1:
            raise ValueError(f"a collection pool needs workers >= 1, got {self.workers}")
        self.workers = self.workers if self.pool is not None else 0
        if self.collect_ahead and self.pool is None:
            raise ValueError("collect_ahead (--collect-ahead) needs collection workers (--workers N): in the learner "
                             "nothing overlaps")
        self._make_or_restore(resume)
        self.eval_seeds = [EVAL_SEED_OFFSET + self.cfg.seed * 10_000 + i for i in range(self.eval_episodes)]
        self.save_period = self.save_every or max(self.eval_every, 1)
        self._open_logs()
        self.evals = self.state["evals"] if self.state else []
        self.t0 = time.perf_counter()
        self.eval_time = 0.0
        self._start_counters()

    def _setup_demos(self) -> None:
        cfg = self.cfg
        self.mix = check_mix(self.mix, self.demos)
        self.demo = demo = demo_replay(self.demos, cfg) if self.demos else None
        self.n_demo = int(round(self.mix * cfg.batch)) if demo is not None else 0
        if demo is not None and len(demo) < self.n_demo:  # online steps go to the other replay: these stay as few
            print(f"skillgraph-train: warning: the recorded episodes hold {len(demo)} steps, fewer than the "
                  f"{self.n_demo} windows every update draws from them (--mix {self.mix:g} of --batch {cfg.batch}): "
                  "the same steps come back in every update; record more episodes or give a smaller --mix",
                  file=sys.stderr)
        self.demo_info = (None if demo is None or self.demos is None else
                          {"episodes": len(self.demos), "steps": len(demo), "mix": self.mix})

    def _check_env(self) -> None:
        cfg, env = self.cfg, self.env
        n_actions = int(getattr(env.action_space, "n", 0))
        if n_actions != cfg.n_actions:
            raise EnvContractError(f"env action space {env.action_space} is not Discrete({cfg.n_actions})")
        obs_shape = env.observation_space.shape
        if obs_shape is None or len(obs_shape) != 1 or obs_shape[0] != cfg.obs_dim:
            raise EnvContractError(f"env observation space {env.observation_space} is not a flat Box of "
                                   f"{cfg.obs_dim} numbers (SACQConfig.obs_dim)")
        if cfg.expert_resets > 0 and not getattr(env.unwrapped, "supports_expert_resets", False):
            raise EnvContractError(f"expert resets need an env whose reset takes options={{'expert_steps': k}} "
                                   f"(the grid scenes'); {type(env.unwrapped).__name__} does not")

    def _make_or_restore(self, resume: bool) -> None:
        """A fresh agent, scheduler and replay, or those of the resume checkpoint with its generator states."""
        cfg, out = self.cfg, self.out
        capacity = min(cfg.buffer_size, self.steps + cfg.horizon)
        state, resume_from = _load_resume(out, cfg, self.demo_info) if resume else (None, None)
        if state is not None and state.get("workers", 0) != self.workers:
            raise SkillgraphError(f"cannot resume {out}: its run collected with {state.get('workers', 0)} worker(s) "
                                  f"(0: in the learner), this one with {self.workers}; give the same --workers")
        if state is not None and state.get("collect_ahead", False) != self.collect_ahead:
            def how(ahead: bool) -> str:
                return "ahead of" if ahead else "in step with"

            raise SkillgraphError(f"cannot resume {out}: its run collected {how(state.get('collect_ahead', False))} "
                                  f"its updates, this one {how(self.collect_ahead)}; give the same --collect-ahead")
        self.state = state
        if state is None:
            self.agent = SACQAgent(cfg)
            self.scheduler = make_scheduler(cfg.method, cfg.xi, cfg.horizon, cfg.eta, cfg.scheduler_lr, cfg.gamma,
                                            intentions=cfg.intentions, main=cfg.main_intention)
            self.replay = TrajectoryReplay(capacity, cfg.obs_dim, len(cfg.intentions), cfg.n_actions)
            return
        # The checkpoint's own agent (runs saved before checkpoints were one unit: out/agent).
        assert resume_from is not None  # _load_resume gives both or neither
        agent_dir = resume_from / "agent" if (resume_from / "agent").is_dir() else out / "agent"
        self.agent, loaded = load_checkpoint(agent_dir, expect=cfg)
        if loaded is None:
            raise SkillgraphError(f"cannot resume {out}: {agent_dir} has no scheduler.json; start again")
        self.scheduler = loaded
        if "updates" in state and self.agent.updates != state["updates"]:
            raise SkillgraphError(f"cannot resume {out}: {agent_dir} has {self.agent.updates} updates but the "
                                  f"resume state {state['updates']} (the run was stopped while saving); start again")
        self.replay = TrajectoryReplay.load(resume_from / "replay.npz").grown(capacity)
        self.rng.bit_generator.state = state["rng"]
        self.eval_rng.bit_generator.state = state["eval_rng"]

    def _open_logs(self) -> None:
        """log.csv and eval.csv (new, or cut back to what the resume checkpoint covers: what came
        after it is done again), and eval_parts.csv likewise."""
        cfg, out, state = self.cfg, self.out, self.state
        log_header = ["episode", "env_steps", "updates", "schedule", *[f"return_{n}" for n in cfg.intentions],
                      "success", "critic_loss", "actor_loss", *[f"entropy_{n}" for n in cfg.intentions],
                      *[f"q_{n}" for n in cfg.intentions], "wall_s", "expert_steps"]
        eval_header = ["env_steps", "updates", "intention", "success_rate", "mean_return", "main_success_rate",
                       "wall_s"]
        episodes, env_steps = (state["episode"], state["env_steps"]) if state is not None else (0, 0)
        if state is not None:
            _truncate_csv(out / "log.csv", lambda row: int(row["episode"]) < episodes)
            _truncate_csv(out / "eval.csv", lambda row: int(row["env_steps"]) <= env_steps)
        self.log_f = open(out / "log.csv", "a" if state else "w", newline="")  # noqa: SIM115 - closed by close()
        self.log = csv.writer(self.log_f)
        self.heads = tuple(self.eval_intentions) if self.eval_intentions is not None else cfg.trained_intentions
        if state and (out / "eval_parts.csv").exists():
            _truncate_csv(out / "eval_parts.csv", lambda row: int(row["env_steps"]) <= env_steps)
        elif not state and (out / "eval_parts.csv").exists():
            (out / "eval_parts.csv").unlink()  # a previous run's (with --overwrite)
        self.eval_f = open(out / "eval.csv", "a" if state else "w", newline="")  # noqa: SIM115 - closed by close()
        self.eval_log = csv.writer(self.eval_f)
        if state is None:
            self.log.writerow(log_header)
            self.eval_log.writerow(eval_header)

    def _start_counters(self) -> None:
        from tqdm import tqdm

        self.bar = tqdm(total=self.steps, desc=f"{self.cfg.method}", unit="act", file=sys.stderr,
                        disable=not self.progress, dynamic_ncols=True)
        self.stopped = None
        self.env_steps, self.episode, self.saved_at = 0, 0, None
        self.successes, self.last, self.normalized = [], {}, False
        self.next_eval, self.next_save = self.eval_every, self.save_period  # a fresh run's, after its eval at 0
        if self.state is not None:
            state = self.state
            self.env_steps, self.episode, self.saved_at = state["env_steps"], state["episode"], state["env_steps"]
            self.successes, self.normalized = state["successes"], state["normalized"]
            self.next_eval, self.next_save = state["next_eval"], state["next_save"]
            self.bar.update(self.env_steps)
        self.resumed_at = self.env_steps  # what this process collected starts here (0: a fresh run)
        self.collect_wait = 0.0

    # -- the run loop -----------------------------------------------------------------------
    def learn(self, steps: int, resume: bool = False) -> dict[str, Any]:
        """Set up (or resume), train up to ``steps`` env steps in all, and return the summary
        written to ``out/summary.json``."""
        self.setup(steps, resume)
        try:
            if self.state is None:
                self.evaluate()  # at env step 0
            while self.env_steps < self.steps:
                if not self.collect():
                    break  # the step budget ended mid-episode: that partial episode is not stored
                if self.env_steps >= self.next_eval:
                    self.evaluate()
                    self.log_f.flush()
                    self.next_eval = (self.env_steps // self.eval_every + 1) * self.eval_every
                if self.env_steps >= self.next_save:
                    self.save()
                self._show_progress()
            if not self.evals or self.evals[-1]["env_steps"] != self.env_steps:
                self.evaluate()  # the curve always ends at the final policy
        except NonFiniteError as exc:
            self.stopped = (f"stopped on non-finite values at env step {self.env_steps}: {exc}; the last good "
                            f"checkpoint (env step {self.saved_at}) is kept")
            print(f"skillgraph-train: {self.stopped}", file=sys.stderr)
        finally:
            self.close()
        return self.finish()

    def _show_progress(self) -> None:
        elapsed = time.perf_counter() - self.t0 - self.eval_time
        recent = self.successes[-20:]
        post = {"act_s": f"{(self.env_steps - self.resumed_at) / max(elapsed, 1e-9):.0f}", "upd": self.agent.updates,
                "stack": f"{np.mean(recent):.2f}" if recent else "-"}  # none yet: every episode began along the expert
        if self.evals:
            post["eval"] = "/".join(f"{r['success_rate']:.1f}" for r in self.evals[-1]["results"].values())
        self.bar.set_postfix(post)

    def close(self) -> None:
        """Close the progress bar, the CSVs and the env (the end of the loop, however it ended)."""
        self.bar.close()
        self.log_f.close()
        self.eval_f.close()
        self.env.close()

    # -- collect ----------------------------------------------------------------------------
    def collect(self) -> bool:
        """One episode in this process (updating as it goes), or one round of episodes on the
        pool; stored and logged. False when the step budget holds no whole episode more."""
        if self.pool is not None:
            return self._collect_round()
        got = self._collect_episode()
        if got is None:
            return False
        self._store(*got)
        self._log_episode(*got)
        return True

    def _fit_normalizer_when_due(self) -> None:
        """Fit the input standardisation once the replay holds the warm-up's steps (workers' rounds)."""
        if not self.normalized and len(self.replay) >= max(self.cfg.learning_starts, 2):
            self._fit_normalizer()

    def _fit_normalizer(self) -> None:
        cfg = self.cfg
        if cfg.obs_norm:  # once, from the random warm-up data, before any update
            seen = self.replay.obs[: len(self.replay)]
            if self.n_demo:
                assert self.demo is not None  # n_demo > 0 only with demonstrations
                seen = np.concatenate([seen, self.demo.obs[: len(self.demo)]])
            self.agent.fit_obs_normalizer(seen)
        self.normalized = True

    def _collect_episode(self) -> tuple[dict[str, np.ndarray], list[int], bool, int] | None:
        """One episode in this process, updating every update_every steps; None when the
        step budget ends within it."""
        cfg, rng, k = self.cfg, self.rng, len(self.cfg.intentions)
        reset_seed = int(rng.integers(2**31))  # every reset seeded by the run's rng
        expert_steps = draw_expert_steps(cfg, rng)
        obs, _ = self.env.reset(seed=reset_seed, options=reset_options(expert_steps))
        ep: dict[str, list[Any]] = {n: [] for n in STEP_FIELDS}
        schedule: list[int] = []
        done, t = False, 0
        info: dict[str, Any] = {}
        while not done and self.env_steps < self.steps:
            if t % cfg.xi == 0:
                schedule.append(self.scheduler.choose(schedule, rng))
            intention = schedule[-1]
            if len(self.replay) < max(cfg.learning_starts, 2):
                action, b = int(rng.integers(cfg.n_actions)), 1.0 / cfg.n_actions
            else:
                if not self.normalized:
                    self._fit_normalizer()
                action, b = self.agent.act(obs, intention, rng)
            next_obs, _, terminated, truncated, info = self.env.step(action)
            r = step_rewards(info, k, t)
            for name, v in zip(STEP_FIELDS, (obs, action, b, r, intention, terminated, truncated, next_obs),
                               strict=True):
                ep[name].append(v)
            obs = next_obs
            t += 1
            self.env_steps += 1
            done = bool(terminated or truncated)
            if self.normalized and self.env_steps % cfg.update_every == 0:
                self.update()
            self.bar.update(1)
        if not done:
            return None
        arrays = {n: np.asarray(v, np.float32 if n in ("obs", "rewards", "next_obs") else None)
                  for n, v in ep.items()}
        success = bool(info.get("success", arrays["rewards"][:, cfg.main_index].max() > 0))
        return arrays, schedule, success, expert_steps

    def _collect_round(self) -> bool:
        """Up to ``workers`` whole episodes on the pool, stored in job order, then the updates
        their steps are due; False when the budget holds no whole episode more. With
        ``collect_ahead`` the next round is sent out before those updates."""
        cfg = self.cfg
        sent = self._ahead if self._ahead is not None else self._send_round(self.env_steps, self.episode)
        self._ahead = None
        if sent is None:
            return False
        jobs, futures = sent
        tw = time.perf_counter()
        episodes = [f.result() for f in futures]
        self.collect_wait += time.perf_counter() - tw  # the learner waits on its workers
        after = self.env_steps + sum(len(ep) for ep in episodes)
        if self.collect_ahead and after < self.next_save:  # a checkpoint holds no round in flight
            self._ahead = self._send_round(after, self.episode + len(jobs))
        self._fit_normalizer_when_due()  # as a round sent now would (a no-op in step: one just was)
        for ep in episodes:
            before = self.env_steps
            self.env_steps += len(ep)
            self._store(ep.steps, ep.schedule, ep.success, ep.job.expert_steps)
            if self.normalized:
                for _ in range(self.env_steps // cfg.update_every - before // cfg.update_every):
                    self.update()
            self._log_episode(ep.steps, ep.schedule, ep.success, ep.job.expert_steps)
            self.bar.update(len(ep))
        return True

    def _send_round(self, env_steps: int, episode: int) -> tuple[list[EpisodeJob], list[Any]] | None:
        """The jobs of the round starting at ``env_steps`` / ``episode``, sent to the pool with
        the policy as it is now (None when the budget holds no whole episode more)."""
        cfg, rng = self.cfg, self.rng
        n_jobs = min(self.workers, (self.steps - env_steps) // cfg.horizon)
        if n_jobs < 1:
            return None
        self._fit_normalizer_when_due()
        jobs = [EpisodeJob(index=episode + i, reset_seed=int(rng.integers(2**31)),
                           action_seed=int(rng.integers(2**31)), random=not self.normalized,
                           expert_steps=draw_expert_steps(cfg, rng)) for i in range(n_jobs)]
        return jobs, submit(self.pool, jobs, take_snapshot(self.agent, self.scheduler) if self.normalized else None)

    def _store(self, ep: dict[str, np.ndarray], schedule: list[int], success: bool, expert_steps: int) -> None:
        cfg = self.cfg
        self.replay.add_trajectory(ep["obs"], ep["actions"], ep["b"], ep["rewards"], ep["intentions"],
                                   ep["terminated"], ep["truncated"], ep["next_obs"])
        if expert_steps:
            return  # a start along the expert's path: the scheduler and the success rate judge the task's own start
        if len(self.replay) > cfg.learning_starts:  # random warm-up episodes say nothing about the policies
            self.scheduler.update(schedule, ep["rewards"][:, cfg.main_index])
        self.successes.append(success)

    def _log_episode(self, ep: dict[str, np.ndarray], schedule: list[int], success: bool, expert_steps: int) -> None:
        cfg, last = self.cfg, self.last
        self.log.writerow([self.episode, self.env_steps, self.agent.updates,
                           ">".join(cfg.intentions[i] for i in schedule),
                           *[round(float(x), 3) for x in ep["rewards"].sum(0)], int(success),
                           round(last.get("critic_loss", float("nan")), 5),
                           round(last.get("actor_loss", float("nan")), 5),
                           *[round(last.get(f"entropy_{n}", float("nan")), 4) for n in cfg.intentions],
                           *[round(last.get(f"q_{n}", float("nan")), 3) for n in cfg.intentions],
                           round(time.perf_counter() - self.t0, 2), expert_steps])
        self.episode += 1

    # -- update -----------------------------------------------------------------------------
    def update(self) -> None:
        """One round: ``updates_per_round`` updates, each on ``batch`` windows of ``n_steps``
        (``n_demo`` of them from the demonstrations, the rest from the online replay)."""
        cfg, rng, n_demo, demo = self.cfg, self.rng, self.n_demo, self.demo
        for _ in range(cfg.updates_per_round):
            if n_demo == 0:
                windows = self.replay.sample(cfg.batch, cfg.n_steps, rng)
            elif n_demo == cfg.batch:
                assert demo is not None  # n_demo > 0 only with demonstrations
                windows = demo.sample(cfg.batch, cfg.n_steps, rng)
            else:
                assert demo is not None
                windows = concat_batches(self.replay.sample(cfg.batch - n_demo, cfg.n_steps, rng),
                                         demo.sample(n_demo, cfg.n_steps, rng))
            self.last = self.agent.update(windows, demo_windows=n_demo)

    # -- evaluate ---------------------------------------------------------------------------
    def evaluate(self) -> None:
        """Each head of ``heads`` for ``eval_episodes`` episodes from the fixed eval seeds (the
        module's ``evaluate``), at ``env_steps``: into ``evals``, eval.csv and eval_parts.csv."""
        if self.eval_episodes < 1:
            return
        te = time.perf_counter()
        res = evaluate(self.agent, self.env, self.eval_seeds, self.eval_rng, self.cfg.eval_greedy, self.heads)
        self.eval_time += time.perf_counter() - te
        env_steps, parts = self.env_steps, self.out / "eval_parts.csv"
        self.evals.append({"env_steps": env_steps, "updates": self.agent.updates, "results": res})
        for name, r in res.items():
            self.eval_log.writerow([env_steps, self.agent.updates, name, r["success_rate"], r["mean_return"],
                                    r["main_success_rate"], round(time.perf_counter() - self.t0, 2)])
            if "placed_at_end" in r:
                new = not parts.exists()
                with open(parts, "a", newline="") as f:
                    w = csv.writer(f)
                    if new:
                        w.writerow(["env_steps", "intention", "part", "placed_at_end_rate"])
                    w.writerows([env_steps, name, part, rate] for part, rate in r["placed_at_end"].items())
        self.eval_f.flush()

    # -- checkpoint -------------------------------------------------------------------------
    def save(self) -> None:
        """The checkpoint due now: ``agent/``, then ``resume/`` (agent, replay, counters and both
        generators' states, as one unit)."""
        cfg, info = self.cfg, {**self.run_info, "env_steps": self.env_steps, "episodes": self.episode}
        save_checkpoint(self.agent, self.scheduler, self.out / "agent", info)
        self.saved_at = self.env_steps
        self.next_save = (self.env_steps // self.save_period + 1) * self.save_period
        _save_resume(self.out, self.agent, self.scheduler, self.replay, cfg, self.demo_info, {
            "env_steps": self.env_steps, "episode": self.episode, "successes": self.successes,
            "normalized": self.normalized, "workers": self.workers, "collect_ahead": self.collect_ahead,
            "next_eval": self.next_eval, "next_save": self.next_save, "evals": self.evals,
            "rng": self.rng.bit_generator.state, "eval_rng": self.eval_rng.bit_generator.state},
            {**self.run_info, "env_steps": self.env_steps, "episodes": self.episode})

    # -- the end ----------------------------------------------------------------------------
    def finish(self) -> dict[str, Any]:
        """The final checkpoint (none after a failure), summary.json and curve.png; the summary."""
        cfg = self.cfg
        wall = time.perf_counter() - self.t0
        if self.stopped is None:
            save_checkpoint(self.agent, self.scheduler, self.out / "agent",
                            {**self.run_info, "env_steps": self.env_steps, "episodes": self.episode})
            self.saved_at = self.env_steps
        summary = self.summary(wall)
        (self.out / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
        _plot(self.evals, tuple(cfg.intentions[i] for i in self.heads), self.out / "curve.png",
              f"{cfg.method} on {self.env_name or 'env'} (seed {cfg.seed}, "
              f"{'greedy' if cfg.eval_greedy else 'sampled'} eval, {self.eval_episodes} ep.)")
        return summary

    def summary(self, wall: float) -> dict[str, Any]:
        """The run's summary after ``wall`` seconds (what summary.json holds)."""
        cfg, evals, demo, demos = self.cfg, self.evals, self.demo, self.demos
        train_time = wall - self.eval_time
        return {
            "algorithm": cfg.method, "env": self.env_name, "env_steps": self.env_steps, "episodes": self.episode,
            "updates": self.agent.updates, "update_to_data": cfg.updates_per_round / cfg.update_every,
            "wall_s": round(wall, 1), "eval_s": round(self.eval_time, 1),
            # wall_s and the rate are this process's, from resumed_at on (a resumed run's earlier parts
            # ran in other processes)
            "resumed_at": self.resumed_at,
            "actions_per_s": ((self.env_steps - self.resumed_at) / train_time
                              if train_time > 0 and self.env_steps > self.resumed_at else None),
            "workers": self.workers, "collect_ahead": self.collect_ahead,
            "learner_idle_fraction": (round(self.collect_wait / train_time, 4) if self.workers and train_time > 0
                                      else None),
            "train_success_rate_last_20": float(np.mean(self.successes[-20:])) if self.successes else None,
            "final_eval": evals[-1] if evals else None,
            "best_eval_success": {n: max(e["results"][n]["success_rate"] for e in evals)
                                  for n in (evals[0]["results"] if evals else {})},
            "eval_protocol": {"episodes_per_intention": self.eval_episodes, "greedy": cfg.eval_greedy,
                              "intentions": [cfg.intentions[i] for i in self.heads],
                              "success": "the intention's reward fired at least once in the episode",
                              "seeds": "fixed per run" if self.eval_seeds else None},
            "scheduler": self.scheduler.state_dict(),
            "checkpoint": "agent" if self.saved_at is not None else None, "checkpoint_env_steps": self.saved_at,
            "config": cfg.to_json(), "seed": cfg.seed, "versions": versions(), "stopped": self.stopped,
            "last_losses": dict(self.last),
            "demonstrations": None if demo is None or demos is None else {
                "episodes": len(demos), "steps": len(demo), "mix": self.mix, "windows_per_update": self.n_demo,
                "successful_episodes": int(sum(tr.rewards[:, cfg.main_index].max() > 0 for tr in demos)),
                "sources": self.demo_sources or []},
        }


def train_sacq_from_bags(cfg: SACQConfig, bags: list[Path], updates: int, out: str | Path,
                         progress: bool = True, pool: Any = None) -> dict[str, Any]:
    """Off-policy SAC-Q from recorded bags only (``skillgraph.sacq.bag``): no simulator.

    The replay is filled with every complete episode of ``bags`` (behaviour probabilities
    included: Retrace needs them), the input standardisation is fitted on those
    observations, the scheduler learns from the episodes' intention sequences and main
    rewards, then ``updates`` gradient updates run. Writes ``summary.json`` and ``agent/``.
    ``pool`` (a ``job_pool``) reads the bags in parallel, one job per bag; the episodes are
    merged by their recorded seeds and stamps (``skillgraph.sacq.bag.merge_order``), never
    by the order the reads finished.
    """
    from skillgraph.sacq.bag import read_many

    torch.set_num_threads(1)
    if updates < 1:
        raise ValueError(f"updates must be >= 1, got {updates}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    trajectories, dropped = read_many(bags, cfg.intentions, pool)
    if not trajectories:
        raise SkillgraphError(f"no complete episodes in {', '.join(map(str, bags))} ({dropped} partial ones dropped)")
    replay = demo_replay(trajectories, cfg)  # refuses observations of another size
    steps = len(replay)
    if steps < cfg.batch:  # nothing else adds any: every update would draw the same few steps again
        raise SkillgraphError(f"the bags hold {steps} recorded steps, fewer than one batch ({cfg.batch} windows): "
                              f"{', '.join(map(str, bags))}; record more episodes or give a smaller --batch")
    agent = SACQAgent(cfg)
    scheduler = make_scheduler(cfg.method, cfg.xi, cfg.horizon, cfg.eta, cfg.scheduler_lr, cfg.gamma,
                               intentions=cfg.intentions, main=cfg.main_intention)
    main = cfg.intentions.index(cfg.main_intention)
    for tr in trajectories:
        scheduler.update([int(i) for i in tr.intentions[::cfg.xi]], tr.rewards[:, main])
    if cfg.obs_norm:
        agent.fit_obs_normalizer(replay.obs[: len(replay)])
    rng = make_rng(cfg.seed, "SACQConfig.seed")
    last: Mapping[str, float] = {}
    stopped = None
    done = 0
    bar = tqdm_bar(updates, progress)
    try:
        for done in range(1, updates + 1):  # noqa: B007 - read after the loop: the updates done
            last = agent.update(replay.sample(cfg.batch, cfg.n_steps, rng), demo_windows=cfg.batch)
            bar.update(1)
    except NonFiniteError as exc:
        stopped = f"stopped on non-finite values at update {done}: {exc}; nothing saved"
    finally:
        bar.close()
    if stopped is None:
        save_checkpoint(agent, scheduler, out / "agent", {"from_bags": [str(b) for b in bags], "updates": done})
    summary = {"algorithm": "sac-q", "mode": "from-bags", "bags": [str(b) for b in bags],
               "episodes": len(trajectories), "steps": steps, "dropped_partial": dropped, "updates": done,
               "wall_s": round(time.perf_counter() - t0, 1), "config": cfg.to_json(), "versions": versions(),
               "stopped": stopped, "last_losses": dict(last)}
    (out / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    return summary


def tqdm_bar(total: int, progress: bool) -> tqdm:
    from tqdm import tqdm

    return tqdm(total=total, desc="updates", unit="upd", file=sys.stderr, disable=not progress, dynamic_ncols=True)
