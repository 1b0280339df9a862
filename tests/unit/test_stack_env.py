"""The SAC-Q box-stacking env: sparse rewards, config and action validation, the Gymnasium
contract, seeded determinism and a scripted expert that stacks."""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import sim_bridge.envs  # noqa: F401 - registers the env ids
from sim_bridge.stacking.rewards import (
    StackConfigError,
    StackRewardConfig,
    StackState,
    all_rewards,
    green_bottom_z,
    hover_reward,
    lift_reward,
    low_over_red_reward,
    move_reward,
    place_over_red_reward,
    reach_reward,
    release_on_red_reward,
    stack_condition,
    stack_reward,
)
from skillgraph.errors import SkillgraphError
from skillgraph.wire.intentions import INTENTIONS, IntentionError

CFG = StackRewardConfig()
UPRIGHT = np.array([0.0, 0.0, 0.0, 1.0])
RED = np.array([0.50, 0.0, 0.025])


def scene(**changes) -> StackState:
    """Green resting on red, gripper open above it, nothing moving: stacked unless changed."""
    base = dict(
        grasp_position=np.array([0.50, 0.0, 0.15]), gripper_width_m=0.08, fingers_touch_green=False,
        green_position=RED + [0.005, -0.004, 0.05], green_quat_xyzw=UPRIGHT,
        red_position=RED, red_quat_xyzw=UPRIGHT, green_initial_position=np.array([0.44, 0.09, 0.025]),
        green_speed_m_s=0.0, red_speed_m_s=0.0,
    )
    base.update(changes)
    return StackState(**base)


def on_table(**changes) -> StackState:
    """Green resting where it started, on the table, the hand far away."""
    start = np.array([0.44, 0.09, 0.025])
    return scene(**({"green_position": start.copy(), "green_initial_position": start,
                     "grasp_position": np.array([0.50, 0.0, 0.11])} | changes))


# -- pure rewards ----------------------------------------------------------------------------

def test_reach_fires_near_the_green_centre_only():
    green = np.array([0.44, 0.09, 0.025])
    assert reach_reward(on_table(grasp_position=green + [0.0, 0.0, -0.005]), CFG) == 1.0
    assert reach_reward(on_table(grasp_position=green + [0.03, 0.0, 0.02]), CFG) == 1.0  # 3.6 cm
    assert reach_reward(on_table(grasp_position=green + [0.0, 0.0, 0.05]), CFG) == 0.0
    assert reach_reward(on_table(), CFG) == 0.0


def test_move_fires_on_horizontal_displacement_only():
    start = np.array([0.44, 0.09, 0.025])
    assert move_reward(on_table(), CFG) == 0.0
    assert move_reward(on_table(green_position=start + [0.04, 0.0, 0.0]), CFG) == 0.0
    assert move_reward(on_table(green_position=start + [0.04, 0.04, 0.0]), CFG) == 1.0
    assert move_reward(on_table(green_position=start + [0.0, 0.0, 0.2]), CFG) == 0.0, "lifting is not moving"


def test_lift_uses_the_lowest_corner():
    start = np.array([0.44, 0.09, 0.025])
    assert lift_reward(on_table(), CFG) == 0.0
    assert lift_reward(on_table(green_position=start + [0, 0, 0.03]), CFG) == 0.0  # bottom at 3 cm
    assert lift_reward(on_table(green_position=start + [0, 0, 0.05]), CFG) == 1.0  # bottom at 5 cm
    # Tipped 45 deg about x, the cube's lowest edge hangs 1.04 cm below its upright bottom.
    tipped = np.array([math.sin(math.pi / 8), 0.0, 0.0, math.cos(math.pi / 8)])
    s = on_table(green_position=start + [0, 0, 0.05], green_quat_xyzw=tipped)
    assert green_bottom_z(s, CFG) == pytest.approx(0.075 - 0.025 * math.sqrt(2))
    assert lift_reward(s, CFG) == 0.0


def test_stack_fires_when_resting_released_and_stable():
    s = scene()
    assert stack_condition(s, CFG)
    assert stack_reward(s, CFG, stable_count=CFG.stable_steps) == 1.0
    # resting on red: lifted (off the table) and moved, not hovering (it touches red)
    assert all_rewards(s, CFG, CFG.stable_steps).tolist() == [0.0, 1.0, 1.0, 0.0, 1.0]


