"""One part of the gear assembly as the whole task (the SAC-Q ladder's rung (b)): the env's
intentions and rewards are that part's, and expert bags of the whole assembly read as it."""

from __future__ import annotations

from pathlib import Path

import gymnasium
import numpy as np
import pytest
from episode_helpers import as_trajectory, lockstep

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
        retarget(whole.trajectories[:1], whole.intentions, env.intentions, lambda r, o: r)


def _obs_holding(name: str, offset_m=(0.0, 0.0, 0.0), width_m: float | None = None) -> np.ndarray:
    """A state observation with the grasp point at ``name``'s centre minus ``offset_m`` and the
    gripper ``width_m`` wide (default: closed on the part)."""
    from sim_bridge.assembly.observation import GRASP, STATE_SIZE, WIDTH, part_position
    from sim_bridge.assembly.parts import PART_NAMES, PARTS

    obs = np.zeros(STATE_SIZE, np.float32)
    for i in range(len(PART_NAMES)):  # parts on a row, far from each other
        base = 13 + 13 * i
        obs[base:base + 3] = (0.5, -0.15 + 0.06 * i, 0.02)
    obs[GRASP] = part_position(obs, name) - np.asarray(offset_m, np.float32)
    obs[WIDTH] = 2.0 * PARTS[name].outer_apothem_m if width_m is None else width_m
    return obs


@pytest.mark.parametrize(("offset", "width", "fires"), [
    ((0.0, 0.0, 0.0), None, True),
    ((0.008, -0.008, 0.0), None, True),  # within 12 mm horizontally
    ((0.015, 0.0, 0.0), None, False),  # closed on the rim, half a cell off
    ((0.0, 0.0, 0.015), None, False),  # below or above the grasp point
    ((0.0, 0.0, 0.0), 0.08, False),  # fingers open around it
    ((0.0, 0.0, 0.0), 0.01, False),  # fingers shut past it: not holding it
])
def test_grasp_fires_only_when_the_part_is_held_centred_between_closed_fingers(offset, width, fires):
    from sim_bridge.assembly.observation import grasp_rewards
    from sim_bridge.assembly.rewards import AssemblyRewardConfig

    obs = _obs_holding("gear_a", offset, width)
    r = grasp_rewards(obs, ("spacer_a", "gear_a"), AssemblyRewardConfig())
    assert r.dtype == np.float32 and r.tolist() == [0.0, 1.0 if fires else 0.0]
    batch = grasp_rewards(np.stack([obs, _obs_holding("spacer_a")]), ("spacer_a", "gear_a"), AssemblyRewardConfig())
    assert batch.shape == (2, 2) and batch[1].tolist() == [1.0, 0.0]
    with pytest.raises(ValueError, match="91 floats"):
        grasp_rewards(obs[:-1], ("gear_a",), AssemblyRewardConfig())


def test_the_grasps_task_is_the_task_plus_grasps_the_expert_earns_and_bags_read_alike():
    """With grasp intentions the scene is the same step for step; the expert's grasp of each part
    fires its grasp reward, and the rewards read from a recorded episode equal the live ones."""
    from skillgraph.sacq.bag import retarget

    env = gymnasium.make("skillgraph/AssemblyShaftAGrasps-v0").unwrapped
    plain = gymnasium.make("skillgraph/AssemblyShaftA-v0").unwrapped
    whole = AssemblyEnv()
    try:
        assert env.intentions[:2] == ("grasp_spacer_a", "grasp_gear_a") and env.main_intention == "shaft_a"
        assert env.intentions[2:] == plain.intentions and env.max_steps == 150
        actions, (live, p, w) = lockstep([env, plain, whole], AssemblyExpert().act, 5, 150)
        assert all(np.array_equal(o, o_p) for o, o_p in zip(live.observations, p.observations, strict=True))
        assert live.returned == p.returned and np.array_equal(np.array(live.rewards)[:, 2:], np.array(p.rewards))
        live_a = np.array(live.rewards)
        assert live_a[:, 0].any() and live_a[:, 1].any() and live.info["success"]
        assert not (live_a[:, 0] * live_a[:, 1]).any()  # one part in the hand at a time
        (read,) = retarget([as_trajectory(w, actions)], whole.intentions, env.intentions, env.task_rewards)
        assert np.array_equal(read.rewards, live_a)
        with pytest.raises(ValueError, match="needs them"):
            env.task_rewards(np.array(w.rewards))
    finally:
        env.close()
        plain.close()
        whole.close()


