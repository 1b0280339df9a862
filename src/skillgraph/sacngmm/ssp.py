"""Stochastic Skill Pretraining (SSP): the SAC-N-GMM training loop, generic over an env factory.

The env: a vector env with gymnasium's ``AsyncVectorEnv`` API and ``AutoresetMode.SAME_STEP``
(``num_envs``, a seedable ``action_space``, ``reset(seed=)``, ``step_async``/``step_wait``,
``close``): one decision (macro-step) per step and worker. Observations are dicts of
per-worker arrays with ``ee_pose`` (N, 7: position in metres in the base frame, quaternion
(x, y, z, w)), ``gripper_image`` (N, 64, 64, 3) uint8 and what ``SACNGMMAgent.low`` reads.
``info`` carries per worker ``skill``, ``prev_skill`` (the skill run first for a chained
start, or ""), ``episode_seed`` and ``prefix_steps`` (that skill's control steps) of the
episode it is in, and ``steps`` (control steps so far) and ``success``; a finished
episode's last observation and info come in ``info["final_obs"]`` / ``info["final_info"]``,
the next episode's reset observation in the observation itself. The refinement env of
``sim_bridge.tabletop.refine_env`` is one; the command (``skillgraph-train``) builds it.

The loop: each step the actions come from ``action_space.sample()`` for the first
``learning_starts`` decisions (unless ``residual_init`` or a resumed agent), then from the agent. While the
workers simulate, this process runs ``updates_per_step`` SAC updates per worker and
decision (the autoencoder every ``ae_updates_every``): collection and learning overlap,
and the result depends only on the seed and the worker count. Every worker's transition
goes into the replay (and, with ``record_bags``, into a rollout bag:
``skillgraph.sacngmm.rollout_writer``), in worker order.

Written to ``out``: ``log.csv`` (one row per finished episode, flushed as it goes),
``summary.json`` and the agent (``agent/``), saved every ``save_every`` decisions and at
the end; on NaN/inf the run stops and the last good checkpoint stays.
``SSPTrainer.run_from_bags`` fills the replay from rollout bags instead and runs gradient
updates with no env at all.
"""

from __future__ import annotations

import csv
import json
import logging
import time
from collections.abc import Callable, Mapping
from contextlib import ExitStack, closing
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import torch

from skillgraph.errors import SkillgraphError
from skillgraph.rl.replay import NonFiniteError
from skillgraph.sacngmm.agent import ImageReplay, SACNGMMAgent, SACNGMMConfig, conditioning_vectors, one_hot
from skillgraph.sacngmm.macro_step import MACRO_STEP, action_dim, skill_action
from skillgraph.sacngmm.rollout_bag import fill_replay
from skillgraph.sacngmm.rollout_writer import RolloutBagWriter
from skillgraph.seeding import versions
from skillgraph.skills.refinement import RefinementSpace
from skillgraph.skills.skill import Skill

__all__ = ["EpisodeLog", "LOG_COLUMNS", "SSPProgress", "SSPTrainer", "VectorEnv"]

logger = logging.getLogger(__name__)

SUCCESS_WINDOW = 50  # episodes in the running success rate
LOG_COLUMNS: tuple[str, ...] = ("episode", "decision", "env", "skill", "success", "control_steps", "return",
                                "wall_s", "prev_skill", "episode_seed")


class VectorEnv(Protocol):
    """What the loop uses of a gymnasium vector env (see the module docstring for the contract)."""

    num_envs: int
    action_space: Any

    def reset(self, *, seed: int | None = None) -> tuple[dict[str, np.ndarray], dict[str, Any]]: ...

    def step_async(self, actions: np.ndarray) -> None: ...

    def step_wait(self) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]: ...

    def close(self) -> None: ...


@dataclass(frozen=True)
class SSPProgress:
    """What a progress display shows after each step of all workers."""

    decisions: int
    decisions_per_s: float
    success_rate: float | None  # over the last SUCCESS_WINDOW finished episodes; None before the first


@dataclass
class _Episode:
    """The episode one worker is in: what its log row and its bag transitions need."""

    index: int
    skill: str
    prev_skill: str
    seed: int
    ret: float = 0.0
    obs_stamp_ns: int = 0  # bag stamp of the observation the worker acts in next (0: no bag)


class EpisodeLog:
    """``log.csv``: one row per finished episode (``LOG_COLUMNS``), flushed so a stopped run keeps it."""

    def __init__(self, path: Path) -> None:
        self._file = open(path, "w", newline="")  # noqa: SIM115 - held open across rows, closed by close()
        self._csv = csv.writer(self._file)
        self._csv.writerow(LOG_COLUMNS)

    def row(self, *values: Any) -> None:
        self._csv.writerow(values)
        self._file.flush()

    def close(self) -> None:
        self._file.close()


