"""Run the scripted expert in the tabletop world and collect its frames.

One loop (:func:`run_expert_from_current`) runs the expert from wherever the world is;
the three kinds of start the demonstrations use only differ in how the world got there:

* ``ssp``: :func:`expert_episode` -- a seeded reset into the SSP box (``reset_to_start``),
  the scene in the skill's precondition;
* ``wide``: the same reset from :data:`WIDE_REGION`, the EE anywhere above the desk;
* ``transitions``: :func:`transition_episode` -- the start of transition (X, Y) built by
  ``transitions.transition_start`` with the *expert* X as the prefix (:func:`expert_prefix`),
  so a demonstration of Y does not depend on the GMM skills that are fitted from it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sim_bridge.tabletop.experts import ClearStartRegion, ScriptedExpert
from sim_bridge.tabletop.skill_rollout import SkillRun
from sim_bridge.tabletop.skills import SSP_REGION, StartRegion, is_success, sample_precondition
from sim_bridge.tabletop.transitions import PrefixRunner, TransitionStart, transition_start
from sim_bridge.tabletop.world import SceneState, TabletopWorld
from skillgraph.seeding import check_seed, make_rng
from skillgraph.skill_ids import canonical_skill_id

MAX_EXPERT_STEPS = 240  # 8 s at 30 Hz; the experts need ~60-120

# Wide starts: anywhere above the desk the hand can be put without touching the scene
# (README, "Demonstrations"). x from 0.26 m (closer, the down-pointing hand folds into the
# robot's own links) to 0.58 m (beyond, the lightbulb at x 0.66 m and the slider rail); y
# +-0.42 m covers the cabinet and the door's whole travel; z from 0.10 m (the fingertips
# 0.09 m above the table) to 0.40 m. Starts whose hand would be within the clearance of any
# articulation, in any of its positions, are redrawn (``ClearStartRegion``).
WIDE_REGION = ClearStartRegion(center_m=(0.42, 0.0, 0.25), half_extent_m=(0.16, 0.42, 0.15),
                               max_tilt_rad=0.10, max_yaw_rad=0.25)

# Streams of a transition seed (``np.random.default_rng([seed, stream])``): 0 is the SSP start
# (``reset_for``), 1 refine_env's chained-start choice, 2 the expert for Y (as in
# ``transition_trials.run_expert``); the expert prefix X draws its noise from stream 3.
EXPERT_RNG_STREAM = 2
PREFIX_EXPERT_RNG_STREAM = 3


@dataclass(frozen=True)
class Frame:
    """Everything a demonstration bag holds for one control step (state *before* the command)."""

    t_ns: int  # simulated time since the skill started (ns)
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

    def as_skill_run(self) -> SkillRun:
        """The same run as a ``skill_rollout.SkillRun`` (what a transition's prefix returns)."""
        return SkillRun(self.skill, self.success, self.steps, self.start_scene, self.final_scene)


@dataclass(frozen=True)
class ExpertStart:
    """A seeded reset: the rng left for the expert's noise and the commanded start pose."""

    rng: np.random.Generator
    position: np.ndarray  # m, base frame
    quat_xyzw: np.ndarray


def reset_to_start(world: TabletopWorld, skill: str, seed: int, region: StartRegion = SSP_REGION) -> ExpertStart:
    """Reset to the seeded start of ``skill``: the EE pose from ``region``, the scene in the
    skill's precondition. The seed fixes, in this order, the EE start, the scene and (through
    the returned rng) the expert's noise."""
    rng = make_rng(seed)
    start_pos, start_quat = region.sample(rng)
    scene = sample_precondition(canonical_skill_id(skill), rng)
    world.reset(start_pos, start_quat, scene=scene)
    return ExpertStart(rng, start_pos, start_quat)


def run_expert_from_current(world: TabletopWorld, skill: str, rng: np.random.Generator, seed: int,
                            start_pose: tuple[np.ndarray, np.ndarray] | None = None,
                            max_steps: int = MAX_EXPERT_STEPS, with_images: bool = False,
                            keep_frames: bool = True) -> EpisodeResult:
    """Let the expert solve ``skill`` from the world's current state (EE pose and scene).

    The expert plans from the current scene and starts commanding from ``start_pose``
    (position m, quaternion (x, y, z, w)): the pose the world was reset to, or by default
    the EE pose now. The run ends at the first control step whose resulting scene satisfies
    the skill's success detector, or at ``max_steps``. Frame stamps count from this run's start.
    """
    sid = canonical_skill_id(skill)
    start_scene = world.scene_state()
    start_pos, start_quat = start_pose if start_pose is not None else world.ee_pose()
    expert = ScriptedExpert(sid, start_scene, rng, start_pos, start_quat, world.layout)
    t0_ns = world.sim_time_ns
    frames: list[Frame] = []
    success = False
    steps = 0
    now = start_scene
    while steps < max_steps:
        ee_pos, ee_quat = world.ee_pose()
        target_pos, target_quat, grip = expert.act(ee_pos)
        if keep_frames:
            q, dq, tau = world.joint_state()
            frames.append(Frame(world.sim_time_ns - t0_ns, ee_pos, ee_quat, q, dq, tau, now, grip,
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
        frames.append(Frame(world.sim_time_ns - t0_ns, ee_pos, ee_quat, q, dq, tau, now,
                            last.gripper_command_m if last else 0.0,
                            last.pose_target if last else np.concatenate([ee_pos, ee_quat]),
                            world.gripper_image() if with_images else None))
    return EpisodeResult(sid, int(seed), success, steps, start_scene, now, frames)


def expert_episode(world: TabletopWorld, skill: str, seed: int, region: StartRegion = SSP_REGION,
                   max_steps: int = MAX_EXPERT_STEPS, with_images: bool = False,
                   keep_frames: bool = True) -> EpisodeResult:
    """Reset to a seeded start in ``region`` (``reset_to_start``) and let the expert solve it
    (``run_expert_from_current``): the same seed gives the same trajectory."""
    start = reset_to_start(world, skill, seed, region)
    return run_expert_from_current(world, skill, start.rng, seed, (start.position, start.quat_xyzw),
                                   max_steps, with_images, keep_frames)


def expert_prefix(seed: int) -> PrefixRunner:
    """A prefix runner for ``transitions.transition_start``: the expert for X from the world's
    current state, its noise from stream ``PREFIX_EXPERT_RNG_STREAM`` of ``seed``."""
    seed = check_seed(seed)

    def run(world: TabletopWorld, sid: str, max_steps: int) -> SkillRun:
        rng = np.random.default_rng([seed, PREFIX_EXPERT_RNG_STREAM])
        return run_expert_from_current(world, sid, rng, seed, max_steps=max_steps, keep_frames=False).as_skill_run()

    return run


@dataclass
class TransitionEpisode:
    """A demonstration of Y from where the expert X left the world; ``result`` is None when
    the start is infeasible (``start.why_infeasible`` says why) and Y was not run."""

    start: TransitionStart
    result: EpisodeResult | None


def transition_episode(world: TabletopWorld, prev: str, skill: str, seed: int,
                       region: StartRegion = SSP_REGION, max_steps: int = MAX_EXPERT_STEPS,
                       with_images: bool = False, keep_frames: bool = True) -> TransitionEpisode:
    """The expert X from the seeded SSP start of (X, Y), then, if the start is feasible, the
    expert Y from where X stopped (noise from stream ``EXPERT_RNG_STREAM`` of ``seed``)."""
    start = transition_start(world, prev, skill, seed, expert_prefix(seed), region, max_steps)
    if not start.feasible:
        return TransitionEpisode(start, None)
    rng = np.random.default_rng([int(seed), EXPERT_RNG_STREAM])
    return TransitionEpisode(start, run_expert_from_current(world, start.skill, rng, seed, max_steps=max_steps,
                                                            with_images=with_images, keep_frames=keep_frames))
