"""The gear-assembly scene: geometry and valid orders, every sparse reward on scripted states
(where it fires and where it does not), the placement check in the physics, the Gymnasium
contract, history-free seeded determinism and a scripted expert that assembles in two orders."""

from __future__ import annotations

import dataclasses
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import sim_bridge.envs  # noqa: F401 - registers the env ids
from sim_bridge.assembly.parts import (
    BORE_APOTHEM_M,
    PART_NAMES,
    PARTS,
    PLATE_TOP_Z_M,
    RADIAL_CLEARANCE_M,
    SHAFT_RADIUS_M,
    SHAFT_TOP_Z_M,
    valid_order,
)
from sim_bridge.assembly.rewards import (
    INTENTIONS,
    MAIN_INDEX,
    AssemblyConfigError,
    AssemblyRewardConfig,
    AssemblyState,
    PartState,
    all_rewards,
    axis_tilt_deg,
    lift_reward,
    near_reward,
    placed_reward,
    seated,
)
from skillgraph.wire.intentions import IntentionError

CFG = AssemblyRewardConfig()
UPRIGHT = np.array([0.0, 0.0, 0.0, 1.0])


def seated_part(name: str, **changes) -> PartState:
    spec = PARTS[name]
    base = dict(position=np.array([*spec.shaft_xy, spec.seat_z_m + spec.height_m / 2.0]), quat_xyzw=UPRIGHT,
                speed_m_s=0.0, touched=False)
    return PartState(**(base | changes))


def on_table(name: str, xy=(0.44, 0.0), **changes) -> PartState:
    base = dict(position=np.array([*xy, PARTS[name].height_m / 2.0]), quat_xyzw=UPRIGHT, speed_m_s=0.0,
                touched=False)
    return PartState(**(base | changes))


def assembled(**replace) -> AssemblyState:
    parts = {n: seated_part(n) for n in PART_NAMES}
    parts.update(replace)
    return AssemblyState(parts)


def tilted(deg: float) -> np.ndarray:
    half = np.radians(deg) / 2.0
    return np.array([np.sin(half), 0.0, 0.0, np.cos(half)])


# -- geometry -------------------------------------------------------------------------------

def test_geometry_and_intentions():
    assert PART_NAMES == ("spacer_a", "gear_a", "spacer_b", "gear_b", "spacer_c", "gear_c")
    assert RADIAL_CLEARANCE_M == pytest.approx(BORE_APOTHEM_M - SHAFT_RADIUS_M) == pytest.approx(0.004)
    assert PARTS["spacer_a"].seat_z_m == pytest.approx(PLATE_TOP_Z_M)
    assert PARTS["gear_a"].seat_z_m == pytest.approx(PLATE_TOP_Z_M + PARTS["spacer_a"].height_m)
    top = PARTS["gear_a"].seat_z_m + PARTS["gear_a"].height_m
    assert top < SHAFT_TOP_Z_M, "the shaft sticks out of a seated gear, so a bore engages before release"
    for spec in PARTS.values():  # the Panda's 8 cm gripper closes on every part
        assert 0.02 < 2 * spec.outer_apothem_m < 0.075
    assert len(INTENTIONS) == 3 * len(PART_NAMES) + 1 and INTENTIONS[MAIN_INDEX] == "assemble"
    assert len(set(INTENTIONS)) == len(INTENTIONS)


def test_valid_orders():
    assert valid_order(["spacer_a", "gear_a", "spacer_b", "gear_b", "spacer_c", "gear_c"])
    assert valid_order(["spacer_c", "spacer_a", "gear_c", "spacer_b", "gear_a", "gear_b"])
    assert not valid_order(["gear_a", "spacer_a", "spacer_b", "gear_b", "spacer_c", "gear_c"]), "gear first"
    assert not valid_order(["spacer_a", "gear_a", "spacer_b", "gear_b", "spacer_c"]), "a part missing"
    assert not valid_order(["spacer_a", "gear_a", "spacer_b", "gear_b", "spacer_c", "gear_c", "gear_c"])
    import itertools
    n_valid = sum(valid_order(p) for p in itertools.permutations(PART_NAMES))
    assert n_valid == 90, "6! / 2^3: each spacer before its gear, shafts in any order"