@dataclass
class _Run:
    """One online run: where it writes, and what the summary counts."""

    log: EpisodeLog
    writer: RolloutBagWriter | None
    t0: float = field(default_factory=time.perf_counter)
    decisions: int = 0
    episodes_started: int = 0
    successes: list[bool] = field(default_factory=list)  # one per finished episode, in log order
    chained: int = 0  # episodes started after another skill ran (chained starts)
    dropped_episodes: int = 0  # episodes of workers that died (RayVectorEnv replaced them)
    restarts: int = 0  # the vector env's replaced workers
    prefix_steps: int = 0  # the control steps of those first skills
    last_losses: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class _Step:
    """One step of all workers: the observation acted in, the actions, and what ``step_wait`` gave."""

    obs: dict[str, np.ndarray]
    actions: np.ndarray
    next_obs: dict[str, np.ndarray]
    reward: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    info: dict[str, Any]

    def done(self, i: int) -> bool:
        return bool(self.terminated[i] or self.truncated[i])

    def next_of(self, i: int) -> dict[str, np.ndarray]:
        """Worker i's next observation: the episode's last one where it ended (not the reset one)."""
        return self.info["final_obs"][i] if self.done(i) else _row(self.next_obs, i)

    def restarted(self, i: int) -> bool:
        """Worker i died and was replaced (``RayVectorEnv``): this step is not a transition."""
        final = self.info.get("final_info", {}) if self.done(i) else {}
        flag = final.get("worker_restarted")
        return flag is not None and bool(flag[i]) and bool(final.get("_worker_restarted", flag)[i])

    def outcome(self, i: int) -> tuple[int, bool]:
        """(control steps so far, success) of the episode worker i acted in."""
        info = self.info["final_info"] if self.done(i) else self.info
        return int(info["steps"][i]), bool(info["success"][i])


def _row(obs: Mapping[str, np.ndarray], i: int) -> dict[str, np.ndarray]:
    return {k: v[i] for k, v in obs.items()}


