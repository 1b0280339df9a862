"""Every command answers --help, and a bad parameter is a clear error (exit 2), not a traceback."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow  # every console script started in a subprocess

BIN = Path(sys.executable).parent

HELP = {
    "skillgraph": ["run"],
    "skillgraph-sim-bridge": ["lockstep_timeout_s", "image_every", "task", "--ros-args"],
    "skillgraph-skill-executor": ["skills_dir", "sync_refiner", "macro_step"],
    "skillgraph-skill-refiner": ["policy", "macro_step"],
    "skillgraph-sequencer": ["task", "max_steps", "stop_on_failure"],
    "skillgraph-demos": ["--skill", "--count", "--check"],
    "skillgraph-fit": ["--demos", "--all", "--k"],
    "skillgraph-eval": ["--policy", "--task-trials"],
    "skillgraph-bag": ["info", "echo"],
    "skillgraph-stack-bridge": ["episodes", "action_timeout_s", "wait_for_recorder"],
    "skillgraph-scheduler": ["mode", "xi", "checkpoint"],
    "skillgraph-actor": ["checkpoint", "greedy", "xi"],
    "skillgraph-train": ["sac-n-gmm", "n-sac-gmm", "sac-q"],
    "skillgraph-push-skill": ["--domain-id", "load_skill", "next start"],
}


def _run(args: list[str], timeout: float = 60) -> subprocess.CompletedProcess:
    exe = BIN / args[0]
    assert exe.exists(), f"{exe} missing: is the project installed (pip install -e .)?"
    return subprocess.run([str(exe), *args[1:]], capture_output=True, text=True, timeout=timeout,
                          stdin=subprocess.DEVNULL)


@pytest.mark.parametrize("script", sorted(HELP))
def test_help(script):
    out = _run([script, "--help"])
    assert out.returncode == 0, out.stderr
    for word in HELP[script]:
        assert word in out.stdout, (script, word)


def test_skillgraph_run_help_lists_the_options():
    out = _run(["skillgraph", "run", "--help"])
    assert out.returncode == 0
    for word in ("--task", "--record", "--policy", "n-gmm", "sac-n-gmm", "--seed"):
        assert word in out.stdout


@pytest.mark.parametrize("args, message", [
    (["skillgraph-sim-bridge", "--ros-args", "-p", "mode:=sideways"], "mode"),
    (["skillgraph-sim-bridge", "--ros-args", "-p", "seed:=-4"], "seed"),
    (["skillgraph-sequencer", "--ros-args", "-p", "task:=AXB"], "'X'"),
    (["skillgraph-skill-executor", "--ros-args", "-p", "macro_step:=0"], "macro_step"),
    (["skillgraph-scheduler", "--ros-args", "-p", "mode:=greedy"], "mode"),
    (["skillgraph-actor", "--ros-args", "-p", "checkpoint:=no/such/agent"], "checkpoint"),
    (["skillgraph-stack-bridge", "--ros-args", "-p", "episodes:=0"], "episodes"),
    (["skillgraph-skill-refiner", "--ros-args", "-p", "policy:=policies/sac_n_gmm/agent", "-p", "use_image:=false"],
     "needs the gripper image"),
])
def test_bad_parameters_are_clear_errors(args, message, tmp_path):
    import os

    from ros_helpers import reserve_domain_id

    exe = BIN / args[0]
    with reserve_domain_id() as domain:
        env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
        out = subprocess.run([str(exe), *args[1:]], capture_output=True, text=True, timeout=60, env=env,
                             stdin=subprocess.DEVNULL, cwd=Path(__file__).resolve().parents[2])
    assert out.returncode != 0
    text = out.stdout + out.stderr
    assert message in text, text[-2000:]
    assert "Traceback" not in text, text[-2000:]


def test_skillgraph_run_refuses_an_unknown_task_and_a_missing_policy():
    out = _run(["skillgraph", "run", "--task", "AQ"])
    assert out.returncode == 2 and "'Q'" in out.stderr
    out = _run(["skillgraph", "run", "--policy", "sac-n-gmm", "--refiner", "/nonexistent/agent"])
    assert out.returncode == 2 and "trained agent" in out.stderr
