"""The tabletop world: determinism, detectors, controller limits, cameras, bad input."""

from __future__ import annotations

import logging
from dataclasses import replace

import numpy as np
import pytest

from sim_bridge.robot.panda import DOWN_QUAT_XYZW, WORKSPACE_HIGH_M
from sim_bridge.tabletop.expert_rollout import expert_episode
from sim_bridge.tabletop.layout import LAYOUT
from sim_bridge.tabletop.skills import (
    DRAWER_OPEN_M,
    SLIDER_MOVE_M,
    is_success,
    precondition_holds,
    sample_precondition,
)
from sim_bridge.tabletop.world import SceneState, with_lights
from skillgraph.errors import PoseTargetError, SceneStateError, SeedError, UnknownSkillError
from skillgraph.skill_ids import SKILL_IDS

CENTRE = np.array([0.34, 0.0, 0.24])


def test_same_seed_same_trajectory(world):
    a = expert_episode(world, "C", seed=11)
    b = expert_episode(world, "C", seed=11)
    c = expert_episode(world, "C", seed=12)
    assert a.steps == b.steps
    pa = np.array([f.ee_position for f in a.frames])
    pb = np.array([f.ee_position for f in b.frames])
    np.testing.assert_array_equal(pa, pb)
    pc = np.array([f.ee_position for f in c.frames])
    assert pc.shape != pa.shape or not np.array_equal(pa, pc)


def test_control_step_advances_sim_time_by_one_30hz_tick(world):
    world.reset(CENTRE, DOWN_QUAT_XYZW, scene=SceneState())
    assert world.sim_time_ns == 0
    for _ in range(3):
        world.step(CENTRE, DOWN_QUAT_XYZW, 0.0)
    assert world.sim_time_ns == 100_000_000  # 3 / 30 s


def test_controller_tracks_a_pose_target(world):
    world.reset(CENTRE, DOWN_QUAT_XYZW, scene=SceneState())
    goal = np.array([0.42, 0.12, 0.20])
    for _ in range(45):
        world.step(goal, DOWN_QUAT_XYZW, 0.0)
    pos, quat = world.ee_pose()
    assert np.linalg.norm(pos - goal) < 0.005
    assert abs(abs(float(np.dot(quat, DOWN_QUAT_XYZW))) - 1.0) < 1e-3


def _moved(state: SceneState, **kw) -> SceneState:
    return with_lights(replace(state, **kw))


@pytest.mark.parametrize("skill", SKILL_IDS)
def test_detector_fires_when_the_joint_is_moved_by_hand(world, skill):
    rng = np.random.default_rng(5)
    start = sample_precondition(skill, rng)
    assert precondition_holds(skill, start)
    world.reset(CENTRE, DOWN_QUAT_XYZW, scene=start)
    s0 = world.scene_state()
    assert not is_success(skill, s0, s0), "a skill must not count as done at its start"
    goal = {
        "A": dict(drawer=s0.drawer + DRAWER_OPEN_M + 0.005),
        "A'": dict(drawer=0.0),
        "B": dict(switch=0.2),
        "B'": dict(switch=-0.2),
        "C": dict(slider=s0.slider + SLIDER_MOVE_M + 0.005),
        "C'": dict(slider=s0.slider - SLIDER_MOVE_M - 0.005),
        "D": dict(led=True),
    }[skill]
    # Half-way is not enough for the distance skills.
    if skill in ("A", "C", "C'"):
        (name, target), = goal.items()
        world.set_scene_state(_moved(s0, **{name: (getattr(s0, name) + target) / 2}))
        assert not is_success(skill, s0, world.scene_state())
    world.set_scene_state(_moved(s0, **goal))
    assert is_success(skill, s0, world.scene_state())


def test_other_joints_moving_do_not_fire_a_detector(world):
    rng = np.random.default_rng(9)
    for skill in SKILL_IDS:
        s0 = sample_precondition(skill, rng)
        world.reset(CENTRE, DOWN_QUAT_XYZW, scene=s0)
        s0 = world.scene_state()
        unrelated = {"A": "slider", "A'": "slider", "B": "drawer", "B'": "drawer", "C": "drawer",
                     "C'": "drawer", "D": "switch"}[skill]
        lo, hi = {"slider": (0.0, LAYOUT.slider.travel_m), "drawer": (0.0, LAYOUT.drawer.travel_m),
                  "switch": (-0.4, 0.4)}[unrelated]
        for value in (lo, hi):
            if skill == "D" or unrelated != "switch":
                world.set_scene_state(_moved(s0, **{unrelated: value}))
                assert not is_success(skill, s0, world.scene_state()), (skill, unrelated, value)