# -- pure rewards ---------------------------------------------------------------------------

def test_placed_fires_when_seated_and_let_go():
    for name in PART_NAMES:
        assert placed_reward(name, seated_part(name), CFG) == 1.0
        # Within the clearance: a bore around the shaft may sit off-centre by up to 4 mm.
        off = seated_part(name, position=seated_part(name).position + [RADIAL_CLEARANCE_M, 0.0, 0.0])
        assert placed_reward(name, off, CFG) == 1.0


@pytest.mark.parametrize("why, changes", [
    ("held", {"touched": True}),
    ("off the axis", {"offset": [0.008, 0.0, 0.0]}),
    ("too high", {"offset": [0.0, 0.0, 0.006]}),
    ("too low", {"offset": [0.0, 0.0, -0.006]}),
    ("tilted", {"quat_xyzw": tilted(15.0)}),
])
def test_placed_does_not_fire(why, changes):
    for name in PART_NAMES:
        ch = dict(changes)
        offset = ch.pop("offset", None)
        if offset is not None:
            ch["position"] = seated_part(name).position + offset
        assert placed_reward(name, seated_part(name, **ch), CFG) == 0.0, f"{name}: {why}"


def test_placed_needs_the_right_shaft_and_level():
    # gear_a on shaft b, at the right height: another part's shaft
    wrong = seated_part("gear_a", position=seated_part("gear_b").position)
    assert placed_reward("gear_a", wrong, CFG) == 0.0
    # a gear put on before its spacer rests on the plate: 2 cm low, not placed
    spec = PARTS["gear_a"]
    low = seated_part("gear_a", position=np.array([*spec.shaft_xy, PLATE_TOP_Z_M + spec.height_m / 2.0]))
    assert not seated("gear_a", low, CFG) and placed_reward("gear_a", low, CFG) == 0.0
    # a spacer lying where its gear should be is not placed either
    high = seated_part("spacer_a", position=seated_part("spacer_a").position + [0, 0, PARTS["spacer_a"].height_m])
    assert placed_reward("spacer_a", high, CFG) == 0.0


def test_lift_needs_a_touch_and_height():
    name = "gear_b"
    up = on_table(name, position=np.array([0.44, 0.0, 0.09]), touched=True)
    assert lift_reward(name, up, CFG) == 1.0
    assert lift_reward(name, dataclasses.replace(up, touched=False), CFG) == 0.0, "falling, not grasped"
    assert lift_reward(name, on_table(name, touched=True), CFG) == 0.0, "grasped on the table"
    assert lift_reward(name, seated_part(name, touched=True), CFG) == 0.0, "a seat is below lift height"


def test_near_fires_over_or_on_its_own_shaft_only():
    name = "spacer_c"
    spec = PARTS[name]
    above = on_table(name, position=np.array([*spec.shaft_xy, SHAFT_TOP_Z_M + 0.02 + spec.height_m / 2.0]))
    assert near_reward(name, above, CFG) == 1.0
    assert near_reward(name, seated_part(name), CFG) == 1.0
    far_up = on_table(name, position=np.array([*spec.shaft_xy, SHAFT_TOP_Z_M + 0.05 + spec.height_m / 2.0]))
    assert near_reward(name, far_up, CFG) == 0.0, "too high over the shaft"
    beside = on_table(name, position=above.position + [0.03, 0.0, 0.0])
    assert near_reward(name, beside, CFG) == 0.0
    assert near_reward(name, on_table(name), CFG) == 0.0
    other = on_table(name, position=np.array([*PARTS["spacer_a"].shaft_xy, above.position[2]]))
    assert near_reward(name, other, CFG) == 0.0, "over another part's shaft"


