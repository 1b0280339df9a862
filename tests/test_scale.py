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
    from ros_nodes.cli.evaluate import evaluate

    result = evaluate(SKILLS_DIR, "n-gmm", 1, 1, [0], ["AB"], 2, **engine)
    return json.loads(json.dumps(result, sort_keys=True))


@pytest.fixture(scope="module")
def local_result():
    return _evaluate(engine="local")


def test_ray_evaluation_equals_the_local_pool(local_result):
    assert _evaluate(engine="ray") == local_result
    assert local_result["per_task"]["AB"]["trials_per_seed"] == 1


def test_two_node_cluster_on_loopback_gives_the_same_results(local_result):
    from ray.cluster_utils import Cluster

    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 1})
    try:
        cluster.add_node(num_cpus=1)
        cluster.wait_for_nodes()
        with job_pool("ray", 2, address=cluster.address) as pool:
            nodes = {p.split(":")[0] for p in pool.placement()}
            assert len(nodes) == 2, f"one actor per node expected, got {pool.placement()}"
        assert _evaluate(engine="ray", ray_address=cluster.address) == local_result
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
    with pytest.raises(EngineError, match=r"10\.255\.255\.1:6379"):
        with job_pool("ray", 1, address="10.255.255.1:6379", connect_timeout_s=2.0):
            pass
    assert time.monotonic() - t0 < 30
    with pytest.raises(EngineError, match="127.0.0.1:1 does not answer"):
        with job_pool("ray", 1, address="127.0.0.1:1"):
            pass


def test_the_eval_cli_refuses_bad_engine_options(capsys):
    from ros_nodes.cli.evaluate import main

    assert main(["--engine", "ray", "--ray-address", "127.0.0.1:1", "--skill-trials", "1", "--task-trials", "1",
                 "--tasks", "A", "--seeds", "0", "--out", "/nonexistent-never-written"]) == 2
    assert "127.0.0.1:1 does not answer" in capsys.readouterr().err
    assert main(["--ray-address", "auto", "--tasks", "A", "--out", "/nonexistent-never-written"]) == 2
    assert "--ray-address needs --engine ray" in capsys.readouterr().err