def test_place_over_red_fires_when_lifted_anywhere_over_the_region_around_red():
    held = dict(grasp_position=RED + [0.0, 0.0, 0.07], fingers_touch_green=True, gripper_width_m=0.049)
    for xy in ([0.0, 0.0], [0.04, 0.0], [0.03, -0.05]):  # over red, or a cell or two beside it
        assert place_over_red_reward(scene(green_position=RED + [*xy, 0.07], **held), CFG) == 1.0, xy
    assert place_over_red_reward(scene(green_position=RED + [0.07, 0.0, 0.07], **held), CFG) == 0.0  # too far
    assert place_over_red_reward(scene(green_position=RED + [0.0, 0.0, 0.04], **held), CFG) == 0.0  # not lifted
    assert place_over_red_reward(scene(), CFG) == 0.0  # resting on red: not above its top
    assert place_over_red_reward(on_table(), CFG) == 0.0


def test_low_over_red_fires_when_held_within_the_stacks_tolerance_just_above_red():
    held = dict(fingers_touch_green=True, gripper_width_m=0.049)
    assert low_over_red_reward(scene(green_position=RED + [0.01, 0.01, 0.07], **held), CFG) == 1.0  # 2 cm up
    assert low_over_red_reward(scene(green_position=RED + [0.0, 0.0, 0.084], **held), CFG) == 1.0  # 3.4 cm
    assert low_over_red_reward(scene(green_position=RED + [0.0, 0.0, 0.09], **held), CFG) == 0.0  # too high
    assert low_over_red_reward(scene(green_position=RED + [0.025, 0.0, 0.07], **held), CFG) == 0.0  # hover, not low
    assert low_over_red_reward(scene(**held), CFG) == 0.0  # resting on red: no gap left
    assert low_over_red_reward(on_table(), CFG) == 0.0


def test_place_intentions_are_named_from_the_observation_rewards():
    from sim_bridge.stacking.env import place_intention_names

    assert place_intention_names(True) == ("place_over_red", "release_on_red")
    assert place_intention_names(False) == ()
    assert place_intention_names(("low_over_red",)) == ("low_over_red",)
    for bad in (("grasp",), ("low_over_red", "low_over_red")):
        with pytest.raises(StackConfigError, match="place_intentions"):
            place_intention_names(bad)


def test_release_on_red_fires_when_resting_on_red_with_the_gripper_open_at_once():
    assert release_on_red_reward(scene(), CFG) == 1.0
    assert release_on_red_reward(scene(green_speed_m_s=0.3, fingers_touch_green=True), CFG) == 1.0  # no streak
    assert release_on_red_reward(scene(gripper_width_m=0.049), CFG) == 0.0  # still holding it
    assert release_on_red_reward(scene(green_position=RED + [0.03, 0.0, 0.05]), CFG) == 0.0  # off centre
    assert release_on_red_reward(scene(green_position=RED + [0.0, 0.0, 0.08]), CFG) == 0.0  # above it
    assert release_on_red_reward(on_table(), CFG) == 0.0


def test_the_place_task_is_the_stack_task_plus_rewards_read_back_from_its_observations():
    """skillgraph/StackPlace-v0 steps exactly as Stack-v0; its expert earns place_over_red
    before hover and release_on_red no later than stack; a recorded episode of the plain
    scene reads back with the same rewards."""
    from episode_helpers import as_trajectory, lockstep

    from sim_bridge.stacking.expert import StackExpert
    from skillgraph.sacq.bag import retarget

    place, plain = gym.make("skillgraph/StackPlace-v0").unwrapped, gym.make("skillgraph/Stack-v0").unwrapped
    try:
        names = place.intentions
        assert names == ("reach", "move", "lift", "hover", "place_over_red", "release_on_red", "stack")
        assert place.main_intention == "stack"
        actions, (live, p) = lockstep([place, plain], StackExpert().act, 4, 60)
        assert all(np.array_equal(o, o_p) for o, o_p in zip(live.observations, p.observations, strict=True))
        assert live.returned == p.returned
        live_a = np.array(live.rewards)
        first = {n: int(np.argmax(live_a[:, i] > 0)) for i, n in enumerate(names) if live_a[:, i].any()}
        assert set(first) == set(names)
        assert first["place_over_red"] <= first["hover"] and first["release_on_red"] <= first["stack"]
        (read,) = retarget([as_trajectory(p, actions)], plain.intentions, names, place.task_rewards)
        assert np.array_equal(read.rewards, live_a)
        with pytest.raises(ValueError, match="needs them"):
            place.task_rewards(np.array(p.rewards))
    finally:
        place.close()
        plain.close()


