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
"""

from __future__ import annotations

import csv
import json
import shutil
import sys
import time
from collections.abc import Callable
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
    collect,
    step_rewards,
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
               workers: int = 0) -> dict[str, Any]:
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
    the policy changes within an episode.
    """
    torch.set_num_threads(1)  # small nets on 2 shared cores: one intra-op thread is far faster
    if steps < 1:
        raise ValueError(f"steps must be >= 1, got {steps}")
    mix = check_mix(mix, demos)
    demo = demo_replay(demos, cfg) if demos else None
    n_demo = int(round(mix * cfg.batch)) if demo is not None else 0
    if demo is not None and len(demo) < n_demo:  # online steps go to the other replay: these stay as few
        print(f"skillgraph-train: warning: the recorded episodes hold {len(demo)} steps, fewer than the {n_demo} "
              f"windows every update draws from them (--mix {mix:g} of --batch {cfg.batch}): the same steps come "
              "back in every update; record more episodes or give a smaller --mix", file=sys.stderr)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rng = make_rng(cfg.seed, "SACQConfig.seed")
    eval_rng = make_rng(cfg.seed + 1, "eval seed")  # own stream: evaluations do not shift training draws
    env = env_fn()
    n_actions = int(getattr(env.action_space, "n", 0))
    if n_actions != cfg.n_actions:
        raise EnvContractError(f"env action space {env.action_space} is not Discrete({cfg.n_actions})")
    obs_shape = env.observation_space.shape
    if obs_shape is None or len(obs_shape) != 1 or obs_shape[0] != cfg.obs_dim:
        raise EnvContractError(f"env observation space {env.observation_space} is not a flat Box of "
                               f"{cfg.obs_dim} numbers (SACQConfig.obs_dim)")
    k = len(cfg.intentions)
    capacity = min(cfg.buffer_size, steps + cfg.horizon)
    demo_info = None if demo is None or demos is None else {"episodes": len(demos), "steps": len(demo), "mix": mix}
    if pool is not None and workers < 1:
        raise ValueError(f"a collection pool needs workers >= 1, got {workers}")
    workers = workers if pool is not None else 0
    state, resume_from = _load_resume(out, cfg, demo_info) if resume else (None, None)
    if state is not None and state.get("workers", 0) != workers:
        raise SkillgraphError(f"cannot resume {out}: its run collected with {state.get('workers', 0)} worker(s) "
                              f"(0: in the learner), this one with {workers}; give the same --workers")
    if state is None:
        agent = SACQAgent(cfg)
        scheduler = make_scheduler(cfg.method, cfg.xi, cfg.horizon, cfg.eta, cfg.scheduler_lr, cfg.gamma,
                                   intentions=cfg.intentions, main=cfg.main_intention)
        replay = TrajectoryReplay(capacity, cfg.obs_dim, k, cfg.n_actions)
    else:
        # The checkpoint's own agent (runs saved before checkpoints were one unit: out/agent).
        assert resume_from is not None  # _load_resume gives both or neither
        agent_dir = resume_from / "agent" if (resume_from / "agent").is_dir() else out / "agent"
        agent, loaded = load_checkpoint(agent_dir, expect=cfg)
        if loaded is None:
            raise SkillgraphError(f"cannot resume {out}: {agent_dir} has no scheduler.json; start again")
        scheduler = loaded
        if "updates" in state and agent.updates != state["updates"]:
            raise SkillgraphError(f"cannot resume {out}: {agent_dir} has {agent.updates} updates but the resume "
                                  f"state {state['updates']} (the run was stopped while saving); start again")
        replay = TrajectoryReplay.load(resume_from / "replay.npz").grown(capacity)
        rng.bit_generator.state = state["rng"]
        eval_rng.bit_generator.state = state["eval_rng"]
    eval_seeds = [EVAL_SEED_OFFSET + cfg.seed * 10_000 + i for i in range(eval_episodes)]
    save_every = save_every or max(eval_every, 1)
    run_info = {"env": env_name, "method": cfg.method}

    log_header = ["episode", "env_steps", "updates", "schedule", *[f"return_{n}" for n in cfg.intentions],
                  "success", "critic_loss", "actor_loss", *[f"entropy_{n}" for n in cfg.intentions],
                  *[f"q_{n}" for n in cfg.intentions], "wall_s"]
    eval_header = ["env_steps", "updates", "intention", "success_rate", "mean_return", "main_success_rate", "wall_s"]
    if state is not None:  # keep what the checkpoint covers; what came after it is done again
        _truncate_csv(out / "log.csv", lambda row: int(row["episode"]) < state["episode"])
        _truncate_csv(out / "eval.csv", lambda row: int(row["env_steps"]) <= state["env_steps"])
    log_f = open(out / "log.csv", "a" if state else "w", newline="")  # noqa: SIM115 - closed in the loop's finally
    log = csv.writer(log_f)
    heads = tuple(eval_intentions) if eval_intentions is not None else cfg.trained_intentions
    if state and (out / "eval_parts.csv").exists():
        _truncate_csv(out / "eval_parts.csv", lambda row: int(row["env_steps"]) <= state["env_steps"])
    elif not state and (out / "eval_parts.csv").exists():
        (out / "eval_parts.csv").unlink()  # a previous run's (with --overwrite)
    eval_f = open(out / "eval.csv", "a" if state else "w", newline="")  # noqa: SIM115 - closed in the loop's finally
    eval_log = csv.writer(eval_f)
    if state is None:
        log.writerow(log_header)
        eval_log.writerow(eval_header)
    evals: list[dict[str, Any]] = state["evals"] if state else []
    t0 = time.perf_counter()
    eval_time = 0.0

    def run_eval(env_steps: int) -> None:
        nonlocal eval_time
        if eval_episodes < 1:
            return
        te = time.perf_counter()
        res = evaluate(agent, env, eval_seeds, eval_rng, cfg.eval_greedy, heads)
        eval_time += time.perf_counter() - te
        evals.append({"env_steps": env_steps, "updates": agent.updates, "results": res})
        for name, r in res.items():
            eval_log.writerow([env_steps, agent.updates, name, r["success_rate"], r["mean_return"],
                               r["main_success_rate"], round(time.perf_counter() - t0, 2)])
            if "placed_at_end" in r:
                new = not (out / "eval_parts.csv").exists()
                with open(out / "eval_parts.csv", "a", newline="") as f:
                    w = csv.writer(f)
                    if new:
                        w.writerow(["env_steps", "intention", "part", "placed_at_end_rate"])
                    w.writerows([env_steps, name, part, rate] for part, rate in r["placed_at_end"].items())
        eval_f.flush()

    from tqdm import tqdm

    bar = tqdm(total=steps, desc=f"{cfg.method}", unit="act", file=sys.stderr, disable=not progress,
               dynamic_ncols=True)
    stopped = None
    env_steps, episode, saved_at = 0, 0, None
    successes: list[bool] = []
    last: dict[str, float] = {}
    normalized = False
    if state is not None:
        env_steps, episode, saved_at = state["env_steps"], state["episode"], state["env_steps"]
        successes, normalized = state["successes"], state["normalized"]
        next_eval, next_save = state["next_eval"], state["next_save"]
        bar.update(env_steps)
    collect_wait = 0.0

    def fit_normalizer() -> None:
        nonlocal normalized
        if cfg.obs_norm:  # once, from the random warm-up data, before any update
            seen = replay.obs[: len(replay)]
            if n_demo:
                assert demo is not None  # n_demo > 0 only with demonstrations
                seen = np.concatenate([seen, demo.obs[: len(demo)]])
            agent.fit_obs_normalizer(seen)
        normalized = True

    def update_round() -> None:
        nonlocal last
        for _ in range(cfg.updates_per_round):
            if n_demo == 0:
                windows = replay.sample(cfg.batch, cfg.n_steps, rng)
            elif n_demo == cfg.batch:
                assert demo is not None  # n_demo > 0 only with demonstrations
                windows = demo.sample(cfg.batch, cfg.n_steps, rng)
            else:
                assert demo is not None
                windows = concat_batches(replay.sample(cfg.batch - n_demo, cfg.n_steps, rng),
                                         demo.sample(n_demo, cfg.n_steps, rng))
            last = agent.update(windows)

    def collect_inline() -> tuple[dict[str, np.ndarray], list[int], bool] | None:
        """One episode in this process, updating every update_every steps; None when the
        step budget ends within it."""
        nonlocal env_steps
        obs, _ = env.reset(seed=int(rng.integers(2**31)))  # every reset seeded by the run's rng
        ep: dict[str, list[Any]] = {n: [] for n in STEP_FIELDS}
        schedule: list[int] = []
        done, t, info = False, 0, {}
        while not done and env_steps < steps:
            if t % cfg.xi == 0:
                schedule.append(scheduler.choose(schedule, rng))
            intention = schedule[-1]
            if len(replay) < max(cfg.learning_starts, 2):
                action, b = int(rng.integers(cfg.n_actions)), 1.0 / cfg.n_actions
            else:
                if not normalized:
                    fit_normalizer()
                action, b = agent.act(obs, intention, rng)
            next_obs, _, terminated, truncated, info = env.step(action)
            r = step_rewards(info, k, t)
            for name, v in zip(STEP_FIELDS, (obs, action, b, r, intention, terminated, truncated, next_obs),
                               strict=True):
                ep[name].append(v)
            obs = next_obs
            t += 1
            env_steps += 1
            done = bool(terminated or truncated)
            if normalized and env_steps % cfg.update_every == 0:
                update_round()
            bar.update(1)
        if not done:
            return None
        arrays = {n: np.asarray(v, np.float32 if n in ("obs", "rewards", "next_obs") else None)
                  for n, v in ep.items()}
        success = bool(info.get("success", arrays["rewards"][:, cfg.main_index].max() > 0))
        return arrays, schedule, success

    def collect_round() -> bool:
        """Up to ``workers`` whole episodes on the pool, stored in job order, then the updates
        their steps are due; False when the budget holds no whole episode more."""
        nonlocal env_steps
        n_jobs = min(workers, (steps - env_steps) // cfg.horizon)
        if n_jobs < 1:
            return False
        if not normalized and len(replay) >= max(cfg.learning_starts, 2):
            fit_normalizer()
        jobs = [EpisodeJob(index=episode + i, reset_seed=int(rng.integers(2**31)),
                           action_seed=int(rng.integers(2**31)), random=not normalized) for i in range(n_jobs)]
        nonlocal collect_wait
        tw = time.perf_counter()
        episodes = collect(pool, jobs, take_snapshot(agent, scheduler) if normalized else None)
        collect_wait += time.perf_counter() - tw  # the learner waits on its workers
        for ep in episodes:
            before, env_steps = env_steps, env_steps + len(ep)
            store(ep.steps, ep.schedule, ep.success)
            if normalized:
                for _ in range(env_steps // cfg.update_every - before // cfg.update_every):
                    update_round()
            log_episode(ep.steps, ep.schedule, ep.success)
            bar.update(len(ep))
        return True

    def store(ep: dict[str, np.ndarray], schedule: list[int], success: bool) -> None:
        replay.add_trajectory(ep["obs"], ep["actions"], ep["b"], ep["rewards"], ep["intentions"], ep["terminated"],
                              ep["truncated"], ep["next_obs"])
        if len(replay) > cfg.learning_starts:  # random warm-up episodes say nothing about the policies
            scheduler.update(schedule, ep["rewards"][:, cfg.main_index])
        successes.append(success)

    def log_episode(ep: dict[str, np.ndarray], schedule: list[int], success: bool) -> None:
        nonlocal episode
        log.writerow([episode, env_steps, agent.updates, ">".join(cfg.intentions[i] for i in schedule),
                      *[round(float(x), 3) for x in ep["rewards"].sum(0)], int(success),
                      round(last.get("critic_loss", float("nan")), 5),
                      round(last.get("actor_loss", float("nan")), 5),
                      *[round(last.get(f"entropy_{n}", float("nan")), 4) for n in cfg.intentions],
                      *[round(last.get(f"q_{n}", float("nan")), 3) for n in cfg.intentions],
                      round(time.perf_counter() - t0, 2)])
        episode += 1

    try:
        if state is None:
            run_eval(0)
            next_eval = eval_every
            next_save = save_every
        while env_steps < steps:
            if pool is not None:
                if not collect_round():
                    break
            else:
                got = collect_inline()
                if got is None:
                    break  # the step budget ended mid-episode: that partial episode is not stored
                store(*got)
                log_episode(*got)
            if env_steps >= next_eval:
                run_eval(env_steps)
                log_f.flush()
                next_eval = (env_steps // eval_every + 1) * eval_every
            if env_steps >= next_save:
                save_checkpoint(agent, scheduler, out / "agent", {**run_info, "env_steps": env_steps,
                                                                  "episodes": episode})
                saved_at = env_steps
                next_save = (env_steps // save_every + 1) * save_every
                _save_resume(out, agent, scheduler, replay, cfg, demo_info, {
                    "env_steps": env_steps, "episode": episode, "successes": successes, "normalized": normalized,
                    "workers": workers,
                    "next_eval": next_eval, "next_save": next_save, "evals": evals,
                    "rng": rng.bit_generator.state, "eval_rng": eval_rng.bit_generator.state},
                    {**run_info, "env_steps": env_steps, "episodes": episode})
            elapsed = time.perf_counter() - t0 - eval_time
            recent = successes[-20:]
            post = {"act_s": f"{env_steps / max(elapsed, 1e-9):.0f}", "upd": agent.updates,
                    "stack": f"{np.mean(recent):.2f}"}
            if evals:
                post["eval"] = "/".join(f"{r['success_rate']:.1f}" for r in evals[-1]["results"].values())
            bar.set_postfix(post)
        if not evals or evals[-1]["env_steps"] != env_steps:
            run_eval(env_steps)  # the curve always ends at the final policy
    except NonFiniteError as exc:
        stopped = (f"stopped on non-finite values at env step {env_steps}: {exc}; the last good checkpoint "
                   f"(env step {saved_at}) is kept")
        print(f"skillgraph-train: {stopped}", file=sys.stderr)
    finally:
        bar.close()
        log_f.close()
        eval_f.close()
        env.close()
    wall = time.perf_counter() - t0
    if stopped is None:
        save_checkpoint(agent, scheduler, out / "agent", {**run_info, "env_steps": env_steps, "episodes": episode})
        saved_at = env_steps
    train_time = wall - eval_time
    summary = {
        "algorithm": cfg.method, "env": env_name, "env_steps": env_steps, "episodes": episode,
        "updates": agent.updates, "update_to_data": cfg.updates_per_round / cfg.update_every,
        "wall_s": round(wall, 1), "eval_s": round(eval_time, 1),
        "actions_per_s": env_steps / train_time if train_time > 0 else None,
        "workers": workers,
        "learner_idle_fraction": round(collect_wait / train_time, 4) if workers and train_time > 0 else None,
        "train_success_rate_last_20": float(np.mean(successes[-20:])) if successes else None,
        "final_eval": evals[-1] if evals else None,
        "best_eval_success": {n: max(e["results"][n]["success_rate"] for e in evals)
                              for n in (evals[0]["results"] if evals else {})},
        "eval_protocol": {"episodes_per_intention": eval_episodes, "greedy": cfg.eval_greedy,
                          "intentions": [cfg.intentions[i] for i in heads],
                          "success": "the intention's reward fired at least once in the episode",
                          "seeds": "fixed per run" if eval_seeds else None},
        "scheduler": scheduler.state_dict(),
        "checkpoint": "agent" if saved_at is not None else None, "checkpoint_env_steps": saved_at,
        "config": cfg.to_json(), "seed": cfg.seed, "versions": versions(), "stopped": stopped,
        "last_losses": last,
        "demonstrations": None if demo is None or demos is None else {
            "episodes": len(demos), "steps": len(demo), "mix": mix, "windows_per_update": n_demo,
            "successful_episodes": int(sum(tr.rewards[:, cfg.main_index].max() > 0 for tr in demos)),
            "sources": demo_sources or []},
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    _plot(evals, tuple(cfg.intentions[i] for i in heads), out / "curve.png",
          f"{cfg.method} on {env_name or 'env'} (seed {cfg.seed}, "
          f"{'greedy' if cfg.eval_greedy else 'sampled'} eval, {eval_episodes} ep.)")
    return summary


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
    last: dict[str, float] = {}
    stopped = None
    done = 0
    bar = tqdm_bar(updates, progress)
    try:
        for done in range(1, updates + 1):  # noqa: B007 - read after the loop: the updates done
            last = agent.update(replay.sample(cfg.batch, cfg.n_steps, rng))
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
               "stopped": stopped, "last_losses": last}
    (out / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    return summary


def tqdm_bar(total: int, progress: bool) -> tqdm:
    from tqdm import tqdm

    return tqdm(total=total, desc="updates", unit="upd", file=sys.stderr, disable=not progress, dynamic_ncols=True)
