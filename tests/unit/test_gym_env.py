"""The Gymnasium environment honours the API contract."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import sim_bridge.envs  # noqa: F401 - registers the env id
from sim_bridge.tabletop.gym_env import TabletopSkillEnv
from skillgraph.errors import UnknownSkillError


@pytest.mark.parametrize("with_image", [False, True])
def test_check_env_passes(with_image):
    env = TabletopSkillEnv(skill=None, with_image=with_image)
    try:
        check_env(env, skip_render_check=True)
    finally:
        env.close()


def test_registered_id_and_render():
    env = gym.make("skillgraph/TabletopSkill-v0", skill="D", render_mode="rgb_array")
    try:
        env.reset(seed=0)
        frame = env.render()
        assert frame.shape == (240, 320, 3) and frame.dtype == np.uint8
    finally:
        env.close()


def test_truncated_and_terminated_are_kept_apart():
    env = TabletopSkillEnv(skill="A", max_steps=3)
    try:
        env.reset(seed=1)
        flags = [env.step(np.zeros(7, dtype=np.float32))[2:4] for _ in range(3)]
        assert flags[:2] == [(False, False), (False, False)]
        assert flags[2] == (False, True), "the step limit truncates, it does not terminate"
    finally:
        env.close()


def test_success_terminates_with_reward():
    from sim_bridge.tabletop.experts import ScriptedExpert

    env = TabletopSkillEnv(skill="D", max_steps=200, success_reward=10.0)
    try:
        obs, info = env.reset(seed=4)
        expert = ScriptedExpert("D", env.world.scene_state(), np.random.default_rng(0),
                                obs["ee_position"].astype(float), obs["ee_quat_xyzw"].astype(float))
        for _ in range(200):
            pos = env.world.ee_pose()[0]
            target, _, _ = expert.act(pos)
            action = np.zeros(7, dtype=np.float32)
            action[:3] = np.clip((target - pos) / env.max_step_m, -1, 1)
            action[6] = -1.0
            obs, reward, terminated, truncated, info = env.step(action)
            if terminated or truncated:
                break
        assert terminated and not truncated
        assert reward == 10.0 and info["success"]
    finally:
        env.close()


def test_same_seed_same_start():
    env = TabletopSkillEnv(skill=None)
    try:
        a, ia = env.reset(seed=7)
        b, ib = env.reset(seed=7)
        assert ia["skill"] == ib["skill"]
        np.testing.assert_array_equal(a["ee_position"], b["ee_position"])
    finally:
        env.close()


def test_bad_actions_and_options():
    env = TabletopSkillEnv(skill="A")
    try:
        with pytest.raises(RuntimeError, match="reset"):
            env.step(np.zeros(7))
        env.reset(seed=0)
        with pytest.raises(ValueError, match="shape"):
            env.step(np.zeros(6))
        with pytest.raises(ValueError, match="NaN"):
            env.step(np.full(7, np.nan))
        with pytest.raises(UnknownSkillError):
            env.reset(options={"skill": "Z"})
    finally:
        env.close()
    with pytest.raises(UnknownSkillError):
        TabletopSkillEnv(skill="open_the_fridge")
    with pytest.raises(ValueError, match="max_steps"):
        TabletopSkillEnv(max_steps=0)
