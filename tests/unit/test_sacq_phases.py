"""skillgraph_cli.sacq_phases: a head's rewards from starts along the scripted expert's path."""

from __future__ import annotations

import json

import gymnasium as gym
import pytest

import sim_bridge.envs  # noqa: F401 - registers the skillgraph/* ids
from skillgraph.sacq.agent import SACQAgent, SACQConfig
from skillgraph.wire.intentions import INTENTIONS
from skillgraph_cli.sacq_phases import main


@pytest.fixture
def stack_agent(tmp_path):
    env = gym.make("skillgraph/Stack-v0", max_steps=40)
    cfg = SACQConfig(obs_dim=env.observation_space.shape[0], horizon=40, hidden=(16,), head_hidden=0,
                     extra={"env_id": "skillgraph/Stack-v0"})
    env.close()
    SACQAgent(cfg).save(tmp_path / "agent", extra=cfg.extra)
    return tmp_path / "agent"


def test_starts_along_the_expert_show_where_its_actions_left_the_scene(stack_agent, tmp_path, capsys):
    out = tmp_path / "phases"
    assert main([str(stack_agent), "--expert-steps", "0", "20", "--episodes", "2", "--out", str(out)]) == 0
    result = json.loads((out / "phases.json").read_text())
    assert (out / "phases.png").stat().st_size > 0
    plain, late = result["modes"]["greedy"]
    assert (plain["expert_steps"], late["expert_steps"]) == (0, 20)
    assert set(plain["fired"]) == set(INTENTIONS) and result["seeds"] == "800000..800001"
    # The plain start holds nothing; twenty expert actions have reached and lifted the green box.
    assert plain["held_at_start"]["lift"] == 0.0 and late["held_at_start"]["lift"] == 1.0
    assert "fraction of episodes in which each reward fired" in capsys.readouterr().out


@pytest.mark.parametrize(("args", "says"), [
    (["--expert-steps", "40"], "--expert-steps [40] leave no action of the 40-action horizon"),
    (["--expert-steps", "0", "--head", "fly"], "--head 'fly' is not an intention of the agent"),
    (["--expert-steps", "-1"], "every --expert-steps >= 0"),
])
def test_bad_starts_and_heads_are_one_line(stack_agent, capsys, args, says):
    assert main([str(stack_agent), "--episodes", "1", *args]) == 2
    err = capsys.readouterr().err
    assert says in err and "Traceback" not in err
