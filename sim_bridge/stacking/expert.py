"""A scripted expert for ``StackEnv``: discrete actions from the state observation alone.

It goes above the green cube, opens, descends, closes, lifts, carries the cube over the
red one, lowers it, opens and retreats upward. Stateless (each action is a function of the
current observation), so it also recovers from a missed grasp. It proves the task can be
solved with the env's eight actions and shows how short a good episode is:

    python -m sim_bridge.stacking.expert --episodes 50     # success rate, actions per success
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import cast

import numpy as np

from skillgraph.wire.intentions import ACTIONS, INTENTIONS

FORWARD, BACKWARD, LEFT, RIGHT, UP, DOWN, OPEN, CLOSE = range(len(ACTIONS))

# Slices of the flat state observation (see stack_env.STATE_LAYOUT).
_GRASP = slice(9, 12)
_WIDTH = 12
_GREEN = slice(13, 16)
_RED = slice(20, 23)


class StackExpert:
    """Picks the next action of the stacking task from a state observation."""

    def __init__(self, step_m: float = 0.03, box_size_m: float = 0.05, open_width_m: float = 0.075,
                 carry_clearance_m: float = 0.02) -> None:
        self.step_m = float(step_m)
        self.box_size_m = float(box_size_m)
        self.open_width_m = float(open_width_m)
        self.carry_clearance_m = float(carry_clearance_m)  # green bottom above red top while carrying

    def _toward(self, delta_xy: np.ndarray) -> int | None:
        """One horizontal move toward ``delta_xy`` (larger axis first), None once within half a cell."""
        half = self.step_m / 2.0
        ax = int(np.argmax(np.abs(delta_xy)))
        if abs(delta_xy[ax]) <= half:
            return None
        if ax == 0:
            return FORWARD if delta_xy[0] > 0 else BACKWARD
        return LEFT if delta_xy[1] > 0 else RIGHT

    def act(self, obs: np.ndarray) -> int:
        obs = np.asarray(obs, dtype=float)
        grasp, width, green, red = obs[_GRASP], float(obs[_WIDTH]), obs[_GREEN], obs[_RED]
        half_box = self.box_size_m / 2.0
        to_green = green - grasp
        held = 0.6 * self.box_size_m < width < self.box_size_m + 0.012 and np.linalg.norm(to_green) < half_box
        on_red = np.linalg.norm(green[:2] - red[:2]) < half_box and green[2] > red[2] + half_box

        if on_red and not held:  # placed (or let go on top): open fully, then retreat upward
            return OPEN if width < self.open_width_m else UP
        if held:
            green_bottom, red_top = green[2] - half_box, red[2] + half_box
            move = self._toward(red[:2] - green[:2])
            if move is not None:
                if green_bottom < red_top + self.carry_clearance_m:
                    return UP  # clear the red cube before carrying over it
                return move
            # Over the red cube: lower while that keeps the green bottom above the red top.
            if green_bottom - self.step_m > red_top - 0.002:
                return DOWN
            return OPEN
        # Not holding the green cube.
        if width < self.open_width_m:
            return OPEN
        move = self._toward(to_green[:2])
        if move is not None:
            fingertips = grasp[2] - 0.013
            if fingertips < 2 * half_box + 0.01:
                return UP  # misaligned and low: rise before moving sideways over the cubes
            return move
        if to_green[2] < -self.step_m / 2.0:
            return DOWN
        return CLOSE


class EpsilonSoftExpert:
    """The expert as a behaviour policy with a known probability of every action.

    With probability 1 - ``epsilon`` it takes the expert's action, otherwise one of the
    ``n_actions`` uniformly (the expert's included), so

        b(a|s) = (1 - epsilon) [a = expert(s)] + epsilon / n_actions

    -- never 0, which is what Retrace's c = lambda min(1, pi/b) needs to learn from its
    episodes off-policy. ``act`` returns the action and that b.
    """

    def __init__(self, expert: StackExpert, epsilon: float, n_actions: int = len(ACTIONS)) -> None:
        if not 0.0 <= float(epsilon) <= 1.0:
            raise ValueError(f"epsilon must be in [0, 1], got {epsilon}")
        if n_actions < 2:
            raise ValueError(f"n_actions must be >= 2, got {n_actions}")
        self.expert = expert
        self.epsilon = float(epsilon)
        self.n_actions = int(n_actions)

    def probs(self, obs: np.ndarray) -> np.ndarray:
        """b(.|s) over the actions."""
        p = np.full(self.n_actions, self.epsilon / self.n_actions)
        p[self.expert.act(obs)] += 1.0 - self.epsilon
        return p

    def act(self, obs: np.ndarray, rng: np.random.Generator) -> tuple[int, float]:
        """(action, b(action|obs))."""
        best = self.expert.act(obs)
        action = best if rng.random() >= self.epsilon else int(rng.integers(self.n_actions))
        b = self.epsilon / self.n_actions + (1.0 - self.epsilon if action == best else 0.0)
        return action, b


def expert_trajectories(env, policy: EpsilonSoftExpert, episodes: int, first_seed: int,
                        rng: np.random.Generator) -> list:
    """``episodes`` full-horizon episodes of ``policy`` on ``env`` (resets seeded ``first_seed`` ...),
    as :class:`skillgraph.sacq.bag.Trajectory` -- what a recorded expert bag gives, without the graph
    (for tests and in-process studies). Every step is labelled with the main intention."""
    from skillgraph.sacq.bag import Trajectory
    from skillgraph.wire.intentions import MAIN_INTENTION

    main = INTENTIONS.index(MAIN_INTENTION)
    out = []
    for ep in range(episodes):
        obs, _ = env.reset(seed=first_seed + ep)
        rows: dict[str, list] = {k: [] for k in ("obs", "actions", "b", "rewards", "terminated", "truncated")}
        rows["obs"].append(obs)
        done = False
        while not done:
            action, b = policy.act(obs, rng)
            obs, _, terminated, truncated, info = env.step(action)
            for k, v in (("obs", obs), ("actions", action), ("b", b), ("rewards", info["rewards"]),
                         ("terminated", terminated), ("truncated", truncated)):
                rows[k].append(v)
            done = bool(terminated or truncated)
        n = len(rows["actions"])
        out.append(Trajectory(ep, np.asarray(rows["obs"], np.float32), np.asarray(rows["actions"], np.int64),
                              np.asarray(rows["b"], np.float64), np.full(n, main, np.int64),
                              np.asarray(rows["rewards"], np.float32), np.asarray(rows["terminated"], bool),
                              np.asarray(rows["truncated"], bool)))
    return out


def run_episodes(episodes: int = 50, first_seed: int = 0, max_steps: int = 120) -> dict:
    """Success rate and episode lengths of the expert over seeds ``first_seed ...``."""
    from sim_bridge.stacking.env import StackEnv

    env = StackEnv(max_steps=max_steps)
    expert = StackExpert(step_m=env.step_m, box_size_m=env.reward_config.box_size_m)
    lengths: list[int] = []
    first_fire: dict[str, list[int]] = {name: [] for name in INTENTIONS}
    successes = 0
    t0 = time.perf_counter()
    steps = 0
    try:
        for ep in range(episodes):
            obs, _ = env.reset(seed=first_seed + ep)
            fired: dict[str, int] = {}
            for t in range(1, max_steps + 1):
                # obs_mode "state" (the default): obs is the flat vector the expert reads
                obs, reward, _, truncated, info = env.step(expert.act(cast(np.ndarray, obs)))
                steps += 1
                for name, r in zip(INTENTIONS, info["rewards"], strict=True):
                    if r > 0 and name not in fired:
                        fired[name] = t
                if info["success"]:
                    successes += 1
                    lengths.append(t)
                    break
                if truncated:
                    break
            for name, t in fired.items():
                first_fire[name].append(t)
    finally:
        env.close()
    return {
        "episodes": episodes, "first_seed": first_seed, "successes": successes,
        "success_rate": successes / episodes,
        "mean_actions_per_success": float(np.mean(lengths)) if lengths else None,
        "max_actions_per_success": int(max(lengths)) if lengths else None,
        "mean_first_fire_step": {k: (float(np.mean(v)) if v else None) for k, v in first_fire.items()},
        "env_steps_per_s": steps / (time.perf_counter() - t0),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--episodes", type=int, default=50)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--max-steps", type=int, default=120)
    args = ap.parse_args(argv)
    print(json.dumps(run_episodes(args.episodes, args.first_seed, args.max_steps), indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