def test_the_cues_say_over_which_part_the_hand_is_what_it_holds_and_what_is_seated():
    from sim_bridge.assembly.observation import PREDICATE_SIZE, STATE_SIZE, predicates, with_predicates
    from sim_bridge.assembly.parts import PART_NAMES, PARTS
    from sim_bridge.assembly.rewards import AssemblyRewardConfig

    cfg = AssemblyRewardConfig()
    i_gear = PART_NAMES.index("gear_a")
    held = predicates(_obs_holding("gear_a"), cfg)
    assert held.shape == (PREDICATE_SIZE,) and held.dtype == np.float32
    over, holding, seated = held[:6], held[6:12], held[12:]
    assert over.tolist() == [float(i == i_gear) for i in range(6)] and holding.tolist() == over.tolist()
    assert not seated.any()  # every part on the table, far from its shaft
    beside = predicates(_obs_holding("gear_a", (0.0, 0.02, 0.0), width_m=0.08), cfg)
    assert not beside[:12].any()  # 2 cm off along one axis: not over it; fingers open: not held
    assert predicates(_obs_holding("gear_a", (0.012, -0.012, 0.03), width_m=0.08), cfg)[i_gear] == 1.0
    obs = _obs_holding("gear_a", (0.0, 0.0, 0.05), width_m=0.08)
    base = 13 + 13 * PART_NAMES.index("spacer_b")  # spacer b seated on its shaft, upright
    spec = PARTS["spacer_b"]
    obs[base:base + 3] = (*spec.shaft_xy, spec.seat_z_m + spec.height_m / 2.0)
    obs[base + 3:base + 7] = (0.0, 0.0, 0.0, 1.0)
    assert predicates(obs, cfg)[12:].tolist() == [float(n == "spacer_b") for n in PART_NAMES]
    obs[base + 3:base + 7] = (0.2, 0.0, 0.0, 0.98)  # tilted 23 degrees: not seated
    assert not predicates(obs, cfg)[12:].any()
    two = np.stack([obs, _obs_holding("gear_a")])
    rows = with_predicates(two, cfg)
    assert rows.shape == (2, STATE_SIZE + PREDICATE_SIZE) and np.array_equal(rows[:, :STATE_SIZE], two)
    assert np.array_equal(rows[:, STATE_SIZE:], predicates(two, cfg))
    with pytest.raises(ValueError, match="91 floats"):
        with_predicates(rows, cfg)


def test_the_cued_task_sees_the_same_scene_and_reads_its_cues_back_from_a_recorded_episode():
    """AssemblyShaftAGraspsCues-v0 is AssemblyShaftAGrasps-v0 with the cues appended: the same
    physics under the same actions, the cues within the observation space, and a recorded
    91-float episode maps to exactly the observations and rewards the live env gave."""
    from sim_bridge.assembly.observation import STATE_SIZE, with_predicates
    from skillgraph.sacq.bag import retarget

    cued = gymnasium.make("skillgraph/AssemblyShaftAGraspsCues-v0").unwrapped
    whole = AssemblyEnv()
    try:
        assert cued.predicates and cued.observation_space.shape == (STATE_SIZE + 18,)
        expert = AssemblyExpert()  # it reads the first 91 floats: the same actions from either
        actions, (live, w) = lockstep([cued, whole], expert.act, 7, 80)
        for o, o_w in zip(live.observations, w.observations, strict=True):
            assert expert.act(o) == expert.act(o_w) and cued.observation_space.contains(o)
            assert np.array_equal(o, with_predicates(o_w, cued.reward_config))
        cues = np.array(live.observations)[:, STATE_SIZE:]
        assert cues[:, 6].any() and cues[:, 12].any()  # spacer a held, then seated, within 80 actions
        (read,) = retarget([as_trajectory(w, actions)], whole.intentions, cued.intentions, cued.task_rewards,
                           cued.observation_of_recorded)
        assert np.array_equal(read.obs, np.array(live.observations))
        assert np.array_equal(read.rewards, np.array(live.rewards))
    finally:
        cued.close()
        whole.close()


