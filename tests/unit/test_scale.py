"""Scaling out on Ray (skillgraph.scale.engines): the evaluation's results do not depend on the
engine -- local process pool, Ray on this machine, or a two-node Ray cluster on loopback --
a dead Ray worker is replaced and its job run again, an unreachable cluster fails fast with
its address named, and no Ray process is left behind."""

from __future__ import annotations

import json
import time
from pathlib import Path

import pytest

from skillgraph.scale.engines import EngineError, job_pool

pytestmark = pytest.mark.slow  # Ray starts a raylet, a GCS and worker processes

ray = pytest.importorskip("ray")


def _ray_processes() -> list[str]:
    """Command lines of Ray's processes on this machine (read from /proc: no pgrep needed)."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            cmd = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:  # gone meanwhile, or not ours to read
            continue
        if any(k in cmd for k in ("raylet", "gcs_server", "ray::")):
            found.append(f"{entry.name} {cmd[:120]}")
    return found


@pytest.fixture(autouse=True)
def no_ray_left_behind(monkeypatch):
    monkeypatch.setenv("RAY_worker_niceness", "0")  # as job_pool sets it for a local Ray
    assert not ray.is_initialized()
    yield
    if ray.is_initialized():
        ray.shutdown()
    deadline = time.monotonic() + 20
    while _ray_processes() and time.monotonic() < deadline:
        time.sleep(0.5)
    assert not _ray_processes(), f"Ray processes left behind: {_ray_processes()}"


def _evaluate(**engine):
    from policies import SKILLS_DIR
    from skillgraph_cli.evaluate import evaluate

    result = evaluate(SKILLS_DIR, "n-gmm", 1, 1, [0], ["AB"], 2, **engine)
    return json.loads(json.dumps(result, sort_keys=True))


@pytest.fixture(scope="module")
def local_result():
    return _evaluate(engine="local")


def test_ray_evaluation_equals_the_local_pool(local_result):
    assert _evaluate(engine="ray") == local_result
    assert local_result["per_task"]["AB"]["trials_per_seed"] == 1


def test_two_node_cluster_on_loopback_gives_the_same_results(local_result, tmp_path):
    from ray.cluster_utils import Cluster

    rc, trained_here = _train(tmp_path, "here", "--workers", "2")
    assert rc == 0
    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 1})
    try:
        cluster.add_node(num_cpus=1)
        cluster.wait_for_nodes()
        with job_pool("ray", 2, address=cluster.address) as pool:
            nodes = {p.split(":")[0] for p in pool.placement()}
            assert len(nodes) == 2, f"one actor per node expected, got {pool.placement()}"
        assert _evaluate(engine="ray", ray_address=cluster.address) == local_result
        rc, on_cluster = _train(tmp_path, "cluster", "--workers", "2", "--engine", "ray", "--ray-address",
                                cluster.address)
        assert rc == 0 and on_cluster == trained_here
    finally:
        if ray.is_initialized():
            ray.shutdown()
        cluster.shutdown()


def test_a_dead_worker_is_replaced_and_its_job_run_again():
    with job_pool("ray", 2) as pool:
        assert pool.submit(pow, 2, 10).result(timeout=60) == 1024
        pool.kill_one()
        results = [pool.submit(pow, 3, k).result(timeout=60) for k in range(6)]
        assert results == [3 ** k for k in range(6)]
        assert pool.restarts >= 1


def test_an_unreachable_cluster_fails_fast_and_names_the_address():
    t0 = time.monotonic()
    with (
        pytest.raises(EngineError, match=r"10\.255\.255\.1:6379"),
        job_pool("ray", 1, address="10.255.255.1:6379", connect_timeout_s=2.0),
    ):
        pass
    assert time.monotonic() - t0 < 30
    with pytest.raises(EngineError, match="127.0.0.1:1 does not answer"), job_pool("ray", 1, address="127.0.0.1:1"):
        pass


def test_the_eval_cli_refuses_bad_engine_options(capsys):
    from skillgraph_cli.evaluate import main

    assert main(["--engine", "ray", "--ray-address", "127.0.0.1:1", "--skill-trials", "1", "--task-trials", "1",
                 "--tasks", "A", "--seeds", "0", "--out", "/nonexistent-never-written"]) == 2
    assert "127.0.0.1:1 does not answer" in capsys.readouterr().err
    assert main(["--ray-address", "auto", "--tasks", "A", "--out", "/nonexistent-never-written"]) == 2
    assert "--ray-address needs --engine ray" in capsys.readouterr().err


# -- SAC-Q collection workers (skillgraph.sacq.collect) ---------------------------------------
def _stack_collection():
    """A frozen policy (seeded init, its snapshot), the env factory and four jobs: two warm-up
    (uniform) and two with the policy."""
    import functools

    from skillgraph.sacq.agent import SACQAgent, SACQConfig
    from skillgraph.sacq.collect import EpisodeJob, take_snapshot
    from skillgraph.sacq.scheduler import make_scheduler
    from skillgraph_cli.train_sacq import _make_env

    env_fn = functools.partial(_make_env, "skillgraph/Stack-v0", 40)
    env = env_fn()
    cfg = SACQConfig(obs_dim=int(env.observation_space.shape[0]), horizon=40, xi=10, seed=5)
    env.close()
    agent = SACQAgent(cfg)
    snap = take_snapshot(agent, make_scheduler(cfg.method, cfg.xi, cfg.horizon, intentions=cfg.intentions,
                                               main=cfg.main_intention))
    jobs = [EpisodeJob(index=i, reset_seed=100 + i, action_seed=200 + i, random=i < 2) for i in range(4)]
    return env_fn, cfg, snap, jobs


def _same_episodes(a, b) -> None:
    import numpy as np

    assert [e.job for e in a] == [e.job for e in b]
    for x, y in zip(a, b, strict=True):
        assert x.schedule == y.schedule and x.success == y.success
        for name in x.steps:
            np.testing.assert_array_equal(x.steps[name], y.steps[name], err_msg=f"episode {x.job.index}: {name}")


def test_collected_episodes_do_not_depend_on_the_engine_and_survive_a_dead_worker():
    from skillgraph.sacq.collect import collect, init_worker

    env_fn, cfg, snap, jobs = _stack_collection()
    with job_pool("local", 2, init_worker, (env_fn, cfg)) as pool:
        local = collect(pool, jobs, snap)
    assert [len(e) for e in local] == [40] * 4
    assert all(set(e.steps["b"][:5]) == {1 / 8} for e in local[:2])  # warm-up: uniform actions
    assert all((e.steps["b"] > 0).all() and (e.steps["b"] <= 1).all() for e in local[2:])
    assert not (local[2].steps["actions"] == local[3].steps["actions"]).all()  # seeds differ, episodes too
    with job_pool("ray", 2, init_worker, (env_fn, cfg)) as pool:
        _same_episodes(collect(pool, jobs, snap), local)
        pool.kill_one()  # its replacement builds its own env and gives the same episodes
        _same_episodes(collect(pool, jobs, snap), local)
        assert pool.restarts >= 1


def _train(tmp_path: Path, name: str, *extra: str) -> tuple[int, list[dict]]:
    import csv

    from skillgraph_cli.train_sacq import build_parser

    args = build_parser().parse_args(["sac-q", "--steps", "480", "--max-steps", "40", "--xi", "10", "--seed", "3",
                                      "--learning-starts", "120", "--eval-every", "240", "--eval-episodes", "1",
                                      "--no-progress", "--out", str(tmp_path / name), *extra])
    rc = args.func(args)
    with open(tmp_path / name / "log.csv") as f:
        rows = [{k: v for k, v in r.items() if k != "wall_s"} for r in csv.DictReader(f)]
    return rc, rows


def test_training_with_ray_workers_equals_local_workers_and_resume_keeps_the_worker_count(tmp_path, capsys):
    rc, local = _train(tmp_path, "local", "--workers", "2")
    assert rc == 0 and len(local) == 12
    rc, on_ray = _train(tmp_path, "ray", "--workers", "2", "--engine", "ray")
    assert rc == 0 and on_ray == local
    summary = json.loads((tmp_path / "ray" / "summary.json").read_text())
    assert summary["collection"]["engine"] == "ray" and summary["collection"]["workers"] == 2
    rc, inline = _train(tmp_path, "inline")
    assert rc == 0 and inline != local  # in-learner collection updates within episodes: another run
    rc, _ = _train(tmp_path, "local", "--workers", "1", "--resume")
    assert rc == 2 and "collected with 2 worker(s)" in capsys.readouterr().err


def test_the_train_cli_refuses_bad_engine_options(tmp_path, capsys):
    from skillgraph_cli.train_sacq import build_parser

    for extra, msg in ((["--engine", "ray", "--ray-address", "127.0.0.1:1"], "127.0.0.1:1 does not answer"),
                       (["--ray-address", "auto"], "--ray-address needs --engine ray"),
                       (["--workers", "0"], "workers must be >= 1")):
        args = build_parser().parse_args(["sac-q", "--steps", "100", "--out", str(tmp_path / "x"), "--overwrite",
                                          *extra])
        assert args.func(args) == 2
        assert msg in capsys.readouterr().err


def test_bags_read_on_ray_workers_equal_those_read_here(tmp_path):
    """--from-bags DIR... with --engine ray reads one bag per job and merges them in the same
    order as reading them here (seedless shipped bags: the order given), array for array."""
    import numpy as np

    from skillgraph.sacq.bag import read_many
    from skillgraph_cli.train_sacq import build_parser

    bags = sorted(Path("recordings/demos_stack").glob("*/bag"))
    assert len(bags) == 2
    here, dropped_here = read_many(bags)
    with job_pool("ray", 2) as pool:
        there, dropped_there = read_many(bags, pool=pool)
    assert dropped_here == dropped_there and len(here) == len(there) == 200
    for a, b in zip(here, there, strict=True):
        assert (a.bag, a.episode, a.seed) == (b.bag, b.episode, b.seed)
        for name in ("obs", "actions", "behaviour_probs", "intentions", "rewards", "terminated", "truncated"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    args = build_parser().parse_args(["sac-q", "--from-bags", *map(str, bags), "--steps", "20", "--engine", "ray",
                                      "--workers", "2", "--no-progress", "--out", str(tmp_path / "offline")])
    assert args.func(args) == 0
    assert json.loads((tmp_path / "offline" / "summary.json").read_text())["episodes"] == 200


# -- SSP (SAC-N-GMM) collection on Ray actors (skillgraph.scale.ray_vector_env) ---------------
def test_ssp_on_ray_actors_equals_ssp_on_async_vector_env_and_on_a_two_node_cluster(tmp_path):
    """Same seeds: the same SSP run with its 2 envs in local processes (AsyncVectorEnv), in Ray
    actors here, and in Ray actors on the two nodes of a loopback cluster -- logged episode for
    episode and the replay array for array."""
    import csv

    import numpy as np
    from ray.cluster_utils import Cluster

    from policies import SKILLS_DIR
    from skillgraph.sacngmm.agent import SACNGMMConfig
    from skillgraph_cli import train

    cfg = SACNGMMConfig(latent_dim=8, ae_channels=(8, 8, 8, 8), hidden=(32, 32), learning_starts=10, batch_size=8,
                        buffer_size=1000, seed=3)

    def run(name: str, **engine):
        trainer = train.ssp_trainer(cfg, SKILLS_DIR, tmp_path / name, workers=2, capacity=64, **engine)
        summary = trainer.run(30, save_every=1000)
        assert summary["decisions"] == 30 and summary["stopped"] is None
        with open(tmp_path / name / "log.csv") as f:
            rows = [{k: v for k, v in r.items() if k != "wall_s"} for r in csv.DictReader(f)]
        return rows, trainer.replay.flat.contents()

    local_rows, local_replay = run("local")
    assert local_rows, "the run should finish episodes"

    def same(rows, replay):
        assert rows == local_rows
        for field in ("obs", "actions", "rewards", "next_obs", "terminated", "truncated"):
            np.testing.assert_array_equal(getattr(replay, field), getattr(local_replay, field), err_msg=field)

    same(*run("ray", engine="ray"))
    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 1})
    try:
        cluster.add_node(num_cpus=1)
        cluster.wait_for_nodes()
        same(*run("cluster", engine="ray", ray_address=cluster.address))
    finally:
        if ray.is_initialized():
            ray.shutdown()
        cluster.shutdown()


def test_a_dead_ssp_actor_is_replaced_its_episode_dropped_and_training_goes_on(tmp_path):
    from policies import SKILLS_DIR
    from skillgraph.sacngmm.agent import SACNGMMConfig
    from skillgraph_cli import train

    cfg = SACNGMMConfig(latent_dim=8, ae_channels=(8, 8, 8, 8), hidden=(32, 32), learning_starts=10, batch_size=8,
                        buffer_size=1000, seed=3)
    trainer = train.ssp_trainer(cfg, SKILLS_DIR, tmp_path / "run", workers=2, capacity=64, engine="ray")
    made = []
    make = trainer.env_fn
    trainer.env_fn = lambda: made.append(make()) or made[-1]
    killed = []

    def kill_once(p) -> None:
        if p.decisions >= 8 and not killed:
            made[0].kill_actor(1)
            killed.append(p.decisions)

    summary = trainer.run(30, save_every=1000, progress=kill_once)
    assert killed and summary["stopped"] is None and summary["decisions"] == 30
    assert summary["worker_restarts"] == 1 and summary["episodes_dropped"] == 1
    assert len(trainer.replay) == 29  # the lost step is no transition
