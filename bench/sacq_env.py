"""Speed of the SAC-Q stacking env against the report it reproduces and our tabletop env.

    python bench/sacq_env.py                 # ~1 minute, writes bench/sacq_env.json

What is measured, for ``--seconds`` per round, ``--rounds`` rounds interleaved so machine
noise hits every variant alike, medians reported:

* ``skillgraph/Stack-v0`` actions/s with uniformly random actions, state observations
  (``obs_mode="state"``) and head-camera images (``obs_mode="image"``, two 64x64 renders
  per action); resets at the 120-action horizon are included;
* ``skillgraph/TabletopSkill-v0`` (``skill="A"``) env steps/s with random actions in the
  same run, as the yardstick of our other env;
* ``skillgraph/Assembly-v0`` (the gear scene, 300-action horizon) actions/s with random actions
  and with the scripted expert's (which keeps parts moving in the hand: the heavier case),
  state observations; goal >= 100 actions/s, and its ratio to the stacking env in the same round.

Before the rounds, the stack env's IK cache is filled for every workspace cell (a one-time
cost per process, reported as ``ik_cache_fill_s``), so the rounds measure steady state.

The report's SAC-Q on a Toyota HSR in Gazebo ran ``REPORT_ACTIONS_PER_S`` = 0.17 actions/s
(the report's number, not measured here); ratios are ours over that and over the tabletop
env, per round, then the median. Wall-clock rates; CPU-time rates beside them show how much
a busy machine slowed the wall clock.
"""

from __future__ import annotations

import itertools
import json
import os
import sys
import time

import benchlib  # bench/benchlib.py, first: it puts this checkout on sys.path
import gymnasium as gym

import sim_bridge.envs  # noqa: F401 - registers the env ids
from sim_bridge.assembly.env import AssemblyEnv
from sim_bridge.assembly.expert import AssemblyExpert
from sim_bridge.stacking.env import SUBSTEPS_PER_ACTION, StackEnv

REPORT_ACTIONS_PER_S = 0.17  # the report's SAC-Q on a Toyota HSR in Gazebo (its number)


def _rate(env: gym.Env, seconds: float, policy=None) -> dict[str, float]:
    """Steps per second (wall and CPU time) over at least ``seconds``, with random actions or
    ``policy(obs)``'s."""
    n, t0, c0 = 0, time.perf_counter(), time.process_time()
    obs = getattr(env, "_bench_obs", None)
    while True:
        action = env.action_space.sample() if policy is None or obs is None else policy(obs)
        obs, _, terminated, truncated, _ = env.step(action)
        n += 1
        if terminated or truncated:
            obs, _ = env.reset()
        env._bench_obs = obs
        dt = time.perf_counter() - t0
        if dt >= seconds:
            return {"wall": n / dt, "cpu": n / max(time.process_time() - c0, 1e-9)}


ASSEMBLY_GOAL_ACTIONS_PER_S = 100.0


def fill_ik_cache(env) -> tuple[int, float]:
    """Solve the IK of every workspace cell; returns (cells, seconds)."""
    t0 = time.perf_counter()
    ranges = [range(lo, hi + 1) for lo, hi in zip(env.cell_low, env.cell_high, strict=True)]
    cells = list(itertools.product(*ranges))
    for cell in cells:
        env.world.arm_solution(env.world.grid_position(cell))
    return len(cells), time.perf_counter() - t0


def main(argv: list[str] | None = None) -> int:
    ap = benchlib.parser(__doc__, __file__)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--seconds", type=float, default=4.0, help="seconds per measurement per round")
    args = ap.parse_args(argv)
    load_watch = benchlib.start()  # the machine's load before, during and after (bench/machine_load.py)

    load_at_start = os.getloadavg() if hasattr(os, "getloadavg") else None
    envs = {
        "stack_state": StackEnv(obs_mode="state"),
        "stack_image": StackEnv(obs_mode="image"),
        "tabletop_skill_A": gym.make("skillgraph/TabletopSkill-v0", skill="A"),
        "assembly_state": AssemblyEnv(obs_mode="state"),
        "assembly_expert": AssemblyEnv(obs_mode="state"),
    }
    policies = {"assembly_expert": AssemblyExpert().act}
    n_cells, fill_s = fill_ik_cache(envs["stack_state"])
    n_cells_asm, fill_s_asm = fill_ik_cache(envs["assembly_state"])
    for name, env in envs.items():
        env._bench_obs, _ = env.reset(seed=0)
        env.action_space.seed(0)
        _rate(env, 0.3, policies.get(name))  # warm-up
    rounds = []
    try:
        for r in range(args.rounds):
            row = {name: _rate(env, args.seconds, policies.get(name)) for name, env in envs.items()}
            rounds.append(row)
            print(f"round {r + 1}/{args.rounds}: " + ", ".join(f"{k} {v['wall']:.0f}/s" for k, v in row.items()),
                  flush=True)
    finally:
        for env in envs.values():
            env.close()

    def med(f) -> float:
        return benchlib.median_over(rounds, f)

    median = {f"{name}_actions_per_s": med(lambda row, n=name: row[n]["wall"]) for name in envs}
    median |= {f"{name}_actions_per_s_cpu_time": med(lambda row, n=name: row[n]["cpu"]) for name in envs}
    ratios = {
        "stack_state_vs_report": med(lambda row: row["stack_state"]["wall"] / REPORT_ACTIONS_PER_S),
        "stack_image_vs_report": med(lambda row: row["stack_image"]["wall"] / REPORT_ACTIONS_PER_S),
        "stack_state_vs_tabletop": med(lambda row: row["stack_state"]["wall"] / row["tabletop_skill_A"]["wall"]),
        "stack_image_vs_tabletop": med(lambda row: row["stack_image"]["wall"] / row["tabletop_skill_A"]["wall"]),
        "assembly_state_vs_stack_state": med(lambda row: row["assembly_state"]["wall"] / row["stack_state"]["wall"]),
        "assembly_expert_vs_stack_state": med(lambda row: row["assembly_expert"]["wall"] / row["stack_state"]["wall"]),
    }
    goals = {"assembly_actions_per_s_min": ASSEMBLY_GOAL_ACTIONS_PER_S,
             "assembly_state_met": median["assembly_state_actions_per_s"] >= ASSEMBLY_GOAL_ACTIONS_PER_S,
             "assembly_expert_met": median["assembly_expert_actions_per_s"] >= ASSEMBLY_GOAL_ACTIONS_PER_S}
    result = benchlib.header(__file__, load_average_at_start=load_at_start) | {
        "report_actions_per_s": REPORT_ACTIONS_PER_S,
        "report_note": "SAC-Q on a Toyota HSR in Gazebo, as stated in the report (not measured here)",
        "params": {"rounds": args.rounds, "seconds": args.seconds, "actions": "uniform random",
                   "stack_physics_substeps_per_action": SUBSTEPS_PER_ACTION, "stack_max_steps": 120,
                   "tabletop_env": "skillgraph/TabletopSkill-v0 skill=A, state observations",
                   "assembly_max_steps": 300, "assembly_expert_order": "forward"},
        "ik_cache": {"cells": n_cells, "ik_cache_fill_s": fill_s, "assembly_cells": n_cells_asm,
                     "assembly_ik_cache_fill_s": fill_s_asm},
        "median": median,
        "ratios": ratios,
        "goals": goals,
        "rounds": rounds,
    }
    benchlib.save(result, args.out, load_watch)
    print(json.dumps({"median": median, "ratios": ratios, "goals": goals, "ik_cache": result["ik_cache"]}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