def test_the_approach_task_adds_low_over_red_which_the_expert_earns_before_letting_go():
    from episode_helpers import lockstep

    from sim_bridge.stacking.expert import StackExpert

    approach, place = (gym.make("skillgraph/StackApproach-v0").unwrapped,
                       gym.make("skillgraph/StackPlace-v0").unwrapped)
    try:
        names = approach.intentions
        assert names == ("reach", "move", "lift", "hover", "place_over_red", "low_over_red", "release_on_red",
                         "stack")
        low = names.index("low_over_red")
        for seed in (4, 5):
            _, (a, p) = lockstep([approach, place], StackExpert().act, seed, 60)
            assert all(np.array_equal(o, o_p) for o, o_p in zip(a.observations, p.observations, strict=True))
            ra, rp = np.array(a.rewards), np.array(p.rewards)
            assert np.array_equal(np.delete(ra, low, axis=1), rp)  # the other rewards are the place task's
            released = ra[:, names.index("release_on_red")] > 0
            assert ra[:, low].any() and released.any(), seed
            assert np.argmax(ra[:, low] > 0) < np.argmax(released), seed  # low over red, then let go
    finally:
        approach.close()
        place.close()


def test_hover_fires_only_when_held_over_red():
    held = dict(grasp_position=RED + [0.0, 0.0, 0.07], fingers_touch_green=True, gripper_width_m=0.049)
    assert hover_reward(scene(green_position=RED + [0.0, 0.0, 0.065], **held), CFG) == 1.0
    assert hover_reward(scene(green_position=RED + [0.04, 0.0, 0.065], **held), CFG) == 0.0  # beside
    assert hover_reward(scene(), CFG) == 0.0  # resting on red: no gap
    assert hover_reward(on_table(), CFG) == 0.0


@pytest.mark.parametrize("why, changes", [
    ("gripper still closed on the box", dict(gripper_width_m=0.049, fingers_touch_green=True,
                                             grasp_position=RED + [0.005, -0.004, 0.045])),
    ("gripper open but a finger still touches", dict(fingers_touch_green=True)),
    ("misaligned", dict(green_position=RED + [0.025, 0.0, 0.05])),
    ("hovering above red", dict(green_position=RED + [0.0, 0.0, 0.065])),
    ("beside red on the table", dict(green_position=RED + [0.06, 0.0, 0.0])),
    ("still falling", dict(green_speed_m_s=0.2)),
    ("red knocked moving", dict(red_speed_m_s=0.2)),
])
def test_stack_does_not_fire(why, changes):
    s = scene(**changes)
    assert not stack_condition(s, CFG), why
    assert stack_reward(s, CFG, stable_count=10) == 0.0, why


def test_stack_waits_for_stable_steps():
    s = scene()
    assert stack_condition(s, CFG)
    assert stack_reward(s, CFG, stable_count=CFG.stable_steps - 1) == 0.0
    assert stack_reward(s, dataclasses.replace(CFG, stable_steps=5), stable_count=4) == 0.0
    assert stack_reward(s, dataclasses.replace(CFG, stable_steps=5), stable_count=5) == 1.0


def test_rewards_module_is_pybullet_free():
    code = "import sys, sim_bridge.stacking.rewards; assert 'pybullet' not in sys.modules, 'pybullet imported'"
    subprocess.run([sys.executable, "-c", code], check=True)


@pytest.mark.parametrize("field, value", [
    ("reach_m", float("nan")), ("lift_m", float("inf")), ("stack_xy_m", -0.01), ("box_size_m", 0.0),
    ("stable_steps", 0), ("stable_steps", 1.5), ("table_top_z_m", float("nan")), ("move_m", "5 cm"),
])
def test_bad_config_raises(field, value):
    with pytest.raises(StackConfigError, match=field) as err:
        StackRewardConfig(**{field: value})
    assert isinstance(err.value, (SkillgraphError, ValueError))


# -- the env -----------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def env():
    from sim_bridge.stacking.env import StackEnv

    e = StackEnv()
    yield e
    e.close()


@pytest.mark.parametrize("action", [8, -1, 2.5, "up", None, np.float32(0.5)])
def test_unknown_actions_raise(env, action):
    env.reset(seed=0)
    with pytest.raises(IntentionError, match="action"):
        env.step(action)


