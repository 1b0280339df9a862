"""The SAC-N-GMM macro-step environment."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from sim_bridge.evaluate import load_skills
from sim_bridge.refine_env import RefineEnv
from sim_bridge.skill_rollout import reset_for, run_skill

SKILLS = load_skills(Path(__file__).resolve().parents[1] / "policies" / "skills")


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
