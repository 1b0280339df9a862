"""The grid scenes share one env loop (``GridEnv``) and one reward-config validator."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from sim_bridge.assembly.env import AssemblyEnv
from sim_bridge.assembly.rewards import AssemblyConfigError, AssemblyRewardConfig
from sim_bridge.robot.grid_env import GridEnv
from sim_bridge.robot.reward_config import check_reward_config
from sim_bridge.stacking.env import StackEnv
from sim_bridge.stacking.rewards import StackConfigError, StackRewardConfig


class _Bad(ValueError):
    pass


@dataclass(frozen=True)
class _Config:
    reach_m: float = 0.04
    height_m: float = -0.1
    size_m: float = 0.05
    stable_steps: int = 2


def test_both_scenes_run_the_shared_loop() -> None:
    for env in (StackEnv, AssemblyEnv):
        assert issubclass(env, GridEnv)
        assert "step" not in vars(env) and "reset" not in vars(env)  # one loop, not two twins


@pytest.mark.parametrize(("change", "says"), [
    ({"reach_m": "far"}, "_Config.reach_m must be a number, got str 'far'"),
    ({"reach_m": True}, "_Config.reach_m must be a number"),
    ({"reach_m": float("nan")}, "_Config.reach_m must be finite"),
    ({"reach_m": -0.01}, "_Config.reach_m must be >= 0, got -0.01"),
    ({"size_m": 0.0}, "_Config.size_m must be > 0"),
    ({"stable_steps": 1.5}, "_Config.stable_steps must be an integer >= 1"),
    ({"stable_steps": 0}, "_Config.stable_steps must be an integer >= 1"),
])
def test_the_validator_names_the_field_and_the_rule(change: dict, says: str) -> None:
    check_reward_config(_Config(), _Bad, signed=("height_m",), positive=("size_m",))  # the defaults pass
    with pytest.raises(_Bad, match="^" + says.replace("(", r"\(").replace(")", r"\)")):
        check_reward_config(_Config(**change), _Bad, signed=("height_m",), positive=("size_m",))


def test_both_reward_configs_use_it() -> None:
    with pytest.raises(StackConfigError, match="StackRewardConfig.box_size_m must be > 0"):
        StackRewardConfig(box_size_m=0.0)
    StackRewardConfig(table_top_z_m=-0.5)  # a height may be negative
    with pytest.raises(AssemblyConfigError, match="AssemblyRewardConfig.near_z_m must be >= 0"):
        AssemblyRewardConfig(near_z_m=-1.0)


@pytest.mark.parametrize("scene", [StackEnv, AssemblyEnv])
def test_a_reset_along_the_expert_is_the_expert_acting_first_and_leaves_the_whole_horizon(scene) -> None:
    env = scene(max_steps=100)
    expert = env._expert()
    walked, _ = env.reset(seed=11)
    for _ in range(12):  # the expert acting through step() from the plain start ...
        walked, *_ = env.step(expert(walked))
    started, info = env.reset(seed=11, options={"expert_steps": 12})  # ... is where this start lands
    env.max_steps = 5
    assert np.array_equal(started, walked)
    assert [env.step(7)[3] for _ in range(5)] == [False] * 4 + [True]  # the prefix is not in the horizon
    plain, _ = env.reset(seed=11)
    assert np.array_equal(plain, env.reset(seed=11, options={"expert_steps": 0})[0])
    for options, says in (({"expert_steps": -1}, "expert_steps must be an integer >= 0"),
                          ({"expert_steps": 2.5}, "expert_steps must be an integer >= 0"),
                          ({"steps": 3}, "unknown 'steps'")):
        with pytest.raises(ValueError, match=says):
            env.reset(seed=11, options=options)
    env.close()