def test_step_before_reset_and_bad_arguments():
    from sim_bridge.stacking.env import StackEnv

    with pytest.raises(ValueError, match="obs_mode"):
        StackEnv(obs_mode="pixels")
    with pytest.raises(ValueError, match="max_steps"):
        StackEnv(max_steps=0)
    with pytest.raises(StackConfigError, match="reward_config"):
        StackEnv(reward_config={"reach_m": 0.04})
    e = StackEnv()
    try:
        with pytest.raises(RuntimeError, match="reset"):
            e.step(0)
    finally:
        e.close()


@pytest.mark.parametrize("obs_mode", ["state", "image"])
def test_check_env_passes(obs_mode):
    from sim_bridge.stacking.env import StackEnv

    e = StackEnv(obs_mode=obs_mode)
    try:
        check_env(e, skip_render_check=True)
    finally:
        e.close()


@pytest.mark.parametrize("obs_mode", ["state", "image"])
def test_observations_match_the_space(obs_mode):
    from sim_bridge.stacking.env import STATE_LAYOUT, STATE_SIZE, StackEnv

    e = StackEnv(obs_mode=obs_mode, max_steps=3)
    try:
        obs, info = e.reset(seed=2)
        seen = [obs]
        for a in (5, 7, 4):
            obs, reward, terminated, truncated, info = e.step(a)
            seen.append(obs)
            assert isinstance(reward, float) and terminated is False
            assert info["rewards"].dtype == np.float32 and info["rewards"].shape == (len(INTENTIONS),)
            assert reward == info["rewards"][INTENTIONS.index("stack")]
        assert truncated, "the step limit truncates"
        for o in seen:
            assert e.observation_space.contains(o)
        if obs_mode == "state":
            assert obs.shape == (STATE_SIZE,) == e.observation_space.shape and obs.dtype == np.float32
            assert STATE_SIZE == sum(n for _, n in STATE_LAYOUT) == 29
        else:
            assert obs["images"].shape == (2, 64, 64, 3) and obs["images"].dtype == np.uint8
            assert obs["state"].shape == (18,) and obs["state"].dtype == np.float32
            assert obs["images"].std() > 5, "the head cameras see the scene"
    finally:
        e.close()


def _rollout(e, seed: int, actions) -> tuple[np.ndarray, np.ndarray]:
    obs, _ = e.reset(seed=seed)
    observations, rewards = [obs], []
    for a in actions:
        obs, _, _, _, info = e.step(int(a))
        observations.append(obs)
        rewards.append(info["rewards"])
    return np.array(observations), np.array(rewards)


def test_same_seed_same_trajectory(env):
    actions = np.random.default_rng(11).integers(0, 8, 40)
    a, ra = _rollout(env, 3, actions)
    _rollout(env, 4, actions[::-1])  # an unrelated episode in between must not matter
    b, rb = _rollout(env, 3, actions)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(ra, rb)
    c, _ = _rollout(env, 5, actions)
    assert not np.array_equal(a[0], c[0]), "another seed places the cubes elsewhere"


def test_moves_follow_the_action_grid(env):
    from sim_bridge.stacking.env import STATE_LAYOUT

    grasp = slice(9, 12)
    assert [n for n, _ in STATE_LAYOUT][1] == "grasp_position"
    obs, info = env.reset(seed=0)
    start = obs[grasp].copy()
    for action, delta in ((0, [0.03, 0, 0]), (2, [0.03, 0.03, 0]), (4, [0.03, 0.03, 0.03]),
                          (1, [0.0, 0.03, 0.03]), (3, [0, 0, 0.03]), (5, [0, 0, 0])):
        obs, *_ = env.step(action)
        np.testing.assert_allclose(obs[grasp] - start, delta, atol=0.004)
    for _ in range(8):  # clamped at the top of the workspace
        obs, _, _, _, info = env.step(4)
    assert info["hand_cell"][2] == env.cell_high[2]
    assert obs[grasp][2] < 0.15
    obs, *_ = env.step(7)
    assert obs[12] < 0.002, "close shuts the empty gripper within one action"
    obs, *_ = env.step(6)
    assert obs[12] > 0.075, "open opens it"


