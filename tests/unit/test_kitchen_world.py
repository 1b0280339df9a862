"""The kitchen's world: the pinned env, the Cartesian controller, the env's own success flags, the experts."""

from __future__ import annotations

import tomllib
from importlib import metadata
from pathlib import Path

import numpy as np
import pytest

from sim_bridge.kitchen.rollout import expert_episode
from sim_bridge.kitchen.scene import FLAG_NAMES, KITCHEN, OBJECT_JOINTS, KitchenScene, scene_from_arrays
from sim_bridge.kitchen.world import KitchenWorld
from sim_bridge.scenes import skill_scene
from skillgraph.errors import PoseTargetError, SceneStateError

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def world():
    with KitchenWorld(width=64, height=48) as w:
        yield w


def test_the_pins_are_the_ones_that_work_and_are_installed() -> None:
    deps = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["dependencies"]
    assert "mujoco==3.3.7" in deps and "gymnasium-robotics==1.4.2" in deps
    assert metadata.version("mujoco") == "3.3.7" and metadata.version("gymnasium-robotics") == "1.4.2"


def test_a_reset_is_seeded_and_a_step_moves_the_env(world: KitchenWorld) -> None:
    world.reset(3)
    q3 = world.arm_joints()[0]
    world.reset(4)
    assert not np.allclose(world.arm_joints()[0][:7], q3[:7])  # randomised starts
    world.reset(3)
    np.testing.assert_allclose(world.arm_joints()[0], q3)
    pos, quat = world.ee_pose()
    world.step(pos + [0.0, 0.0, 0.05], quat, 0.08)
    assert world.control_steps == 1 and world.sim_time_ns == 80_000_000
    assert world.ee_pose()[0][2] > pos[2] + 0.005


def test_the_controller_reaches_a_pose_target_within_a_few_millimetres(world: KitchenWorld) -> None:
    world.reset(5)
    pos, quat = world.ee_pose()
    goal = pos + np.array([0.06, -0.05, 0.08])
    for _ in range(30):
        world.step(goal, quat, 0.0)
    got, got_q = world.ee_pose()
    assert np.linalg.norm(got - goal) < 0.004
    assert abs(abs(float(np.dot(got_q, quat))) - 1.0) < 1e-3
    assert world.gripper_opening_m() < 0.005  # closed as commanded


def test_a_non_finite_target_is_refused_before_it_steps(world: KitchenWorld) -> None:
    world.reset(0)
    pos, quat = world.ee_pose()
    with pytest.raises(PoseTargetError, match="must be finite"):
        world.step(pos * np.nan, quat, 0.0)
    assert world.control_steps == 0


def test_the_flags_are_the_envs_completion_test(world: KitchenWorld) -> None:
    world.reset(0)
    q, v = world.data.qpos.copy(), world.data.qvel.copy()
    q[9 + OBJECT_JOINTS.index("microwave")] = -0.75  # the env's goal for the microwave
    world.env.robot_env.set_state(q, v)
    world.step(*world.ee_pose(), 0.08)
    flags = dict(zip(FLAG_NAMES, world.flags(), strict=True))
    assert flags["microwave"] and not any(v for k, v in flags.items() if k != "microwave")


def test_the_scene_table_judges_by_the_flags_and_refuses_a_short_state() -> None:
    assert skill_scene("kitchen") is KITCHEN and KITCHEN.control_dt_s == 0.08 and KITCHEN.gripper_opening_m is None
    flags = {f: f == "kettle" for f in FLAG_NAMES}
    scene = scene_from_arrays(list(OBJECT_JOINTS), np.zeros(len(OBJECT_JOINTS)), flags)
    assert isinstance(scene, KitchenScene)
    assert KITCHEN.is_success("kettle", scene, scene) and not KITCHEN.is_success("microwave", scene, scene)
    with pytest.raises(SceneStateError, match="lacks.*'kettle_qz'"):
        scene_from_arrays(list(OBJECT_JOINTS[:-1]), np.zeros(len(OBJECT_JOINTS) - 1), flags)
    with pytest.raises(SceneStateError, match="lacks.*'hinge_cabinet'"):
        scene_from_arrays(list(OBJECT_JOINTS), np.zeros(len(OBJECT_JOINTS)),
                          {k: v for k, v in flags.items() if k != "hinge_cabinet"})


@pytest.mark.parametrize("skill", ["light_switch", "kettle"])
def test_an_expert_completes_its_subtask_and_nothing_else(world: KitchenWorld, skill: str) -> None:
    ep = expert_episode(world, skill, seed=7)
    assert ep.success and ep.steps < KITCHEN.step_limit
    assert ep.side_effects == []


def test_the_entry_point_is_the_hands_initial_pose_and_holds_every_demonstrated_start(world: KitchenWorld) -> None:
    world.reset(0, arm_range_rad=0.0)
    np.testing.assert_allclose(world.ee_pose()[0], KITCHEN.entry.position, atol=1e-3)
    for seed in range(12):  # the demonstrations' seeds start inside the basin: no entry move for them
        world.reset(seed)
        offset = np.abs(world.ee_pose()[0] - np.asarray(KITCHEN.entry.position))
        assert np.all(offset <= np.asarray(KITCHEN.entry.basin_half_extent_m))


def test_the_world_renders_headless(world: KitchenWorld) -> None:
    world.reset(0)
    img = world.image()
    assert img.shape == (48, 64, 3) and img.dtype == np.uint8 and img.std() > 5


def test_the_gripper_camera_rides_the_hand_and_looks_along_it(world: KitchenWorld) -> None:
    import mujoco

    world.reset(5)
    site = world.data.site_xpos[world._ee].copy()
    approach = world.data.site_xmat[world._ee].reshape(3, 3)[:, 2]
    pos, quat = world.gripper_camera_pose_world()
    mat = np.empty(9)
    mujoco.mju_quat2Mat(mat, np.array([quat[3], *quat[:3]]))  # wxyz
    optical_z = mat.reshape(3, 3)[:, 2]
    assert np.linalg.norm(pos - site) < 0.15 and optical_z @ approach > 0.95
    image = world.gripper_image()
    assert image.shape == (64, 64, 3) and image.dtype == np.uint8 and image.std() > 5
    target = world.ee_pose()[0] + np.array([0.0, 0.0, 0.08])
    for _ in range(10):
        world.step(target, world.ee_pose()[1], 0.08)
    moved, _ = world.gripper_camera_pose_world()
    assert np.linalg.norm(moved - pos) > 0.04
