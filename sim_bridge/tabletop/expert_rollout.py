"""Run one expert episode in the tabletop world and collect its frames."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sim_bridge.tabletop.experts import ScriptedExpert
from sim_bridge.tabletop.skills import SSP_REGION, StartRegion, is_success, sample_precondition
from sim_bridge.tabletop.world import SceneState, TabletopWorld
from skillgraph.seeding import make_rng
from skillgraph.skill_ids import canonical_skill_id

MAX_EXPERT_STEPS = 240  # 8 s at 30 Hz; the experts need ~60-120


@dataclass(frozen=True)
class Frame:
    """Everything a demonstration bag holds for one control step (state *before* the command)."""

    t_ns: int
    ee_position: np.ndarray
    ee_quat_xyzw: np.ndarray
    joint_position: np.ndarray
    joint_velocity: np.ndarray
    joint_effort: np.ndarray
    scene: SceneState
    gripper_command_m: float
    pose_target: np.ndarray  # (7,) position + quaternion the expert commanded at this step
    image: np.ndarray | None = None


@dataclass
class EpisodeResult:
    skill: str
    seed: int
    success: bool
    steps: int
    start_scene: SceneState
    final_scene: SceneState
    frames: list[Frame] = field(default_factory=list)


def expert_episode(world: TabletopWorld, skill: str, seed: int, region: StartRegion = SSP_REGION,
                   max_steps: int = MAX_EXPERT_STEPS, with_images: bool = False,
                   keep_frames: bool = True) -> EpisodeResult:
    """Reset to a seeded SSP start in the skill's precondition and let the expert solve it.

    The seed fixes, in this order, the EE start, the scene and the expert's noise, so
    the same seed gives the same trajectory. The episode ends at the first control step
    whose resulting scene satisfies the skill's success detector, or at ``max_steps``.
    """
    sid = canonical_skill_id(skill)
    rng = make_rng(seed)
    start_pos, start_quat = region.sample(rng)
    scene = sample_precondition(sid, rng)
    world.reset(start_pos, start_quat, scene=scene)
    start_scene = world.scene_state()
    expert = ScriptedExpert(sid, start_scene, rng, start_pos, start_quat, world.layout)
    frames: list[Frame] = []
    success = False
    steps = 0
    now = start_scene
    while steps < max_steps:
        ee_pos, ee_quat = world.ee_pose()
        target_pos, target_quat, grip = expert.act(ee_pos)
        if keep_frames:
            q, dq, tau = world.joint_state()
            frames.append(Frame(world.sim_time_ns, ee_pos, ee_quat, q, dq, tau, now, grip,
                                np.concatenate([target_pos, target_quat]),
                                world.gripper_image() if with_images else None))
        world.step(target_pos, target_quat, grip)
        steps += 1
        now = world.scene_state()
        if is_success(sid, start_scene, now):
            success = True
            break
    if keep_frames:  # the state the last command led to: where the skill ended
        ee_pos, ee_quat = world.ee_pose()
        q, dq, tau = world.joint_state()
        last = frames[-1] if frames else None
        frames.append(Frame(world.sim_time_ns, ee_pos, ee_quat, q, dq, tau, now,
                            last.gripper_command_m if last else 0.0,
                            last.pose_target if last else np.concatenate([ee_pos, ee_quat]),
                            world.gripper_image() if with_images else None))
    return EpisodeResult(sid, seed, success, steps, start_scene, now, frames)