def test_expert_stacks_and_auxiliary_rewards_fire(env):
    from sim_bridge.stacking.expert import StackExpert

    expert = StackExpert(step_m=env.step_m)
    for seed in (0, 1, 2):
        obs, info = env.reset(seed=seed)
        assert info["rewards"].tolist() == [0.0] * len(INTENTIONS)
        history = []
        for t in range(60):  # noqa: B007 - t is read after the loop, in the assertions
            obs, reward, terminated, truncated, info = env.step(expert.act(obs))
            history.append(info["rewards"])
            if info["success"]:
                break
        assert info["success"] and reward == 1.0, f"seed {seed}: no stack in {t + 1} actions"
        assert t + 1 <= 40, f"seed {seed}: {t + 1} actions"
        fired = np.array(history).max(axis=0)
        assert fired.tolist() == [1.0] * len(INTENTIONS), f"seed {seed}: rewards that fired {fired}"
        first = {name: int(np.argmax(np.array(history)[:, i] > 0)) for i, name in enumerate(INTENTIONS)}
        assert first["reach"] < first["lift"] < first["hover"] < first["stack"]


def test_registered_id_renders():
    e = gym.make("skillgraph/Stack-v0", render_mode="rgb_array")
    try:
        e.reset(seed=0)
        frame = e.render()
        assert frame.shape == (200, 200, 3) and frame.dtype == np.uint8
    finally:
        e.close()


def test_the_cued_approach_task_appends_cues_that_follow_the_experts_stack():
    """StackApproachCues-v0 steps as StackApproach-v0 with 7 cues after the 29 floats: the
    expert holds green before it is low over red, lets go onto red, and the cues read back
    from the 29 recorded floats exactly as the live env gave them (and as the graph's actor
    appends them to what the bridge publishes)."""
    from episode_helpers import lockstep

    from sim_bridge.sacq_scenes import SceneError, agent_observation
    from sim_bridge.stacking.expert import StackExpert
    from sim_bridge.stacking.observation import (
        CUE_LAYOUT,
        CUE_SIZE,
        STATE_SIZE,
        rewards_from_observation,
        with_cues,
    )

    cued, plain = (gym.make("skillgraph/StackApproachCues-v0").unwrapped,
                   gym.make("skillgraph/StackApproach-v0").unwrapped)
    try:
        assert CUE_SIZE == 7 and [n for n, _ in CUE_LAYOUT] == ["green_flags", "over_red_flags", "gripper_open_flags"]
        assert cued.observation_space.shape == (STATE_SIZE + CUE_SIZE,)
        _, (c, p) = lockstep([cued, plain], lambda o: StackExpert().act(o[:STATE_SIZE]), 4, 40)
        obs, base = np.array(c.observations), np.array(p.observations)
        assert np.array_equal(obs[:, :STATE_SIZE], base) and np.array_equal(np.array(c.rewards), np.array(p.rewards))
        assert np.array_equal(obs, cued.observation_of_recorded(base))
        assert set(np.unique(obs[:, STATE_SIZE:])) <= {0.0, 1.0}
        over_green, held, lifted, over_red, low, on_red, released = obs[:, STATE_SIZE:].T.astype(bool)
        stacked = np.array(c.rewards)[:, cued.intentions.index("stack")] > 0
        first_stack = int(np.argmax(stacked)) + 1  # observation index after that action
        assert stacked.any() and held.any() and not held[0] and released[0]
        assert np.argmax(held) < np.argmax(low) < first_stack and on_red[first_stack] and released[first_stack]
        assert lifted[first_stack] and over_red[first_stack] and not held[first_stack]
        place = rewards_from_observation(obs, ("low_over_red",), cued.reward_config)[:, 0] > 0
        assert np.array_equal(place, low & lifted)  # the cue is the reward's condition
        act = agent_observation("stack", STATE_SIZE + CUE_SIZE, "skillgraph/StackApproachCues-v0")
        assert np.array_equal(act(base[-1]), obs[-1])
        with pytest.raises(SceneError, match=f"takes {STATE_SIZE + CUE_SIZE} observation values"):
            agent_observation("stack", STATE_SIZE + CUE_SIZE, "skillgraph/StackApproach-v0")
        with pytest.raises(ValueError, match=f"stacking state observations of {STATE_SIZE} floats"):
            with_cues(obs, cued.reward_config)  # already cued: the 36 floats are not a state
        with pytest.raises(ValueError, match=f"stacking state observations of {STATE_SIZE} floats"):
            rewards_from_observation(obs[:, :-1], ("low_over_red",), cued.reward_config)
    finally:
        cued.close()
        plain.close()