def test_assemble_needs_every_part_still_and_the_streak():
    r = all_rewards(assembled(), CFG, stable_count=CFG.stable_steps)
    assert r[MAIN_INDEX] == 1.0
    n = len(PART_NAMES)
    assert r[2 * n:3 * n].tolist() == [1.0] * n and r[:n].tolist() == [0.0] * n
    assert all_rewards(assembled(), CFG, stable_count=CFG.stable_steps - 1)[MAIN_INDEX] == 0.0
    for name in PART_NAMES:
        missing = assembled(**{name: on_table(name)})
        assert all_rewards(missing, CFG, stable_count=99)[MAIN_INDEX] == 0.0, f"{name} not placed"
    moving = assembled(gear_c=seated_part("gear_c", speed_m_s=0.2))
    assert all_rewards(moving, CFG, stable_count=99)[MAIN_INDEX] == 0.0
    with pytest.raises(AssemblyConfigError, match="lacks parts"):
        all_rewards(AssemblyState({"gear_a": seated_part("gear_a")}), CFG, 1)


def test_axis_tilt():
    assert axis_tilt_deg(UPRIGHT) == pytest.approx(0.0)
    assert axis_tilt_deg(tilted(30.0)) == pytest.approx(30.0)
    assert axis_tilt_deg(np.array([0.0, 0.0, np.sin(0.6), np.cos(0.6)])) == pytest.approx(0.0), "yaw is free"


def test_rewards_module_is_pybullet_free():
    code = ("import sys, sim_bridge.assembly.rewards, sim_bridge.assembly.parts; "
            "assert 'pybullet' not in sys.modules, 'pybullet imported'")
    subprocess.run([sys.executable, "-c", code], check=True)


@pytest.mark.parametrize("field, value", [
    ("lift_m", float("nan")), ("near_xy_m", -0.01), ("stable_steps", 0), ("stable_steps", 1.5),
    ("seat_tolerance_m", "4 mm"), ("max_tilt_deg", float("inf")),
])
def test_bad_config_raises(field, value):
    with pytest.raises(AssemblyConfigError, match=field):
        AssemblyRewardConfig(**{field: value})


# -- the scene in the physics ---------------------------------------------------------------

@pytest.fixture(scope="module")
def env():
    from sim_bridge.assembly.env import AssemblyEnv

    e = AssemblyEnv()
    yield e
    e.close()


def _settle(env, n: int = 30):
    for _ in range(n):
        obs, _, _, _, info = env.step(4)  # "up": the hand stays out of the way
    return obs, info


def test_parts_dropped_over_their_shafts_are_placed_in_the_physics(env):
    """Parts let go over their shafts slide down them and seat; the reward reads that from the
    poses. A gear dropped before its spacer lands on the plate and is not placed."""
    env.reset(seed=0)
    w = env.world
    for name in PART_NAMES:  # spacers first, each 1 cm over the shaft's top
        spec = PARTS[name]
        if spec.kind == "spacer":
            w.place_part(name, [*spec.shaft_xy, SHAFT_TOP_Z_M + 0.01 + spec.height_m / 2.0], yaw_rad=0.3)
    obs, info = _settle(env)
    assert sorted(info["placed"]) == ["spacer_a", "spacer_b", "spacer_c"]
    for name in ("gear_a", "gear_b", "gear_c"):
        spec = PARTS[name]
        w.place_part(name, [*spec.shaft_xy + [0.003, -0.002], SHAFT_TOP_Z_M + 0.005 + spec.height_m / 2.0])
    obs, info = _settle(env)
    assert sorted(info["placed"]) == sorted(PART_NAMES)
    assert info["success"], "all six seated and still: assembled"

    env.reset(seed=1)
    spec = PARTS["gear_b"]
    w.place_part("gear_b", [*spec.shaft_xy, SHAFT_TOP_Z_M + 0.005 + spec.height_m / 2.0])
    obs, info = _settle(env)
    z = w.body_state(w.parts["gear_b"]).position[2] - spec.height_m / 2.0
    assert z == pytest.approx(PLATE_TOP_Z_M, abs=0.003), "the gear slid down to the plate"
    assert "gear_b" not in info["placed"], "a gear without its spacer is not placed"


@pytest.mark.parametrize("action", [8, -1, 2.5, "up", None])
def test_unknown_actions_raise(env, action):
    env.reset(seed=0)
    with pytest.raises(IntentionError, match="action"):
        env.step(action)


