"""The kitchen's refinement env: its decisions run the skills as the executor does, and padded actions."""

from __future__ import annotations

import numpy as np
import pytest

from policies import skills_dir
from sim_bridge.kitchen.refine_env import KitchenRefineEnv
from sim_bridge.kitchen.rollout import refiner_hook, run_task
from skillgraph.errors import DeltaError
from skillgraph.sacngmm.agent import one_hot
from skillgraph.sacngmm.macro_step import MacroStepRefiner, action_dim, padded_action, skill_action
from skillgraph.sacngmm.policies import ZeroPolicy
from skillgraph.skill_ids import KITCHEN_SKILLS, one_hot_index
from skillgraph.skills.refinement import RefinementSpace
from skillgraph.skills.skill_file import load_skills

SKILLS = load_skills(skills_dir("kitchen"), KITCHEN_SKILLS)


@pytest.fixture(scope="module")
def env():
    e = KitchenRefineEnv(SKILLS)
    yield e
    e.close()


def _run_zero(env: KitchenRefineEnv, **options) -> tuple[float, bool, bool, dict]:
    obs, info = env.reset(options=options)
    total, term, trunc = 0.0, False, False
    while not (term or trunc):
        obs, reward, term, trunc, info = env.step(np.zeros(env.action_space.shape))
        total += reward
    return total, term, trunc, info


def test_the_action_has_the_largest_skills_size_and_each_skill_reads_its_head(env: KitchenRefineEnv) -> None:
    spaces = {sid: RefinementSpace(s) for sid, s in SKILLS.items()}
    sizes = {sp.size for sp in spaces.values()}
    assert len(sizes) > 1  # the kitchen's K differ: the case padding exists for
    assert env.action_space.shape == (max(sizes),) == (action_dim(spaces),)
    small = min(spaces.values(), key=lambda sp: sp.size)
    rng = np.random.default_rng(0)
    delta = small.from_action(rng.uniform(-1, 1, small.size).astype(np.float32))
    action = padded_action(small, delta, env.action_space.shape[0])
    assert action.shape == env.action_space.shape and not action[small.size:].any()
    np.testing.assert_allclose(small.from_action(skill_action(small, action)), delta)
    with pytest.raises(DeltaError, match="at least"):
        skill_action(spaces["hinge_cabinet"], np.zeros(small.size))
    refiner = MacroStepRefiner(skills=SKILLS)
    with pytest.raises(DeltaError, match="expected"):
        refiner.delta_from_action("microwave", np.zeros(small.size))  # the skill's own size is not the action's


def test_zero_decisions_run_a_skill_as_the_in_process_task_does(env: KitchenRefineEnv) -> None:
    from sim_bridge.kitchen.world import KitchenWorld

    total, term, trunc, info = _run_zero(env, skill="light_switch", episode_seed=9100)
    with KitchenWorld(width=64, height=48) as world:
        ref = run_task(world, SKILLS, ["light_switch"], 9100)
    assert term and not trunc and total == 10.0
    assert info["steps"] == ref.results[0].steps and ref.completed == 1


def test_a_task_episode_rewards_each_skill_and_ends_with_the_last(env: KitchenRefineEnv) -> None:
    task_env = KitchenRefineEnv(SKILLS, task="light_switch slide_cabinet")
    try:
        obs, info = task_env.reset(options={"episode_seed": 9101})
        assert info["skill"] == "light_switch"
        np.testing.assert_array_equal(obs["skill"], one_hot("light_switch"))
        total, term, trunc, info = _run_zero(task_env, episode_seed=9101)
    finally:
        task_env.close()
    assert (total, term, trunc, info["completed"]) == (20.0, True, False, 2)


def test_a_chained_start_is_where_the_other_skill_left_the_kitchen() -> None:
    chained = KitchenRefineEnv(SKILLS, skill="light_switch", chain_prob=1.0)
    try:
        obs, info = chained.reset(options={"episode_seed": 9102})
        prev = info["prev_skill"]
        assert prev and prev != "light_switch" and info["prefix_steps"] > 0
        assert prev in {f for f, on in zip(KITCHEN_SKILLS.ids, chained.world.flags(), strict=True) if on}
    finally:
        chained.close()


def test_the_observation_is_the_hand_its_camera_and_the_kitchen_skill(env: KitchenRefineEnv) -> None:
    obs, _ = env.reset(options={"skill": "kettle", "episode_seed": 9103})
    assert env.observation_space.contains(obs)
    assert one_hot_index("kettle") == (1, 7) and obs["skill"][1] == 1.0
    first = obs["gripper_image"].copy()
    for _ in range(3):
        obs, *_ = env.step(np.zeros(env.action_space.shape))
    assert obs["gripper_image"].std() > 5 and np.abs(obs["gripper_image"].astype(int) - first).mean() > 1  # it moved


def test_bad_actions_and_steps_out_of_turn_are_refused(env: KitchenRefineEnv) -> None:
    fresh = KitchenRefineEnv(SKILLS)
    try:
        with pytest.raises(RuntimeError, match="reset"):
            fresh.step(np.zeros(fresh.action_space.shape))
    finally:
        fresh.close()
    env.reset(options={"episode_seed": 9104})
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(3))
    bad = np.zeros(env.action_space.shape)
    bad[0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        env.step(bad)
    with pytest.raises(KeyError, match="missing"):
        KitchenRefineEnv({k: v for k, v in SKILLS.items() if k != "kettle"})
    for bad, match in (({"success_reward": float("nan")}, "finite"), ({"chain_prob": 1.5}, r"\[0, 1\]"),
                       ({"task": "kettle microwave", "chain_prob": 0.5}, "task episode"),
                       ({"macro_step": 0}, "macro_step")):
        with pytest.raises(ValueError, match=match):
            KitchenRefineEnv(SKILLS, **bad)  # refused before any world is built


def test_the_refiner_hook_with_a_zero_policy_changes_nothing() -> None:
    from sim_bridge.kitchen.world import KitchenWorld

    hook = refiner_hook(ZeroPolicy(SKILLS), SKILLS)
    with KitchenWorld(width=64, height=48) as world:
        plain = run_task(world, SKILLS, ["slide_cabinet"], 9105)
        refined = run_task(world, SKILLS, ["slide_cabinet"], 9105, refine=hook)
    assert plain.results == refined.results and hook.refiner.warnings == 0
