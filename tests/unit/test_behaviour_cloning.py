"""Behaviour cloning of a SAC-Q head (the diagnosis ladder's first rung): only the expert's own
actions are cloned, episodes are split whole, and a rule the data show is learned."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from skillgraph.errors import SkillgraphError
from skillgraph.sacq.agent import SACQAgent, SACQConfig
from skillgraph.sacq.bag import Trajectory
from skillgraph.sacq.behaviour_cloning import clone_head, confusions, expert_steps, split_episodes

OBS_DIM, N_ACTIONS, EPSILON = 8, 8, 0.2


def _episode(rng: np.random.Generator, i: int, t: int = 40) -> Trajectory:
    # The "expert": the index of the largest of the 8 observation values; epsilon-soft around it.
    obs = rng.normal(size=(t + 1, OBS_DIM)).astype(np.float32)
    expert = obs[:-1].argmax(1)
    uniform = rng.random(t) < EPSILON
    actions = np.where(uniform, rng.integers(0, N_ACTIONS, t), expert)
    b = np.where(actions == expert, 1 - EPSILON + EPSILON / N_ACTIONS, EPSILON / N_ACTIONS)
    return Trajectory(episode=i, obs=obs, actions=actions.astype(np.int64), behaviour_probs=b,
                      intentions=np.zeros(t, np.int64), rewards=np.zeros((t, 1), np.float32),
                      terminated=np.zeros(t, bool), truncated=np.zeros(t, bool))


def test_only_the_experts_actions_are_cloned_and_a_visible_rule_is_learned():
    rng = np.random.default_rng(0)
    episodes = [_episode(rng, i) for i in range(60)]
    train, val = split_episodes(episodes, 0.2, rng)
    assert len(val) == 12 and {t.episode for t in train}.isdisjoint({t.episode for t in val})
    obs, acts = expert_steps(train)
    assert np.array_equal(acts, obs.argmax(1))  # the uniform draws that missed the expert are gone
    cfg = SACQConfig(obs_dim=OBS_DIM, intentions=("main",), main_intention="main", hidden=(64,), head_hidden=0,
                     seed=0, method="main-only")
    agent = SACQAgent(cfg)
    fit = clone_head(agent, 0, (obs, acts), expert_steps(val), epochs=40, batch=64, lr=3e-3, rng=rng)
    assert fit.train_loss[-1] < fit.train_loss[0]
    assert fit.val_accuracy[-1] > 0.8, fit.val_accuracy  # chance: 1/8


def test_a_recording_without_expert_actions_is_refused():
    rng = np.random.default_rng(1)
    t = _episode(rng, 0)
    t.behaviour_probs[:] = 1.0 / N_ACTIONS  # a uniform policy's recording
    with pytest.raises(SkillgraphError, match="no expert steps"):
        expert_steps([t])
    with pytest.raises(SkillgraphError, match="validation fraction"):
        split_episodes([t], 1.0, rng)


class _LineEnv:
    """A 1-D walk on 0..4 for 6 steps: the expert always steps right (action 1)."""

    def reset(self, seed: int):
        self.x, self.t = 0.0, 0
        return np.array([self.x], np.float32), {}

    def step(self, action: int):
        self.x = min(4.0, max(0.0, self.x + (1.0 if action == 1 else -1.0)))
        self.t += 1
        return np.array([self.x], np.float32), 0.0, False, self.t >= 6, {"success": self.x == 4.0}


def test_dagger_labels_every_state_the_learner_visits_with_the_experts_action():
    from sim_bridge.expert_relabel import relabel_visits

    visits = relabel_visits(_LineEnv(), lambda o: 0, lambda o: 1, seeds=[5, 6])  # a learner that always errs
    obs, acts = visits.arrays()
    assert obs.shape == (12, 1) and np.all(obs == 0.0)  # it never left the start: those are the states labelled
    assert np.all(acts == 1) and visits.agreed == 0 and visits.successes == 0 and visits.episodes == 2
    right = relabel_visits(_LineEnv(), lambda o: 1, lambda o: 1, seeds=[0])
    assert right.agreed == 6 and right.successes == 1 and list(right.arrays()[0][:, 0]) == [0, 1, 2, 3, 4, 4]


@pytest.mark.slow
def test_the_bc_command_runs_dagger_rounds_on_the_stacking_scene(tmp_path):
    import json
    from pathlib import Path

    from skillgraph_cli import sacq_bc

    out = tmp_path / "bc"
    bags = Path(__file__).resolve().parents[2] / "recordings" / "demos_stack" / "expert_eps0.2_seed100000"
    assert sacq_bc.main([str(bags), "--scene", "stack", "--out", str(out),
                         "--epochs", "1", "--dagger-rounds", "1", "--dagger-episodes", "1",
                         "--dagger-first-seed", "810000"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    (r,) = summary["dagger"]["rounds"]
    assert r["visited"] == 120 and r["seeds"] == [810000, 810000]  # one 120-action stacking episode
    assert summary["expert_steps"]["train"] == r["train_steps"]  # the last clone saw the relabelled steps too
    assert (out / "agent" / "config.json").is_file()


@pytest.mark.slow
def test_the_bc_command_clones_on_the_cued_observation_and_saves_an_agent_of_the_cued_env(tmp_path, capsys):
    import json
    from pathlib import Path

    from sim_bridge.assembly.observation import PREDICATE_SIZE, STATE_SIZE
    from skillgraph_cli import sacq_bc

    out = tmp_path / "bc"
    bag = Path(__file__).resolve().parents[2] / "recordings" / "demos_assembly" / "expert_eps0.1_forward_seed400000"
    assert sacq_bc.main([str(bag), "--cues", "--out", str(out), "--epochs", "1"]) == 0
    config = json.loads((out / "agent" / "config.json").read_text())
    assert config["config"]["obs_dim"] == STATE_SIZE + PREDICATE_SIZE
    assert config["extra"]["env_id"] == "skillgraph/AssemblyCues-v0"
    stack = Path(__file__).resolve().parents[2] / "recordings" / "demos_stack" / "expert_eps0.2_seed100000"
    assert sacq_bc.main([str(stack), "--scene", "stack", "--cues", "--out", str(tmp_path / "no")]) == 2
    assert "--cues is the assembly's" in capsys.readouterr().err


def test_bad_dagger_options_are_refused_before_anything_is_written(tmp_path, capsys):
    from skillgraph_cli import sacq_bc

    for bad in (["--dagger-rounds", "-1"], ["--dagger-rounds", "1", "--dagger-episodes", "0"]):
        with pytest.raises(SystemExit) as exit_:
            sacq_bc.main([str(tmp_path), "--out", str(tmp_path / "bc"), *bad])
        assert exit_.value.code == 2
        assert "--dagger-rounds must be >= 0 and --dagger-episodes >= 1" in capsys.readouterr().err
        assert not (tmp_path / "bc").exists()


def test_confusions_count_which_expert_action_the_clone_took_for_which():
    cfg = SACQConfig(obs_dim=OBS_DIM, intentions=("main",), main_intention="main", hidden=(8,), head_hidden=0,
                     seed=0, method="main-only")
    agent = SACQAgent(cfg)
    obs = np.eye(OBS_DIM, dtype=np.float32)[[0, 1, 2, 3, 4, 5]]
    with torch.no_grad():
        clone = agent.actor(agent.normalize(torch.as_tensor(obs)))[:, 0].argmax(-1).numpy()
    expert = (clone + np.array([0, 0, 1, 1, 1, 2])) % N_ACTIONS  # two agree, three off by one, one by two
    names = [f"a{i}" for i in range(N_ACTIONS)]
    got = confusions(agent, 0, (obs, expert), names)
    assert sum(c["steps"] for c in got) == 4
    for c in got:
        assert c["share_of_steps"] == round(c["steps"] / 6, 4)
        assert any(names[e] == c["expert"] and names[p] == c["clone"] for e, p in zip(expert, clone, strict=True))
    assert [c["steps"] for c in got] == sorted((c["steps"] for c in got), reverse=True)
