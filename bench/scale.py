"""Collection on Ray against the peers it replaces, all in one run on this machine.

    python bench/scale.py                # ~3 minutes, writes bench/scale.json

SAC-Q decisions/s (one decision = one action of one env step; the stacking env,
``skillgraph/Stack-v0``, 120-action episodes, a frozen seeded policy, state observations),
collecting ``--episodes`` whole episodes per measurement, ``--rounds`` rounds with the
variants interleaved so machine noise hits each alike, medians reported:

* ``async_vector_2``: gymnasium's ``AsyncVectorEnv`` with 2 env processes, the policy run for
  both in this process every step (what the SAC-N-GMM trainer uses today);
* ``ray_2`` / ``ray_1``: ``skillgraph.sacq.collect`` on 2 / 1 Ray actors (Ray started here);
* ``local_2``: the same jobs on 2 forked processes (``--engine local``);
* ``cluster_2``: 2 Ray actors on the two nodes of a loopback test cluster
  (``ray.cluster_utils.Cluster``, one CPU per node), after the rounds above;
* ``ssp_*``: SSP (SAC-N-GMM) decisions/s -- one decision is a 16-control-step macro-step of
  the refinement env -- of the trainer's vector env with random actions: ``AsyncVectorEnv``
  with 2 env processes against ``RayVectorEnv`` with 2 and 1 actors.

Pools are started (actors, env, torch import) and warmed up with one round before timing:
the rates are steady state. Also measured: the weight broadcast (a job carrying the policy
snapshot through ``share()`` against the same job without it, round trip, median of 20) and
the learner's idle fraction in a short ``skillgraph-train sac-q --workers 2 --engine ray``
run (the time it waits on the workers over its training time).

Goals (issue 16): ray_2 / async_vector_2 >= 0.9; ray_2 / ray_1 >= 1.7; cluster_2 / ray_2 >= 0.85;
the same two for SSP.
"""

from __future__ import annotations

import functools
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import benchlib  # bench/benchlib.py, first: it puts this checkout on sys.path
import numpy as np
import torch

from skillgraph.sacq.agent import SACQAgent, SACQConfig
from skillgraph.sacq.collect import EpisodeJob, collect, init_worker, load_snapshot, take_snapshot
from skillgraph.sacq.scheduler import make_scheduler
from skillgraph.scale.engines import job_pool
from skillgraph_cli.train_sacq import _make_env

ENV_ID, HORIZON = "skillgraph/Stack-v0", 120


def _setup(seed: int):
    env_fn = functools.partial(_make_env, ENV_ID, HORIZON)
    env = env_fn()
    cfg = SACQConfig(obs_dim=int(env.observation_space.shape[0]), horizon=HORIZON, seed=seed)
    env.close()
    agent = SACQAgent(cfg)
    scheduler = make_scheduler(cfg.method, cfg.xi, cfg.horizon, intentions=cfg.intentions, main=cfg.main_intention)
    return env_fn, cfg, agent, scheduler, take_snapshot(agent, scheduler)


def _jobs(n: int, first: int) -> list[EpisodeJob]:
    return [EpisodeJob(index=i, reset_seed=first + i, action_seed=10_000 + first + i) for i in range(n)]


def _timed_collect(pool, jobs, snap) -> float:
    t0 = time.perf_counter()
    eps = collect(pool, jobs, snap)
    dt = time.perf_counter() - t0
    return sum(len(e) for e in eps) / dt


def _pool_rate(engine: str, workers: int, env_fn, cfg, snap, episodes: int, first: int, address=None) -> float:
    with job_pool(engine, workers, init_worker, (env_fn, cfg), address) as pool:
        collect(pool, _jobs(workers, first - 1000), snap)  # warm-up: every worker built its env
        return _timed_collect(pool, _jobs(episodes, first), snap)


