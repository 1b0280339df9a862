"""One part of the gear assembly as the whole task (the SAC-Q ladder's rung (b)): the env's
intentions and rewards are that part's, and expert bags of the whole assembly read as it."""

from __future__ import annotations

from pathlib import Path

import gymnasium
import numpy as np
import pytest

import sim_bridge.envs  # noqa: F401 - registers the ids
from sim_bridge.assembly.env import AssemblyEnv
from sim_bridge.assembly.expert import AssemblyExpert
from sim_bridge.assembly.rewards import INTENTIONS
from skillgraph.errors import BagError
from skillgraph.sacq.bag import read_trajectories

REPO = Path(__file__).resolve().parents[2]
SPACER_A = ("lift_spacer_a", "near_spacer_a", "placed_spacer_a")


def test_a_part_task_has_that_parts_intentions_and_the_same_scene():
    env = gymnasium.make("skillgraph/AssemblySpacerA-v0").unwrapped
    whole = AssemblyEnv()
    try:
        assert env.intentions == SPACER_A and env.main_intention == "placed_spacer_a" and env.max_steps == 100
        expert = AssemblyExpert()
        obs, info = env.reset(seed=3)
        obs_w, info_w = whole.reset(seed=3)
        cols = [INTENTIONS.index(n) for n in SPACER_A]
        placed_at = None
        for t in range(100):
            a = expert.act(obs)
            obs, r, _, trunc, info = env.step(a)
            obs_w, _, _, _, info_w = whole.step(a)
            assert np.array_equal(obs, obs_w) and np.array_equal(info["rewards"], info_w["rewards"][cols])
            assert r == info["rewards"][2] and info["success"] == (r > 0) and info["placed"] == info_w["placed"]
            if r > 0 and placed_at is None:
                placed_at = t
        assert trunc and placed_at is not None  # the expert places spacer a within the 100 actions
    finally:
        env.close()
        whole.close()
    with pytest.raises(ValueError, match="task must be .assemble., a shaft"):
        AssemblyEnv(task="spacer_z")


@pytest.mark.slow
def test_a_whole_assembly_bag_reads_as_one_part_and_another_scenes_is_refused():
    from skillgraph.sacq.bag import retarget

    bag = REPO / "recordings" / "demos_assembly" / "expert_eps0.1_forward_seed400000" / "bag"
    whole = read_trajectories(bag)
    env = gymnasium.make("skillgraph/AssemblySpacerA-v0").unwrapped
    try:
        assert env.intentions == SPACER_A
        part = retarget(whole.trajectories, whole.intentions, env.intentions, env.task_rewards)
    finally:
        env.close()
    assert len(part) == len(whole.trajectories)
    cols = [whole.intentions.index(n) for n in SPACER_A]
    for w, p in zip(whole.trajectories[:5], part[:5], strict=True):
        assert np.array_equal(p.rewards, w.rewards[:, cols]) and np.array_equal(p.obs, w.obs)
        assert set(np.unique(p.intentions)) <= {0, 1, 2}
    stack = REPO / "recordings" / "demos_stack" / "expert_eps0.2_seed100000" / "bag"
    with pytest.raises(BagError, match="a bag of another scene"):
        read_trajectories(stack, SPACER_A)
    with pytest.raises(BagError, match="a bag of another scene"):
        read_trajectories(stack, AssemblyEnv.recorded_intentions)  # what the trainer reads a part task's bags with


def test_a_shaft_task_fires_when_both_its_parts_are_placed():
    env = gymnasium.make("skillgraph/AssemblyShaftA-v0").unwrapped
    try:
        assert env.intentions[-1] == "shaft_a" and env.main_intention == "shaft_a" and env.max_steps == 150
        assert env.intentions[:6] == ("lift_spacer_a", "lift_gear_a", "near_spacer_a", "near_gear_a",
                                      "placed_spacer_a", "placed_gear_a")
        expert = AssemblyExpert()
        obs, info = env.reset(seed=3)
        fired = []
        for _ in range(150):
            obs, r, _, _, info = env.step(expert.act(obs))
            rw = info["rewards"]
            assert r == rw[-1] == float(rw[4] > 0 and rw[5] > 0)
            fired.append(r > 0)
        assert any(fired) and info["success"] and set(info["placed"]) >= {"spacer_a", "gear_a"}
    finally:
        env.close()


@pytest.mark.slow
def test_whole_assembly_bags_train_a_shaft_task_with_its_derived_main_reward():
    from skillgraph.sacq.bag import retarget

    bag = REPO / "recordings" / "demos_assembly" / "expert_eps0.1_forward_seed400000" / "bag"
    whole = read_trajectories(bag)
    env = gymnasium.make("skillgraph/AssemblyShaftA-v0").unwrapped
    try:
        shaft = retarget(whole.trajectories[:3], whole.intentions, env.intentions, env.task_rewards)
    finally:
        env.close()
    i_s, i_g = whole.intentions.index("placed_spacer_a"), whole.intentions.index("placed_gear_a")
    for w, t in zip(whole.trajectories[:3], shaft, strict=True):
        assert t.rewards.shape == (len(w), 7)
        both = (w.rewards[:, i_s] > 0) & (w.rewards[:, i_g] > 0)
        assert np.array_equal(t.rewards[:, -1] > 0, both) and both.any()  # the forward expert does shaft a first
    with pytest.raises(BagError, match="expected"):
        retarget(whole.trajectories[:1], whole.intentions, env.intentions, lambda r: r)