def test_the_trainer_reads_whole_assembly_bags_with_the_cues_of_the_cued_env():
    from sim_bridge.assembly.observation import STATE_SIZE
    from skillgraph_cli.train_sacq import _demos

    bag = REPO / "recordings" / "demos_assembly" / "expert_eps0.1_forward_seed400000"
    cued = gymnasium.make("skillgraph/AssemblyCues-v0").unwrapped
    plain = AssemblyEnv()
    try:
        assert cued.intentions == plain.intentions  # the cues alone change no intention
        with_cues, _ = _demos([bag], 2, cued)
        without, _ = _demos([bag], 2, plain)
    finally:
        cued.close()
        plain.close()
    for c, p in zip(with_cues, without, strict=True):
        assert c.obs.shape == (len(p) + 1, STATE_SIZE + 18) and p.obs.shape == (len(p) + 1, STATE_SIZE)
        assert np.array_equal(c.obs[:, :STATE_SIZE], p.obs) and np.array_equal(c.rewards, p.rewards)
        assert np.array_equal(c.obs, cued.observation_of_recorded(p.obs))


def test_a_cued_agent_gets_its_cues_from_the_observation_the_scene_publishes():
    from sim_bridge.assembly.observation import STATE_SIZE, with_predicates
    from sim_bridge.assembly.rewards import AssemblyRewardConfig
    from sim_bridge.sacq_scenes import SceneError, agent_observation

    obs = _obs_holding("spacer_b")
    plain = agent_observation("assembly", STATE_SIZE, "skillgraph/Assembly-v0")
    assert plain(obs) is obs
    cued = agent_observation("assembly", STATE_SIZE + 18, "skillgraph/AssemblyCues-v0")
    assert np.array_equal(cued(obs), with_predicates(obs, AssemblyRewardConfig()))
    for dim, env_id in ((STATE_SIZE + 18, "skillgraph/Assembly-v0"), (STATE_SIZE + 18, None),
                        (STATE_SIZE + 18, "no/Such-v0"), (29, "skillgraph/Stack-v0")):
        with pytest.raises(SceneError, match=f"takes {dim} observation values.*publishes {STATE_SIZE}"):
            agent_observation("assembly", dim, env_id)


def test_the_seat_cues_follow_the_cues_and_flag_each_part_over_its_own_seat_before_it_sits():
    """AssemblySeatCues-v0 gives the cued env's 109 floats and then, per part, "over its own
    shaft, not yet seated": on for the expert's descent onto each shaft, off once seated; the
    recorded 91 floats read back to the same 115, on the graph too; without the cues refused."""
    from sim_bridge.assembly.observation import PREDICATE_SIZE, SEAT_CUE_SIZE, STATE_SIZE, seated_flags
    from sim_bridge.assembly.rewards import AssemblyConfigError, AssemblyRewardConfig
    from sim_bridge.sacq_scenes import agent_observation

    seats, cued = (gymnasium.make("skillgraph/AssemblySeatCues-v0").unwrapped,
                   gymnasium.make("skillgraph/AssemblyCues-v0").unwrapped)
    try:
        n = STATE_SIZE + PREDICATE_SIZE
        assert SEAT_CUE_SIZE == 6 and seats.observation_space.shape == (n + SEAT_CUE_SIZE,)
        _, (s, c) = lockstep([seats, cued], lambda o: AssemblyExpert().act(o[:STATE_SIZE]), 800001, 300)
        obs = np.array(s.observations)
        assert np.array_equal(obs[:, :n], np.array(c.observations))
        assert np.array_equal(np.array(s.rewards), np.array(c.rewards))
        over = obs[:, n:].astype(bool)
        seated = seated_flags(obs[:, :STATE_SIZE], AssemblyRewardConfig())
        assert seated[-1].all(), "the expert assembles this seed"
        for p in range(6):
            first_seated = int(np.argmax(seated[:, p]))
            assert over[:first_seated, p].any() and over[first_seated - 1, p], p  # over its seat, then seated
            assert not (over[:, p] & seated[:, p]).any(), p
        assert np.array_equal(seats.observation_of_recorded(obs[:, :STATE_SIZE]), obs)
        act = agent_observation("assembly", n + SEAT_CUE_SIZE, "skillgraph/AssemblySeatCues-v0")
        assert np.array_equal(act(obs[-1, :STATE_SIZE]), obs[-1])
    finally:
        seats.close()
        cued.close()
    with pytest.raises(AssemblyConfigError, match="need predicates=True"):
        AssemblyEnv(seat_cues=True)