def test_button_press_toggles_led_and_latches(world):
    world.reset(CENTRE, DOWN_QUAT_XYZW, scene=SceneState(led=False))
    b = LAYOUT.button
    pressed = replace(world.scene_state(), button=-b.travel_m)
    world.set_scene_state(replace(pressed, led=False))
    world._button_armed = True  # noqa: SLF001 - a press that starts from a released button
    world.step(CENTRE, DOWN_QUAT_XYZW, 0.0)
    assert world.scene_state().led is True
    # Holding the button down does not toggle again; the spring releases it and it re-arms.
    for _ in range(30):
        world.step(CENTRE, DOWN_QUAT_XYZW, 0.0)
    state = world.scene_state()
    assert state.led is True
    assert state.button > b.release_threshold_m


def test_scene_state_out_of_range_is_refused(world):
    with pytest.raises(SceneStateError, match="drawer"):
        world.set_scene_state(SceneState(drawer=0.5))
    with pytest.raises(SceneStateError, match="switch"):
        world.set_scene_state(SceneState(switch=float("nan")))


def test_nan_and_inf_pose_targets_are_refused(world):
    world.reset(CENTRE, DOWN_QUAT_XYZW, scene=SceneState())
    before = world.ee_pose()[0]
    with pytest.raises(PoseTargetError, match="NaN/inf"):
        world.step([np.nan, 0.0, 0.2], DOWN_QUAT_XYZW, 0.0)
    with pytest.raises(PoseTargetError, match="NaN/inf"):
        world.step(CENTRE, [np.inf, 0, 0, 1], 0.0)
    with pytest.raises(PoseTargetError, match="zero norm"):
        world.step(CENTRE, [0, 0, 0, 0], 0.0)
    with pytest.raises(PoseTargetError, match="shape"):
        world.step([0.3, 0.0], DOWN_QUAT_XYZW, 0.0)
    with pytest.raises(PoseTargetError, match="gripper"):
        world.step(CENTRE, DOWN_QUAT_XYZW, float("nan"))
    assert world.sim_time_ns == 0, "a refused target must not advance the simulation"
    np.testing.assert_allclose(world.ee_pose()[0], before)


def test_non_unit_quaternion_is_renormalised_with_a_warning(world, caplog):
    world.reset(CENTRE, DOWN_QUAT_XYZW, scene=SceneState())
    with caplog.at_level(logging.WARNING):
        result = world.step(CENTRE, 3.0 * DOWN_QUAT_XYZW, 0.0)
    assert result.target.renormalised
    assert np.isclose(np.linalg.norm(result.target.quat_xyzw), 1.0)
    assert "renormalised" in caplog.text


def test_out_of_workspace_target_is_clamped_with_a_warning(world, caplog):
    world.reset(CENTRE, DOWN_QUAT_XYZW, scene=SceneState())
    with caplog.at_level(logging.WARNING):
        result = world.step([2.0, 0.0, 5.0], DOWN_QUAT_XYZW, 0.0)
    assert result.target.clamped
    assert result.target.position[0] == WORKSPACE_HIGH_M[0]
    assert result.target.position[2] == WORKSPACE_HIGH_M[2]
    assert "clamped" in caplog.text


def test_unknown_skill_and_bad_seed(world):
    with pytest.raises(UnknownSkillError, match="valid skills"):
        expert_episode(world, "E", seed=0)
    for bad in (-1, 1.5, "3", True, 2**64):
        with pytest.raises(SeedError):
            expert_episode(world, "A", seed=bad)


def test_cameras_render_only_on_request_and_show_the_lights(world):
    world.reset(CENTRE, DOWN_QUAT_XYZW, scene=SceneState(switch=-0.3))
    grip = world.gripper_image()
    assert grip.shape == (64, 64, 3) and grip.dtype == np.uint8
    off = world.static_image()
    world.set_scene_state(with_lights(replace(world.scene_state(), switch=0.3)))
    on = world.static_image()
    assert off.shape == (240, 320, 3)
    assert np.abs(on.astype(int) - off.astype(int)).sum() > 0, "the lightbulb must look different when on"
