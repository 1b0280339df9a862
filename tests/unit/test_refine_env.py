"""The SAC-N-GMM macro-step environment."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from sim_bridge.tabletop.refine_env import RefineEnv
from sim_bridge.tabletop.skill_rollout import reset_for, run_skill
from skillgraph_cli.evaluate import load_skills

SKILLS = load_skills(Path(__file__).resolve().parents[2] / "policies" / "skills")


@pytest.fixture(scope="module")
def env():
    e = RefineEnv(SKILLS)
    yield e
    e.close()


def test_check_env(env):
    check_env(env, skip_render_check=True)


def test_zero_action_is_the_raw_skill(env, world):
    """Zero actions = zero deltas: the env's outcome equals running the raw skill from the same start."""
    for seed, skill in ((10_003, "D"), (10_004, "C")):
        obs, info = env.reset(options={"episode_seed": seed, "skill": skill})
        done = False
        while not done:
            obs, reward, terminated, truncated, info = env.step(np.zeros(env.action_space.shape, np.float32))
            done = terminated or truncated
        reset_for(world, [skill], seed)
        raw = run_skill(world, SKILLS[skill])
        assert (info["success"], info["steps"]) == (raw.success, raw.steps)
        assert terminated == raw.success and truncated == (not raw.success)
        assert reward == (10.0 if raw.success else 0.0)


def test_observation_and_bad_actions(env):
    obs, info = env.reset(options={"episode_seed": 5, "skill": "A'"})
    assert obs["skill"].argmax() == 4 and obs["skill"].sum() == 1
    assert obs["gripper_image"].shape == (64, 64, 3)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(3))
    with pytest.raises(ValueError, match="NaN"):
        env.step(np.full(env.action_space.shape, np.nan))
    # Any in-range action is a valid, bounded delta; a macro-step is at most 16 control steps.
    _, _, _, _, info = env.step(np.ones(env.action_space.shape, np.float32))
    assert 1 <= info["steps"] <= 16


@pytest.mark.slow  # a whole prefix skill simulated
def test_chained_start_is_where_another_skill_left_the_world(world):
    """chain_prob=1: the episode starts from the pose and scene a raw run of another skill
    leaves (reproduced here by hand), the same for the same seed; a failed prefix falls back
    to the plain SSP start of that seed."""
    env = RefineEnv(SKILLS, chain_prob=1.0)
    try:
        seen = {"chained": 0, "fallback": 0}
        for seed in range(4):
            obs, info = env.reset(seed=seed)
            again, info2 = env.reset(seed=seed)
            assert info2["prev_skill"] == info["prev_skill"]
            assert np.array_equal(again["ee_pose"], obs["ee_pose"])
            assert np.array_equal(again["gripper_image"], obs["gripper_image"])
            skill, prev = info["skill"], info["prev_skill"]
            assert prev != skill and info["prefix_steps"] >= 1
            if prev:
                seen["chained"] += 1
                reset_for(world, [prev, skill], info["episode_seed"])
                run = run_skill(world, SKILLS[prev])
                assert run.success and run.steps == info["prefix_steps"]
            else:
                seen["fallback"] += 1
                reset_for(world, [skill], info["episode_seed"])
            pos, quat = world.ee_pose()
            np.testing.assert_allclose(obs["ee_pose"], np.concatenate([pos, quat]), atol=1e-6)
        assert seen["chained"] >= 1
    finally:
        env.close()


def test_chain_prob_zero_keeps_the_paper_start_and_bad_values_are_refused(env):
    _, info = env.reset(seed=3)
    assert info["prev_skill"] == "" and info["prefix_steps"] == 0
    with pytest.raises(ValueError, match="chain_prob"):
        RefineEnv(SKILLS, chain_prob=1.5)


def test_a_step_after_the_end_is_refused(env):
    env.reset(options={"episode_seed": 10_003, "skill": "D"})
    done = False
    while not done:
        _, _, terminated, truncated, _ = env.step(np.zeros(env.action_space.shape, np.float32))
        done = terminated or truncated
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(env.action_space.shape, np.float32))
    env.reset(options={"episode_seed": 10_003, "skill": "D"})  # and a reset starts the next one
    env.step(np.zeros(env.action_space.shape, np.float32))


@pytest.mark.slow  # a four-skill task simulated
def test_task_episode_is_the_task_trial_with_a_reward_per_skill(world):
    """task="DACB" (fine-tuning): zero actions reproduce the evaluation's task trial of the
    same seed -- skills completed, control steps -- with 10 per completed skill, the active
    skill handed over in the observation, terminated only when the whole task is done."""
    from sim_bridge.tabletop.skill_rollout import run_task

    env = RefineEnv(SKILLS, task="DACB")
    try:
        obs, info = env.reset(options={"episode_seed": 20_001})
        assert info["skill"] == "D" and obs["skill"].argmax() == 3
        total, skills_seen, done = 0.0, ["D"], False
        while not done:
            obs, reward, terminated, truncated, info = env.step(np.zeros(env.action_space.shape, np.float32))
            total += reward
            done = terminated or truncated
            if not done and env.skill != skills_seen[-1]:
                skills_seen.append(env.skill)
                assert obs["skill"].argmax() == ["A", "B", "C", "D", "A'", "B'", "C'"].index(env.skill)
        trial = run_task(world, "DACB", SKILLS, 20_001)
        assert info["completed"] == trial.completed
        assert info["steps"] == sum(r.steps for r in trial.runs)
        assert total == 10.0 * trial.completed
        assert terminated == (trial.completed == 4) and truncated == (trial.completed < 4)
        assert skills_seen == list("DACB")[:len(trial.runs)]
        with pytest.raises(ValueError, match="no skill or chain_prob"):
            RefineEnv(SKILLS, task="AB", skill="A")
    finally:
        env.close()