def _async_vector_rate(env_fn, cfg, snap, episodes: int, first: int) -> float:
    """2 env processes of gymnasium, the policy and the scheduler run here for both."""
    import gymnasium as gym

    agent = SACQAgent(cfg)
    scheduler = make_scheduler(cfg.method, cfg.xi, cfg.horizon, intentions=cfg.intentions, main=cfg.main_intention)
    load_snapshot(agent, scheduler, snap)
    vec = gym.vector.AsyncVectorEnv([env_fn, env_fn], context="fork")
    rng = np.random.default_rng(first)
    try:
        vec.reset(seed=[first - 1000, first - 999])
        for _ in range(HORIZON):  # warm-up episode pair
            vec.step(np.zeros(2, np.int64))
        n, t0 = 0, time.perf_counter()
        for pair in range(episodes // 2):
            obs, _ = vec.reset(seed=[first + 2 * pair, first + 2 * pair + 1])
            schedules: list[list[int]] = [[], []]
            for t in range(HORIZON):
                actions = np.zeros(2, np.int64)
                for i in range(2):
                    if t % cfg.xi == 0:
                        schedules[i].append(scheduler.choose(schedules[i], rng))
                    actions[i] = agent.act(obs[i], schedules[i][-1], rng)[0]
                obs, _, _, _, _ = vec.step(actions)
                n += 2
        return n / (time.perf_counter() - t0)
    finally:
        vec.close()


def _ssp_rate(engine: str, workers: int, decisions: int, address=None) -> float:
    """SSP decisions/s (one decision = one 16-control-step macro-step of the refinement env)
    of the vector env the SAC-N-GMM trainer builds, random actions, after a warm-up step."""
    from gymnasium.vector import AutoresetMode

    from policies import SKILLS_DIR
    from skillgraph_cli.train import _vector_env

    envs = _vector_env(SKILLS_DIR, workers, None, False, engine=engine, ray_address=address)
    try:
        assert envs.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
        envs.action_space.seed(0)
        envs.reset(seed=0)
        envs.step(envs.action_space.sample())  # warm-up
        n, t0 = 0, time.perf_counter()
        while n < decisions:
            envs.step_async(envs.action_space.sample())
            envs.step_wait()
            n += workers
        return n / (time.perf_counter() - t0)
    finally:
        envs.close()


def _broadcast_latency(env_fn, cfg, snap, repeats: int = 20) -> dict[str, float]:
    """Round trip of a job with the snapshot (put once with share()) minus one without it."""
    def touch(x):
        return 0 if x is None else len(x.actor)

    with job_pool("ray", 2, init_worker, (env_fn, cfg)) as pool:
        pool.submit(touch, None).result()
        with_s, without_s = [], []
        for _ in range(repeats):
            t0 = time.perf_counter()
            pool.submit(touch, None).result()
            without_s.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            ref = pool.share(snap)
            pool.submit(touch, ref).result()
            with_s.append(time.perf_counter() - t0)
    size = sum(v.nbytes for v in snap.actor.values())
    return {"snapshot_bytes": int(size), "job_with_snapshot_ms": round(1e3 * statistics.median(with_s), 3),
            "job_without_ms": round(1e3 * statistics.median(without_s), 3),
            "broadcast_latency_ms": round(1e3 * (statistics.median(with_s) - statistics.median(without_s)), 3)}


def _learner_idle(steps: int) -> dict:
    from skillgraph_cli.train_sacq import build_parser

    with tempfile.TemporaryDirectory() as d:
        args = build_parser().parse_args(["sac-q", "--steps", str(steps), "--seed", "0", "--workers", "2",
                                          "--engine", "ray", "--eval-episodes", "0", "--no-progress",
                                          "--out", str(Path(d) / "run")])
        if args.func(args) != 0:
            raise RuntimeError("the training run for the learner's idle fraction failed")
        s = json.loads((Path(d) / "run" / "summary.json").read_text())
    return {"steps": steps, "learner_idle_fraction": s["learner_idle_fraction"], "actions_per_s": s["actions_per_s"],
            "update_to_data": s["update_to_data"], "updates": s["updates"]}


def main() -> int:
    ap = benchlib.parser(__doc__, __file__)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--episodes", type=int, default=16, help="episodes per measurement (even)")
    ap.add_argument("--train-steps", type=int, default=6000, help="actions of the idle-fraction training run")
    ap.add_argument("--ssp-decisions", type=int, default=200, help="SSP decisions per measurement")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    if args.episodes < 2 or args.episodes % 2:
        ap.error("--episodes must be even and >= 2")
    os.environ.setdefault("RAY_worker_niceness", "0")
    torch.set_num_threads(1)  # as the trainers and the workers: tiny nets on 2 shared cores
    load_watch = benchlib.start()
    env_fn, cfg, _, _, snap = _setup(args.seed)
    rounds = []
    for r in range(args.rounds):
        first = 100_000 * (r + 1)
        row = {"async_vector_2": _async_vector_rate(env_fn, cfg, snap, args.episodes, first),
               "ray_2": _pool_rate("ray", 2, env_fn, cfg, snap, args.episodes, first),
               "ray_1": _pool_rate("ray", 1, env_fn, cfg, snap, args.episodes, first),
               "local_2": _pool_rate("local", 2, env_fn, cfg, snap, args.episodes, first)}
        rounds.append({k: round(v, 1) for k, v in row.items()})
        print(f"round {r}: {rounds[-1]}", flush=True)

    from ray.cluster_utils import Cluster

    cluster_rates = []
    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 1})
    try:
        cluster.add_node(num_cpus=1)
        cluster.wait_for_nodes()
        for r in range(args.rounds):
            cluster_rates.append(round(_pool_rate("ray", 2, env_fn, cfg, snap, args.episodes, 100_000 * (r + 1),
                                                  address=cluster.address), 1))
            print(f"cluster round {r}: {cluster_rates[-1]}", flush=True)
    finally:
        import ray

        if ray.is_initialized():
            ray.shutdown()
        cluster.shutdown()
    ssp_rounds = []
    for r in range(args.rounds):
        row = {"ssp_async_vector_2": _ssp_rate("local", 2, args.ssp_decisions),
               "ssp_ray_2": _ssp_rate("ray", 2, args.ssp_decisions),
               "ssp_ray_1": _ssp_rate("ray", 1, args.ssp_decisions)}
        ssp_rounds.append({k: round(v, 2) for k, v in row.items()})
        print(f"ssp round {r}: {ssp_rounds[-1]}", flush=True)
    broadcast = _broadcast_latency(env_fn, cfg, snap)
    idle = _learner_idle(args.train_steps)

    median = benchlib.medians(rounds)
    median["cluster_2"] = statistics.median(cluster_rates)
    median.update(benchlib.medians(ssp_rounds))
    ratios = {"ray_2_over_async_vector_2": round(median["ray_2"] / median["async_vector_2"], 3),
              "ray_2_over_ray_1": round(median["ray_2"] / median["ray_1"], 3),
              "cluster_2_over_ray_2": round(median["cluster_2"] / median["ray_2"], 3),
              "local_2_over_async_vector_2": round(median["local_2"] / median["async_vector_2"], 3),
              "ssp_ray_2_over_async_vector_2": round(median["ssp_ray_2"] / median["ssp_async_vector_2"], 3),
              "ssp_ray_2_over_ray_1": round(median["ssp_ray_2"] / median["ssp_ray_1"], 3)}
    goals = {"ray_2_over_async_vector_2 >= 0.9": ratios["ray_2_over_async_vector_2"] >= 0.9,
             "ray_2_over_ray_1 >= 1.7": ratios["ray_2_over_ray_1"] >= 1.7,
             "cluster_2_over_ray_2 >= 0.85": ratios["cluster_2_over_ray_2"] >= 0.85,
             "ssp_ray_2_over_async_vector_2 >= 0.9": ratios["ssp_ray_2_over_async_vector_2"] >= 0.9,
             "ssp_ray_2_over_ray_1 >= 1.7": ratios["ssp_ray_2_over_ray_1"] >= 1.7}
    result = benchlib.header(__file__) | {
        "params": {"env": ENV_ID, "horizon": HORIZON, "episodes_per_measurement": args.episodes,
                   "rounds": args.rounds, "policy": f"SAC-Q agent, seeded init (seed {args.seed}), frozen",
                   "cluster": "ray.cluster_utils.Cluster, head + 1 node, 1 CPU each, loopback"},
        "decisions_per_s_median": {k: round(v, 1) for k, v in median.items()},
        "ratios": ratios, "goals_met": goals, "rounds": rounds, "cluster_rounds": cluster_rates,
        "ssp_rounds": ssp_rounds,
        "broadcast": broadcast, "learner": idle}
    benchlib.save(result, args.out, load_watch)
    print(json.dumps({k: result[k] for k in ("decisions_per_s_median", "ratios", "goals_met", "broadcast", "learner")},
                     indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
