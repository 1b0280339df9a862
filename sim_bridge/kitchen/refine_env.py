"""SAC-N-GMM's refinement environment in the kitchen: each action refines the active skill's GMM.

The tabletop's (``sim_bridge.tabletop.refine_env``) on Franka Kitchen: one episode is one skill
from a Stochastic Skill Pretraining start (a random skill unless fixed; the seed's randomised arm
start, ``KitchenWorld.reset``), or, with ``task``, a whole task from the seed's start (task
fine-tuning). One step is one macro-step: the action becomes a bounded delta on the skill's
*original* parameters (the core's routine, ``skillgraph.sacngmm.macro_step``) and the refined skill
runs ``macro_step`` control steps as the executor runs it (``sim_bridge.kitchen.skill_driver``),
judged by the core's task machine on the env's own completion flags.

The kitchen's skills have different K (8, 10, 12 components), so the action has the largest
skill's size and a smaller skill reads its first entries (``macro_step.action_dim``).

Observation (Dict): ``ee_pose`` (7), ``gripper_image`` (64 x 64 x 3, the hand's camera,
``KitchenWorld.gripper_image``, rendered at decisions only), ``skill`` (one-hot over the kitchen's
seven) and ``skill_params`` (the skill's initial GMM parameters, padded). Reward ``success_reward``
(10) per skill that succeeds; ``terminated`` when the (last) skill succeeds, ``truncated`` when one
runs out of its ``max_skill_steps`` (280).

Chained starts (``chain_prob``): in that fraction of episodes another skill, chosen by the seed,
runs first unrefined from the seed's start, and the episode's skill starts where it left the arm
and the kitchen -- where every skill of a task but the first starts. When that skill fails, or does
the episode's subtask on the way, the episode starts plainly from the seed's start instead.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sim_bridge.kitchen.rollout import run_task
from sim_bridge.kitchen.scene import KITCHEN, SKILL_STEP_LIMIT
from sim_bridge.kitchen.skill_driver import SkillDriver, scene_of
from sim_bridge.kitchen.world import GRIPPER_SIZE, KitchenWorld
from skillgraph.sacngmm.agent import PARAMS_BOUND, conditioning_vectors, observation
from skillgraph.sacngmm.macro_step import MACRO_STEP, MacroStepRefiner, check_env_options, checked_action
from skillgraph.seeding import check_seed, make_rng
from skillgraph.skill_ids import KITCHEN_SKILLS
from skillgraph.skills.skill import Skill
from skillgraph.task_machine import TaskMachine

__all__ = ["SUCCESS_REWARD", "KitchenRefineEnv"]

SUCCESS_REWARD = 10.0  # as the tabletop's (official sac_n_gmm)
SKILL_IDS = KITCHEN_SKILLS.ids


class KitchenRefineEnv(gym.Env):
    """Macro-step environment over the kitchen for refining GMM skills (see module docstring)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 1}

    def __init__(self, skills: Mapping[str, Skill], skill: str | None = None, macro_step: int = MACRO_STEP,
                 max_skill_steps: int = SKILL_STEP_LIMIT, success_reward: float = SUCCESS_REWARD,
                 chain_prob: float = 0.0, task: str | None = None, field_mask: np.ndarray | None = None,
                 render_mode: str | None = None) -> None:
        super().__init__()
        check_env_options("KitchenRefineEnv", skills, SKILL_IDS, skill=skill, task=task, chain_prob=chain_prob,
                          macro_step=macro_step, max_skill_steps=max_skill_steps, success_reward=success_reward)
        self.task = None if task is None else KITCHEN_SKILLS.parse_task(task)
        self.skills = {sid: skills[sid] for sid in SKILL_IDS}
        self.refiner = MacroStepRefiner(macro_step=macro_step, mask=field_mask, skills=self.skills)
        self.fixed_skill = None if skill is None else KITCHEN_SKILLS.info(skill).skill_id
        self.max_skill_steps, self.success_reward = int(max_skill_steps), float(success_reward)
        self.chain_prob, self.render_mode = float(chain_prob), render_mode
        self.world = KitchenWorld()
        self._cond = conditioning_vectors(self.skills)
        n_par = next(iter(self._cond.values())).size
        assert self.refiner.action_dim is not None  # the skills are given
        self.action_space: spaces.Box = spaces.Box(-1.0, 1.0, (self.refiner.action_dim,), np.float32)
        self.observation_space = spaces.Dict({
            "ee_pose": spaces.Box(-2.0, 2.0, (7,), np.float32),
            "gripper_image": spaces.Box(0, 255, (GRIPPER_SIZE[1], GRIPPER_SIZE[0], 3), np.uint8),
            "skill": spaces.Box(0.0, 1.0, (len(SKILL_IDS),), np.float32),
            "skill_params": spaces.Box(-PARAMS_BOUND, PARAMS_BOUND, (n_par,), np.float32),
        })
        self.skill: str | None = None
        self._task: TaskMachine | None = None
        self._driver: SkillDriver | None = None
        self._steps = 0

    @property
    def macro_step(self) -> int:
        return self.refiner.macro_step

    def _obs(self) -> dict[str, np.ndarray]:
        assert self.skill is not None  # after a reset
        return observation(self.skill, *self.world.ee_pose(), self.world.gripper_image(), self._cond)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        options = options or {}
        episode_seed = check_seed(options["episode_seed"], "options['episode_seed']") if "episode_seed" in options \
            else int(self.np_random.integers(0, 2**63 - 1))
        prev, prefix_steps = None, 0
        if self.task is not None:
            self.skill = self.task[0]
            self.world.reset(episode_seed)
        else:
            self.skill = self._episode_skill(options, episode_seed)
            if self.chain_prob > 0:
                prev, prefix_steps = self._chained_start(episode_seed)
            if prev is None:
                self.world.reset(episode_seed)  # the same start as the N-GMM evaluation's for this seed
        self._task = TaskMachine(self.task or [self.skill], KITCHEN.is_success, self.max_skill_steps)
        self._task.feed(0, scene_of(self.world))
        self._driver = SkillDriver(self.world)
        self._driver.start(self.skills[self.skill])
        self._steps = 0
        return self._obs(), {"skill": self.skill, "episode_seed": episode_seed, "steps": 0,
                             "prev_skill": prev or "", "prefix_steps": prefix_steps}

    def _episode_skill(self, options: Mapping[str, Any], episode_seed: int) -> str:
        if "skill" in options:
            return KITCHEN_SKILLS.info(options["skill"]).skill_id
        if self.fixed_skill is not None:
            return self.fixed_skill
        return SKILL_IDS[int(make_rng(episode_seed).integers(len(SKILL_IDS)))]

    def _chained_start(self, episode_seed: int) -> tuple[str | None, int]:
        """Maybe start where another skill, run unrefined, left off (module docstring)."""
        rng = np.random.default_rng([episode_seed, 1])  # its own stream: the plain start keeps the seed's
        if rng.random() >= self.chain_prob:
            return None, 0
        prev = str(rng.choice([s for s in SKILL_IDS if s != self.skill]))
        run = run_task(self.world, self.skills, [prev], episode_seed, self.max_skill_steps)  # resets to the seed
        steps = run.results[0].steps
        if run.completed != 1 or self.skill in scene_of(self.world).completed:
            return None, steps
        return prev, steps

    def step(self, action):
        if self._task is None or self._driver is None:
            raise RuntimeError("call reset() before step()")
        if self._task.done:
            raise RuntimeError("the episode is over (terminated or truncated): call reset() before step()")
        a = checked_action(action, self.action_space.shape)
        assert self.skill is not None
        refined = self.refiner.apply(self.skill, self.refiner.delta_from_action(self.skill, a))
        ended = None
        for _ in range(self.macro_step):
            self._driver.step(refined)
            self._steps += 1
            ended = self._task.feed(self._steps, scene_of(self.world)).ended
            if ended is not None:
                break
        reward = self.success_reward if ended is not None and ended.success else 0.0
        truncated = ended is not None and not ended.success
        terminated = self._task.done and not truncated
        info: dict[str, Any] = {"skill": self.skill, "success": terminated, "steps": self._steps,
                                "completed": self._task.completed}
        if not self._task.done and self._task.active != self.skill:
            self.skill = self._task.active  # a task hands over to its next skill
            self._driver.start(self.skills[self.skill])
        return self._obs(), reward, terminated, truncated, info

    def render(self):
        return self.world.static_image() if self.render_mode == "rgb_array" else None

    def close(self) -> None:
        self.world.close()