def test_bad_arguments():
    from sim_bridge.assembly.env import AssemblyEnv
    from sim_bridge.assembly.expert import AssemblyExpert

    with pytest.raises(ValueError, match="obs_mode"):
        AssemblyEnv(obs_mode="pixels")
    with pytest.raises(ValueError, match="max_steps"):
        AssemblyEnv(max_steps=0)
    with pytest.raises(ValueError, match="step_m"):
        AssemblyEnv(step_m=0.02)
    with pytest.raises(AssemblyConfigError, match="reward_config"):
        AssemblyEnv(reward_config={"lift_m": 0.04})
    with pytest.raises(ValueError, match="not a valid assembly order"):
        AssemblyExpert(order=["gear_a", "spacer_a", "spacer_b", "gear_b", "spacer_c", "gear_c"])


@pytest.mark.parametrize("obs_mode", ["state", "image"])
def test_check_env_passes(obs_mode):
    from sim_bridge.assembly.env import AssemblyEnv

    e = AssemblyEnv(obs_mode=obs_mode, max_steps=5)
    try:
        check_env(e, skip_render_check=True)
        obs, info = e.reset(seed=2)
        assert e.observation_space.contains(obs)
        obs, reward, terminated, truncated, info = e.step(5)
        assert info["rewards"].shape == (len(INTENTIONS),) and info["rewards"].dtype == np.float32
        assert reward == info["rewards"][MAIN_INDEX] and terminated is False
        if obs_mode == "image":
            assert obs["images"].shape == (1, 96, 96, 3) and obs["images"].std() > 5
    finally:
        e.close()


def _rollout(e, seed: int, actions) -> np.ndarray:
    obs, _ = e.reset(seed=seed)
    out = [obs]
    for a in actions:
        obs, *_ = e.step(int(a))
        out.append(obs)
    return np.array(out)


def test_same_seed_same_trajectory_whatever_came_before(env):
    actions = np.random.default_rng(11).integers(0, 8, 40)
    a = _rollout(env, 3, actions)
    _rollout(env, 4, actions[::-1])  # an unrelated episode in between must not matter
    b = _rollout(env, 3, actions)
    np.testing.assert_array_equal(a, b)
    c = _rollout(env, 5, actions)
    assert not np.array_equal(a[0], c[0]), "another seed places the parts elsewhere"


@pytest.mark.parametrize("order", ["forward", "reverse"])
def test_expert_assembles_in_two_valid_orders(env, order):
    from sim_bridge.assembly.expert import ORDERS, AssemblyExpert

    expert = AssemblyExpert(ORDERS[order])
    obs, info = env.reset(seed=7)
    assert info["rewards"].sum() == 0.0
    placed_order, fired = [], np.zeros(len(INTENTIONS))
    for t in range(env.max_steps):  # noqa: B007 - t is read after the loop, in the failure message
        obs, reward, _, _, info = env.step(expert.act(obs))
        fired = np.maximum(fired, info["rewards"])
        placed_order += [n for n in info["placed"] if n not in placed_order]
        if info["success"]:
            break
    assert info["success"] and reward == 1.0, f"{order}: placed only {info['placed']} in {t + 1} actions"
    assert placed_order == list(ORDERS[order])
    assert fired.tolist() == [1.0] * len(INTENTIONS), "every lift, near and placed reward fired on the way"


def test_registered_id_renders():
    e = gym.make("skillgraph/Assembly-v0", render_mode="rgb_array")
    try:
        e.reset(seed=0)
        frame = e.render()
        assert frame.shape == (240, 320, 3) and frame.dtype == np.uint8 and frame.std() > 5
    finally:
        e.close()


def test_scene_registry():
    from sim_bridge.sacq_scenes import SCENES, SceneError, scene

    assert set(SCENES) == {"stack", "assembly"}
    asm = scene("assembly")
    assert asm.intentions() == INTENTIONS and asm.state_size() == 91 and asm.env_id == "skillgraph/Assembly-v0"
    assert asm.make_expert(order="reverse").order[0] == "spacer_c"
    with pytest.raises(SceneError, match="unknown assembly order"):
        asm.make_expert(order="sideways")
    with pytest.raises(SceneError, match="has no order"):
        scene("stack").make_expert(order="reverse")
    with pytest.raises(SceneError, match="unknown SAC-Q scene 'kitchen'"):
        scene("kitchen")