class SSPTrainer:
    """SSP: collection in the env factory's workers, updates here (see the module docstring).

    Kept as an object so a test can compare ``replay`` after an online run with a buffer
    rebuilt from the run's bag (``skillgraph.sacngmm.rollout_bag.fill_replay``).

    ``env_fn`` builds the vector env for ``run`` (None: ``run_from_bags`` only);
    ``record_bags`` is the rollout bag folder to write, ``resume`` an agent folder to go on
    from (its config wins, but for the seed), ``capacity`` the replay size (default
    ``cfg.buffer_size``); ``run_info`` goes into the online summary after ``mode``
    (``algorithm`` and the env's options, e.g. ``no_quaternion``, ``chain_starts``).
    """

    def __init__(self, cfg: SACNGMMConfig, skills: Mapping[str, Skill], out: Path,
                 env_fn: Callable[[], VectorEnv] | None = None, *, record_bags: Path | None = None,
                 resume: Path | None = None, capacity: int | None = None,
                 run_info: Mapping[str, Any] | None = None) -> None:
        self.skills = dict(skills)
        self.spaces = {sid: RefinementSpace(s) for sid, s in self.skills.items()}
        self.cond = conditioning_vectors(self.skills)
        act_dim = action_dim(self.spaces)
        onehot = cfg.conditioning == "onehot"
        cond_dim = one_hot(next(iter(self.skills))).size if onehot else next(iter(self.cond.values())).size
        if resume is not None:
            self.agent = SACNGMMAgent.load(resume, cond_dim=cond_dim, act_dim=act_dim)
            self.cfg = replace(self.agent.cfg, seed=cfg.seed)
        else:
            self.agent = SACNGMMAgent(cfg, cond_dim, act_dim)
            self.cfg = cfg
        self.out = Path(out)
        self.env_fn = env_fn
        self.record_bags = record_bags
        self.run_info = dict(run_info or {})
        self.replay = ImageReplay(capacity or self.cfg.buffer_size, self.agent.low_dim, act_dim)
        # A resumed (or fine-tuned) agent acts from its first decision: uniform random deltas
        # would only undo what it learned. The replay still fills for learning_starts decisions.
        self.random_warmup = resume is None and not self.cfg.residual_init
        self._snapshots: tuple[int, ...] = ()

    def low_of(self, skill: str, ee_pose: np.ndarray) -> np.ndarray:
        """The image-free observation part from a skill id and pose (the bag reader's view)."""
        return self.agent.low({"ee_pose": ee_pose, "skill_params": self.cond[skill], "skill": one_hot(skill)})

    # -- online: collect + learn ------------------------------------------------------
    def run(self, steps: int, save_every: int = 1000,
            progress: Callable[[SSPProgress], None] | None = None,
            snapshots: tuple[int, ...] = ()) -> dict[str, Any]:
        """Collect ``steps`` decisions (all workers together) and learn; returns the summary
        written to ``out/summary.json``. ``progress`` is called after each step of all workers;
        at each decision count in ``snapshots`` the agent is also kept in ``agent_at_<N>/``
        (e.g. the half-budget agent that task fine-tuning starts from)."""
        self._snapshots = tuple(sorted(int(n) for n in snapshots))
        if self.env_fn is None:
            raise SkillgraphError("this SSPTrainer has no env factory: it can only learn from bags")
        torch.set_num_threads(1)  # small batches on 2 shared cores: one thread is far faster
        self.out.mkdir(parents=True, exist_ok=True)
        stopped = None
        with ExitStack() as stack:
            envs = self.env_fn()
            stack.callback(envs.close)
            workers = envs.num_envs
            writer = self._open_writer(stack, workers)
            run = _Run(stack.enter_context(closing(EpisodeLog(self.out / "log.csv"))), writer)
            try:
                self._collect(envs, steps, save_every, run, progress)
                run.restarts = int(getattr(envs, "restarts", 0))
            except NonFiniteError as exc:
                stopped = (f"stopped on non-finite values at decision {run.decisions}: {exc}; "
                           f"the last saved checkpoint is kept")
                logger.warning("%s", stopped)
        elapsed = time.perf_counter() - run.t0
        if stopped is None:
            self.agent.save(self.out / "agent", {"decisions": run.decisions})
        summary = self._online_summary(run, workers, elapsed, stopped)
        (self.out / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
        return summary

    def _collect(self, envs: VectorEnv, steps: int, save_every: int, run: _Run,
                 progress: Callable[[SSPProgress], None] | None) -> None:
        cfg, agent, n = self.cfg, self.agent, envs.num_envs
        envs.action_space.seed(cfg.seed)
        obs, info = envs.reset(seed=cfg.seed)
        episodes = [self._start_episode(i, obs, info, run) for i in range(n)]
        while run.decisions < steps:
            if run.decisions < cfg.learning_starts and self.random_warmup:
                actions = envs.action_space.sample()
            else:
                actions = agent.act_batch(obs)
            envs.step_async(actions)
            # Learn while the workers simulate: the overlap is what uses both cores.
            if run.decisions >= cfg.learning_starts:
                for _ in range(n * cfg.updates_per_step):
                    run.last_losses = agent.update(self.replay)
            step = _Step(obs, actions, *envs.step_wait())
            for i in range(n):
                episodes[i] = self._store(step, i, episodes[i], run)
            obs = step.next_obs
            if run.decisions // save_every != (run.decisions - n) // save_every:
                self.agent.save(self.out / "agent", {"decisions": run.decisions})
            for at in self._snapshots:
                if run.decisions - n < at <= run.decisions:
                    self.agent.save(self.out / f"agent_at_{at}", {"decisions": run.decisions})
            if progress is not None:
                recent = run.successes[-SUCCESS_WINDOW:]
                progress(SSPProgress(run.decisions, run.decisions / (time.perf_counter() - run.t0),
                                     float(np.mean(recent)) if recent else None))

    def _store(self, step: _Step, i: int, ep: _Episode, run: _Run) -> _Episode:
        """Worker i's transition into the replay (and the bag); returns the episode it is in next."""
        if step.restarted(i):  # the worker died: its step never happened and its episode is dropped
            run.decisions += 1
            run.dropped_episodes += 1
            logger.warning("worker %d died; episode %d dropped, its env started again", i, ep.index)
            return self._start_episode(i, step.next_obs, step.info, run)
        agent, nxt = self.agent, step.next_of(i)
        terminated, truncated = bool(step.terminated[i]), bool(step.truncated[i])
        self.replay.add(agent.low(_row(step.obs, i)), step.obs["gripper_image"][i], step.actions[i],
                        float(step.reward[i]), agent.low(nxt), nxt["gripper_image"], terminated, truncated)
        control_steps, success = step.outcome(i)
        if run.writer is not None:
            next_stamp = run.writer.observation(nxt["ee_pose"], nxt["gripper_image"])
            run.writer.transition(
                delta=self._delta(ep.skill, step.actions[i]), env=i, episode=ep.index,
                decision=run.decisions, skill=ep.skill, episode_seed=ep.seed, reward=step.reward[i],
                terminated=terminated, truncated=truncated, success=success, control_steps=control_steps,
                obs_stamp_ns=ep.obs_stamp_ns, next_obs_stamp_ns=next_stamp)
            ep.obs_stamp_ns = next_stamp
        ep.ret += float(step.reward[i])
        run.decisions += 1
        if not step.done(i):
            return ep
        run.successes.append(success)
        run.log.row(ep.index, run.decisions, i, ep.skill, int(success), control_steps, ep.ret,
                    round(time.perf_counter() - run.t0, 2), ep.prev_skill, ep.seed)
        return self._start_episode(i, step.next_obs, step.info, run)

    def _delta(self, skill: str, action: np.ndarray) -> np.ndarray:
        space = self.spaces[skill]
        return space.from_action(skill_action(space, action))

    def _start_episode(self, i: int, obs: Mapping[str, np.ndarray], info: Mapping[str, Any], run: _Run) -> _Episode:
        """Worker i's new episode, from its reset observation and info."""
        ep = _Episode(index=run.episodes_started, skill=str(info["skill"][i]),
                      prev_skill=str(info["prev_skill"][i]), seed=int(info["episode_seed"][i]))
        run.episodes_started += 1
        run.chained += bool(ep.prev_skill)
        run.prefix_steps += int(info["prefix_steps"][i])
        if run.writer is not None:  # the reset observation starts the episode's transitions
            ep.obs_stamp_ns = run.writer.observation(obs["ee_pose"][i], obs["gripper_image"][i])
        return ep

    def _open_writer(self, stack: ExitStack, workers: int) -> RolloutBagWriter | None:
        if self.record_bags is None:
            return None
        meta = {"seed": str(self.cfg.seed), "workers": str(workers), "config": json.dumps(asdict(self.cfg))}
        return stack.enter_context(RolloutBagWriter(self.record_bags, meta))

    def _online_summary(self, run: _Run, workers: int, elapsed: float, stopped: str | None) -> dict[str, Any]:
        s = run.successes
        return {
            "algorithm": "sac-n-gmm", "mode": "online", **self.run_info,
            "chained_episodes": run.chained, "prefix_control_steps": run.prefix_steps,
            "decisions": run.decisions, "control_steps_approx": MACRO_STEP * run.decisions,
            "episodes_finished": len(s), "workers": workers,
            "episodes_dropped": run.dropped_episodes, "worker_restarts": run.restarts,
            "success_rate_last_50": float(np.mean(s[-SUCCESS_WINDOW:])) if s else None,
            "elapsed_s": round(elapsed, 1), "decisions_per_s": run.decisions / elapsed if elapsed else None,
            "sac_updates": self.agent.sac.updates,
            "rollout_bag": str(self.record_bags) if self.record_bags else None,
            "config": asdict(self.cfg), "versions": versions(), "stopped": stopped, "last_losses": run.last_losses,
        }

    # -- offline: bags -> buffer -> updates ---------------------------------------------
    def run_from_bags(self, bags: list[Path], updates: int,
                      progress: Callable[[int], None] | None = None) -> dict[str, Any]:
        """Fill the replay from rollout bags, then run ``updates`` gradient updates (no env);
        returns the summary written to ``out/summary.json``. ``progress(updates_done)`` after each."""
        torch.set_num_threads(1)
        self.out.mkdir(parents=True, exist_ok=True)
        t0 = time.perf_counter()
        n = fill_replay(bags, self.replay, self.spaces, self.low_of)
        t_fill = time.perf_counter() - t0
        if n == 0:
            raise SkillgraphError(f"the bags hold no transitions: {', '.join(map(str, bags))}")
        if n < self.cfg.batch_size:  # nothing else adds any: every update would draw the same few again
            raise SkillgraphError(f"the bags hold {n} transitions, fewer than one batch ({self.cfg.batch_size}): "
                                  f"{', '.join(map(str, bags))}; record more rollouts or give a smaller --batch-size")
        stopped, last, done = None, {}, 0
        try:
            for done in range(updates):
                last = self.agent.update(self.replay)
                if progress is not None:
                    progress(done + 1)
            done = updates
        except NonFiniteError as exc:
            stopped = f"stopped on non-finite values at update {done}: {exc}; nothing saved"
            logger.warning("%s", stopped)
        if stopped is None:
            self.agent.save(self.out / "agent", {"updates_from_bags": done, "bags": [str(b) for b in bags]})
        elapsed = time.perf_counter() - t0
        summary = {"algorithm": "sac-n-gmm", "mode": "from-bags", "bags": [str(b) for b in bags],
                   "transitions": n, "fill_s": round(t_fill, 2), "updates": done, "elapsed_s": round(elapsed, 1),
                   "config": asdict(self.cfg), "versions": versions(), "stopped": stopped, "last_losses": last}
        (self.out / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
        return summary
