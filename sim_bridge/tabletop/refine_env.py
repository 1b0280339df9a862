"""The SAC-N-GMM refinement environment: each action refines the active skill's GMM.

One episode = one skill from a Stochastic Skill Pretraining start (random skill unless
fixed, random EE start, scene in the skill's precondition). One step = one macro-step:
the action (in [-1, 1]^(K*10)) becomes a bounded parameter delta
(``RefinementSpace.from_action``) applied to the skill's *original* parameters, and the
refined skill runs ``macro_step`` control steps of GMR execution (fewer if it succeeds).
The decision is the core's macro-step routine (``skillgraph.sacngmm.macro_step``: action ->
masked delta -> apply) and the episode a one-skill task of the core's task machine
(``skillgraph.task_machine``): the rules the node graph and the in-process evaluation
run by. A step after the episode ended raises: call ``reset`` first.

Observation (Dict): ``ee_pose`` (7: position, quaternion xyzw), ``gripper_image``
(64x64x3 uint8, rendered only here, at decision points), ``skill`` (one-hot over the 7
skills) and ``skill_params`` (the skill's initial GMM parameters, flattened and padded:
what the official code conditions on). Reward ``success_reward`` (10) on success.
``terminated`` on success, ``truncated`` at ``max_skill_steps`` control steps (160) —
kept apart, so a learner bootstraps through truncation. A skill that starts outside its
basin makes its entry move first (``entry``, ``skillgraph.skills.entry``), within those steps,
as on the graph; the decisions go on every ``macro_step`` steps through it.

Chained starts (``chain_prob`` > 0, not in the paper): in that fraction of episodes the
start is where a task would put it — the SSP start of a random *other* skill, that skill
run to its end unrefined, then the episode's skill from the pose and scene it left. In a
task every skill but the first starts like that, far outside the SSP box (the drawer
handle after A is ~0.2 m from it), and a refiner trained only on SSP starts meets those
poses first at evaluation. A prefix skill that fails, or leaves the scene outside the
episode skill's precondition, falls back to the plain SSP start of the same seed. Which
episodes chain, and with what, follows from the episode seed alone.

Task episodes (``task="BDCA"``: task-specific fine-tuning, paper section 5.2): one episode
is the whole task from its seeded start (``skill_rollout.reset_for`` with the task's
skills, so the same start as ``skillgraph-eval``'s task trials for a seed). Each skill that
succeeds gives ``success_reward`` and hands over to the next one at the next decision (a
decision never spans two skills: its delta belongs to one skill's parameters); the
episode terminates when the last skill succeeds and is truncated at the first skill that
runs out of steps, as a task trial ends there. ``info["completed"]`` counts the skills
done in order; ``info["success"]`` is the whole task.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sim_bridge.robot.cameras import GRIPPER_CAMERA
from sim_bridge.tabletop.gym_env import choose_episode
from sim_bridge.tabletop.scene_state import SceneState
from sim_bridge.tabletop.skill_rollout import GRIPPER_CLOSED_M, SKILL_STEP_LIMIT, reset_for
from sim_bridge.tabletop.skills import ENTRY, SSP_REGION, StartRegion, is_success
from sim_bridge.tabletop.transitions import raw_prefix, transition_start
from sim_bridge.tabletop.world import TabletopWorld
from skillgraph.sacngmm.agent import PARAMS_BOUND, conditioning_vectors, observation
from skillgraph.sacngmm.macro_step import MACRO_STEP, MacroStepRefiner, check_env_options, checked_action
from skillgraph.skill_ids import SKILL_IDS, canonical_skill_id, parse_task
from skillgraph.skills.entry import SkillMotion, check_entry_mode
from skillgraph.skills.refinement import N_FIELDS
from skillgraph.skills.skill import Skill
from skillgraph.task_machine import TaskMachine

SUCCESS_REWARD = 10.0  # official sac_n_gmm


class RefineEnv(gym.Env):
    """Macro-step environment over the tabletop for refining GMM skills (see module docstring)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 2}

    def __init__(self, skills: Mapping[str, Skill], skill: str | None = None, macro_step: int = MACRO_STEP,
                 max_skill_steps: int = SKILL_STEP_LIMIT, success_reward: float = SUCCESS_REWARD,
                 region: StartRegion = SSP_REGION, render_mode: str | None = None,
                 field_mask: np.ndarray | None = None, chain_prob: float = 0.0, task: str | None = None,
                 entry: str = "auto") -> None:
        super().__init__()
        check_env_options("RefineEnv", skills, SKILL_IDS, skill=skill, task=task, chain_prob=chain_prob,
                          macro_step=macro_step, max_skill_steps=max_skill_steps, success_reward=success_reward)
        self.task = None if task is None else parse_task(task)
        self.skills = dict(skills)
        self._prefix = raw_prefix(self.skills)  # chained starts: the other skill, unrefined
        # Ablations: field_mask, a 0/1 mask over the delta's fields (e.g. refinement.rotation_free_mask).
        # The graph's and the evaluation's routine: one decision = from_action * mask, then apply.
        self.refiner = MacroStepRefiner(macro_step=macro_step, mask=field_mask, skills=self.skills)
        sizes = {sp.size for sp in self.refiner.spaces.values()}
        if len(sizes) != 1:
            raise ValueError(f"one action space for all skills needs equal K; delta sizes {sorted(sizes)}")
        self.fixed_skill = None if skill is None else canonical_skill_id(skill)
        self.max_skill_steps = int(max_skill_steps)
        self.success_reward = float(success_reward)
        self.region = region
        self.render_mode = render_mode
        self.chain_prob = float(chain_prob)
        self.entry = check_entry_mode(entry)
        self.world = TabletopWorld()
        n_act = sizes.pop()
        self._cond = conditioning_vectors(self.skills)
        n_par = next(iter(self._cond.values())).size
        self.action_space: spaces.Box = spaces.Box(-1.0, 1.0, (n_act,), np.float32)
        self.observation_space = spaces.Dict({
            "ee_pose": spaces.Box(-2.0, 2.0, (7,), np.float32),
            "gripper_image": spaces.Box(0, 255, (GRIPPER_CAMERA.height, GRIPPER_CAMERA.width, 3), np.uint8),
            "skill": spaces.Box(0.0, 1.0, (len(SKILL_IDS),), np.float32),
            "skill_params": spaces.Box(-PARAMS_BOUND, PARAMS_BOUND, (n_par,), np.float32),
        })
        self.skill: str | None = None
        self._start_scene: SceneState | None = None
        self._task: TaskMachine | None = None  # the episode: a one-skill task
        self._motion: SkillMotion | None = None  # the active skill's entry move, then GMR
        self._steps = 0

    @property
    def macro_step(self) -> int:
        return self.refiner.macro_step

    @property
    def field_mask(self) -> np.ndarray | None:
        return self.refiner.mask

    @property
    def n_components(self) -> int:
        return self.action_space.shape[0] // N_FIELDS

    def _obs(self) -> dict[str, np.ndarray]:
        pos, quat = self.world.ee_pose()
        assert self.skill is not None  # after a reset
        return observation(self.skill, pos, quat, self.world.gripper_image(), self._cond)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if self.task is not None:
            _, episode_seed = choose_episode(options, self.np_random, self.task[0])
            self.skill, prev, prefix_steps = self.task[0], None, 0
            self._start_scene = reset_for(self.world, self.task, episode_seed, self.region)
        else:
            self.skill, episode_seed = choose_episode(options, self.np_random, self.fixed_skill)
            prev, prefix_steps = self._chained_start(episode_seed) if self.chain_prob > 0 else (None, 0)
            if prev is None:
                # Same start as the N-GMM evaluation for the same seed: the refiner's gain is comparable.
                self._start_scene = reset_for(self.world, [self.skill], episode_seed, self.region)
        self._task = TaskMachine(self.task or [self.skill], is_success, self.max_skill_steps)
        self._task.feed(0, self._start_scene)
        self._motion = SkillMotion(*self.world.ee_pose(), ENTRY, self.entry)
        self._steps = 0
        return self._obs(), {"skill": self.skill, "episode_seed": episode_seed, "steps": 0,
                             "prev_skill": prev or "", "prefix_steps": prefix_steps}

    def _chained_start(self, episode_seed: int) -> tuple[str | None, int]:
        """Maybe start where another skill ends (module docstring); (that skill or None, its steps)."""
        rng = np.random.default_rng([episode_seed, 1])  # its own stream: the SSP start keeps the seed's
        if rng.random() >= self.chain_prob:
            return None, 0
        prev = str(rng.choice([s for s in SKILL_IDS if s != self.skill]))
        assert self.skill is not None  # reset() chose it
        start = transition_start(self.world, prev, self.skill, episode_seed, self._prefix,
                                 self.region, self.max_skill_steps)
        if not start.feasible:
            return None, start.prefix.steps
        self._start_scene = start.scene
        return prev, start.prefix.steps


    def step(self, action):
        if self._task is None:
            raise RuntimeError("call reset() before step()")
        if self._task.done:
            raise RuntimeError("the episode is over (terminated or truncated): call reset() before step()")
        a = checked_action(action, self.action_space.shape)
        # Non-cumulative: from the original parameters every time.
        refined = self.refiner.apply(self.skill, self.refiner.delta_from_action(self.skill, a))
        ended = None  # the skill's end, if it comes within this macro-step
        assert self._motion is not None  # made at reset and at each handover
        for _ in range(self.macro_step):
            target_pos, target_quat = self._motion.step(self.world.ee_pose()[0], refined)
            self.world.step(target_pos, target_quat, GRIPPER_CLOSED_M)
            self._steps += 1
            ended = self._task.feed(self._steps, self.world.scene_state()).ended
            if ended is not None:
                break
        reward = self.success_reward if ended is not None and ended.success else 0.0
        truncated = ended is not None and not ended.success  # the step limit ran out
        terminated = self._task.done and not truncated  # the last skill succeeded
        info: dict[str, Any] = {"skill": self.skill, "success": terminated, "steps": self._steps,
                                "completed": self._task.completed}
        if not self._task.done and self._task.active != self.skill:
            self.skill = self._task.active  # a task hands over to its next skill, which may enter first
            self._motion = SkillMotion(*self.world.ee_pose(), ENTRY, self.entry)
        return self._obs(), reward, terminated, truncated, info

    def render(self):
        return self.world.static_image() if self.render_mode == "rgb_array" else None

    def close(self) -> None:
        self.world.close()
