"""One graph started by two launchers in one ROS domain (``skillgraph run --nodes ... --join-domain``):
what a graph split over hosts does, on loopback. Each launcher starts its part, both wait for
the whole graph, both end with the task's result; a whole-graph reservation refuses a part
joining its domain, and a part's command line says it joins on purpose."""

from __future__ import annotations

import os
import subprocess
import sys
import time

import pytest

from ros_helpers import reserve_domain_id
from ros_nodes.launch.launcher import main, run_task
from ros_nodes.runtime.domains import DomainError, reserve_shared_domain_id

pytestmark = pytest.mark.slow  # node processes on DDS


def _part(domain: int, out, *nodes: str) -> subprocess.Popen:
    env = {**os.environ, "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    return subprocess.Popen([sys.executable, "-m", "ros_nodes.launch.launcher", "run", "--task", "A",
                             "--policy", "n-gmm",
                             "--no-images", "--timeout", "150", "--out", str(out), "--join-domain", str(domain),
                             "--nodes", *nodes], env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True)


def _split_run(tmp_path) -> tuple[list, list[str]]:
    with reserve_shared_domain_id() as domain:  # the parts join it; whole-graph runs and tests stay out
        parts = [_part(domain, tmp_path / "host_a", "sim_bridge")]
        # Apart by a moment, as on two hosts: DDS participants started in the same instant on
        # one host can race for the same participant port (seen: one launcher then saw nobody).
        time.sleep(3.0)
        parts.append(_part(domain, tmp_path / "host_b", "skill_executor", "sequencer"))
        outs = []
        try:
            for p in parts:
                outs.append(p.communicate(timeout=200)[0])
        finally:
            for p in parts:
                if p.poll() is None:
                    p.kill()
                    p.wait()
    return parts, outs


def test_two_launchers_run_one_graph_in_a_shared_domain(tmp_path):
    """Both launchers exit 0 with the task's result. (Its former miss, the sim_bridge part's
    monitor not seeing the other part before its short run ended, was Fast DDS matching a later
    participant at its next announcement, ~3 s on: see ros_nodes/runtime/fastdds_discovery.xml.)"""
    parts, outs = _split_run(tmp_path)
    for p, out in zip(parts, outs, strict=True):
        assert p.returncode == 0, "\n----\n".join(outs)
        assert "task A: 1/1 skills completed" in out and "graph connected: 3 nodes" in out, out
    assert "joining sequencer, skill_executor started elsewhere" in outs[0]
    assert "joining sim_bridge started elsewhere" in outs[1]
    logs_a = {f.name for f in (tmp_path / "host_a").glob("*/logs/*.log")}
    logs_b = {f.name for f in (tmp_path / "host_b").glob("*/logs/*.log")}
    assert logs_a == {"sim_bridge.log"} and logs_b == {"skill_executor.log", "sequencer.log"}


def test_a_part_cannot_join_a_domain_a_whole_run_holds(tmp_path):
    with (
        reserve_domain_id() as domain,
        pytest.raises(DomainError, match=f"ROS domain {domain} is reserved by a whole-graph"),
    ):
        run_task("A", only=["sim_bridge"], join_domain=domain, out=tmp_path, images=False, log=lambda *a: None)


@pytest.mark.parametrize("argv, msg", [
    (["--nodes", "sim_bridge"], "give the domain they share with --join-domain"),
    (["--join-domain", "42"], "--join-domain is for a launcher that starts part of a graph"),
    (["--nodes", "sim_bridge", "--join-domain", "42", "--domain-id", "42"], "a part joins with --join-domain"),
    (["--nodes", "simbridge", "--join-domain", "42"], "--nodes: simbridge not in this run's graph"),
    (["--scene", "stack", "--nodes", "stack_bridge", "--join-domain", "42"], "not --scene stack"),
])
def test_bad_split_command_lines_are_refused(argv, msg, tmp_path, capsys):
    assert main(["run", "--task", "A", "--policy", "n-gmm", "--no-images", "--out", str(tmp_path), *argv]) == 2
    assert msg in capsys.readouterr().err
