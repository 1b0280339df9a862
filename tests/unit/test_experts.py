"""The scripted experts: success from SSP starts (the full 50-seed measurement is
`skillgraph-demos --check`; here a smaller seed set), the one loop behind SSP, wide and
transition starts, and the transit over the desk."""

from __future__ import annotations

import numpy as np
import pytest

from sim_bridge.tabletop.expert_rollout import (
    PREFIX_EXPERT_RNG_STREAM,
    WIDE_REGION,
    expert_episode,
    expert_prefix,
    reset_to_start,
    run_expert_from_current,
    transition_episode,
)
from sim_bridge.tabletop.experts import (
    TRANSIT_Z_M,
    Waypoint,
    hand_hits,
    plan_waypoints,
    scene_obstacles,
    swept_obstacles,
    transit_waypoints,
)
from sim_bridge.tabletop.layout import LAYOUT
from sim_bridge.tabletop.skills import SSP_REGION, precondition_holds, random_scene, sample_precondition
from sim_bridge.tabletop.world import SceneState
from skillgraph.seeding import make_rng
from skillgraph.skill_ids import SKILL_IDS

SEEDS = range(1000, 1020)  # not the seeds the shipped demos use


@pytest.mark.slow  # expert success over many seeds
@pytest.mark.parametrize("skill", SKILL_IDS)
def test_expert_success_rate(world, skill):
    results = [expert_episode(world, skill, seed, keep_frames=False) for seed in SEEDS]
    successes = sum(r.success for r in results)
    assert successes >= 19, f"{skill}: {successes}/20 (failed seeds {[r.seed for r in results if not r.success]})"
    # Success means the scene says so, not that the episode ran out.
    for r in results:
        if r.success:
            assert r.steps < 240


def _same_frames(a, b) -> None:
    assert len(a) == len(b)
    for fa, fb in zip(a, b, strict=True):
        assert fa.t_ns == fb.t_ns and fa.scene == fb.scene and fa.gripper_command_m == fb.gripper_command_m
        for name in ("ee_position", "ee_quat_xyzw", "joint_position", "joint_velocity", "pose_target"):
            np.testing.assert_array_equal(getattr(fa, name), getattr(fb, name))


@pytest.mark.parametrize("skill", ["A", "C'"])
def test_reset_then_run_from_current_state_is_expert_episode(world, skill):
    whole = expert_episode(world, skill, 5)
    start = reset_to_start(world, skill, 5)
    split = run_expert_from_current(world, skill, start.rng, 5, (start.position, start.quat_xyzw))
    assert (split.success, split.steps, split.start_scene, split.final_scene) == \
        (whole.success, whole.steps, whole.start_scene, whole.final_scene)
    _same_frames(split.frames, whole.frames)


def test_expert_prefix_is_the_expert_from_the_current_state(world):
    reset_to_start(world, "B", 7)
    run = expert_prefix(7)(world, "B", 200)
    reset_to_start(world, "B", 7)
    direct = run_expert_from_current(world, "B", np.random.default_rng([7, PREFIX_EXPERT_RNG_STREAM]), 7,
                                     max_steps=200, keep_frames=False)
    assert run.success and (run.steps, run.start_scene, run.final_scene) == \
        (direct.steps, direct.start_scene, direct.final_scene)


def test_transition_demo_starts_where_the_expert_prefix_left_the_world(world):
    ep = transition_episode(world, "A", "D", 40_018)
    assert ep.start.feasible and ep.start.prefix.success
    result = ep.result
    assert result is not None and result.success
    first = result.frames[0]
    # Y starts in the scene X left (the drawer opened), its stamps from 0, the LED off.
    assert first.scene == ep.start.scene and first.t_ns == 0
    assert ep.start.scene.drawer - ep.start.prefix.start_scene.drawer >= 0.12
    assert precondition_holds("D", first.scene) and result.final_scene.led


def test_transition_demo_is_not_run_from_an_infeasible_start(world):
    ep = transition_episode(world, "C", "B", 40_001, max_steps=3)  # X cannot finish in 3 steps
    assert not ep.start.feasible and ep.result is None
    assert ep.start.why_infeasible == "C failed after 3 steps"


def test_ssp_starts_never_need_a_transit():
    # The straight approach from the SSP box is what the shipped demos hold.
    for skill in SKILL_IDS:
        for seed in range(60):
            rng = make_rng(seed)
            pos, _ = SSP_REGION.sample(rng)
            scene = sample_precondition(skill, rng)
            assert transit_waypoints(pos, plan_waypoints(skill, scene, rng)[0], scene) == [], (skill, seed)


def test_a_start_hooked_in_the_handle_lifts_before_moving_across():
    d = LAYOUT.drawer
    scene = SceneState(drawer=0.14, slider=0.0, switch=-0.3)
    hooked = np.array([d.front_x - d.handle_gap_m / 2.0 - scene.drawer, d.y, 0.07])  # where A ends
    assert "drawer" in hand_hits(hooked, scene_obstacles(scene), 0.01)
    first = Waypoint(np.array([0.40, -0.08, 0.14]))  # above the button
    lift, across = transit_waypoints(hooked, first, scene)
    np.testing.assert_allclose(lift.position, [hooked[0], hooked[1], TRANSIT_Z_M])
    np.testing.assert_allclose(across.position, [0.40, -0.08, TRANSIT_Z_M])


def test_a_wide_start_across_the_lever_goes_over_it():
    scene = SceneState(drawer=0.0, slider=0.0, switch=0.3)
    start = np.array([0.42, 0.25, 0.15])  # low, left of the lever, clear of everything
    assert not hand_hits(start, swept_obstacles(), WIDE_REGION.clearance_m)
    first = Waypoint(np.array([0.52, -0.15, 0.27]))  # B' approaches the knob from the right
    assert len(transit_waypoints(start, first, scene)) == 2


def test_wide_starts_are_clear_of_the_desk_and_cover_more_than_the_ssp_box(world):
    rng = make_rng(0)
    starts = [WIDE_REGION.sample(rng) for _ in range(300)]
    pos = np.array([p for p, _ in starts])
    lo = np.asarray(WIDE_REGION.center_m) - WIDE_REGION.half_extent_m
    hi = np.asarray(WIDE_REGION.center_m) + WIDE_REGION.half_extent_m
    assert np.all(pos >= lo) and np.all(pos <= hi)
    assert not any(hand_hits(p, swept_obstacles(), WIDE_REGION.clearance_m) for p in pos)
    ssp_lo = np.asarray(SSP_REGION.center_m) - SSP_REGION.half_extent_m
    ssp_hi = np.asarray(SSP_REGION.center_m) + SSP_REGION.half_extent_m
    outside = np.any((pos < ssp_lo) | (pos > ssp_hi), axis=1)
    assert outside.mean() > 0.6
    # In PyBullet: reset there in a random scene and no moving link of the robot touches the
    # desk (its base link stands on the table).
    p = world._p  # the physics client, to ask it for contacts
    for (position, quat), seed in zip(starts[:20], range(20), strict=True):
        world.reset(position, quat, scene=random_scene(make_rng(seed)))
        touching = [c for c in p.getClosestPoints(world.robot.body, world.desk, 0.0) if c[3] != -1]
        assert not touching, (position, touching[:1])
