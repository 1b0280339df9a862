"""The kitchen's GMM skills in process: each skill alone, the tasks, and the transition matrix.

    python recordings/eval/kitchen/skills.py [--skills-dir policies/kitchen/skills] [--trials 50]
    python recordings/eval/kitchen/skills.py --part transitions --trials 5
    python recordings/eval/kitchen/skills.py --part tasks --refiner policies/kitchen/sac_n_gmm/agent --tag sac_n_gmm

Seeds: 0-11 were the demonstrations' (and 0-19 tuned the experts); the skills here run from
held-out starts -- single skills from 2000 + i, tasks from seed set A (3000 + i) and seed set B
(4000 + i), transition pairs from 5000 + i. Each skill runs as the graph's executor runs it
(sim_bridge.kitchen.rollout.run_task: GMR on the hand's position and the modelled gripper opening,
the scene's safety filter on every target) and is judged by the env's own completion test at the
sequencer's rule; a task counts skills completed in order (the sequencer's count) and, beside it,
the task's subtasks the env counted complete in any order. ``--refiner`` runs SAC-N-GMM: a trained
agent refines each skill at every macro-step (``sim_bridge.kitchen.rollout.refiner_hook``, the
graph's routine). Writes <part>.json next to this script (``--tag`` names a variant).
"""

from __future__ import annotations

import argparse
import functools
import itertools
import json
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from tqdm import tqdm

from policies import skills_dir
from sim_bridge.kitchen.rollout import TaskRun, refiner_hook, run_task
from sim_bridge.kitchen.world import KitchenWorld
from skillgraph.sacngmm.policies import SACPolicy
from skillgraph.seeding import versions
from skillgraph.skill_ids import KITCHEN_D4RL_TASK, KITCHEN_SKILLS
from skillgraph.skills.skill_file import load_skills, skill_version

HERE = Path(__file__).resolve().parent
TASKS = (KITCHEN_D4RL_TASK,  # D4RL kitchen-mixed: the one SPiRL and SkiMo report
         "microwave bottom_burner light_switch slide_cabinet",  # D4RL kitchen-partial's order
         "kettle microwave top_burner hinge_cabinet",
         "light_switch slide_cabinet hinge_cabinet bottom_burner",
         "top_burner kettle slide_cabinet microwave")
Run = Callable[[list[str], int], TaskRun]  # a task from a seed's start, as run_task runs it
SEEDS = {"skills": 2000, "tasks_A": 3000, "tasks_B": 4000, "transitions": 5000}


def single_skills(run: Run, trials: int) -> list[dict]:
    rows = []
    for info in KITCHEN_SKILLS.skills:
        runs = [run([info.skill_id], SEEDS["skills"] + i)
                for i in tqdm(range(trials), desc=info.skill_id, leave=False)]
        ok = [r for r in runs if r.completed == 1]
        rows.append({"skill": info.skill_id, "trials": trials, "successes": len(ok),
                     "mean_steps_success": float(np.mean([r.results[0].steps for r in ok])) if ok else None,
                     "failed_seeds": [r.seed for r in runs if r.completed != 1],
                     "runs_with_safety_acts": sum(bool(r.safety) for r in runs)})
        print(f"{info.skill_id:<14} {len(ok)}/{trials}", flush=True)
    return rows


def tasks(run: Run, trials: int, which: tuple[str, ...] = TASKS) -> list[dict]:
    rows = []
    for task in which:
        ids = KITCHEN_SKILLS.parse_task(task)
        for set_name in ("tasks_A", "tasks_B"):
            runs = [run(ids, SEEDS[set_name] + i)
                    for i in tqdm(range(trials), desc=f"{task[:30]} {set_name}", leave=False)]
            rows.append({"task": task, "seed_set": set_name, "first_seed": SEEDS[set_name], "trials": trials,
                         "mean_completed_in_order": float(np.mean([r.completed for r in runs])),
                         "mean_env_completed_any_order": float(np.mean([len(r.env_completed) for r in runs])),
                         "completed_histogram": np.bincount([r.completed for r in runs],
                                                            minlength=len(ids) + 1).tolist(),
                         "per_skill_success": {s: sum(1 for r in runs for x in r.results if x.skill == s and x.success)
                                               for s in ids}})
            print(f"{task:<55} {set_name}: {rows[-1]['mean_completed_in_order']:.2f} in order, "
                  f"{rows[-1]['mean_env_completed_any_order']:.2f} env", flush=True)
    return rows


def transitions(run: Run, trials: int) -> list[dict]:
    """Skill b run where skill a left the kitchen: the pair as a two-skill task, b judged when a succeeded."""
    rows = []
    ids = [s.skill_id for s in KITCHEN_SKILLS.skills]
    for a, b in tqdm(list(itertools.permutations(ids, 2)), desc="pairs"):
        runs = [run([a, b], SEEDS["transitions"] + i) for i in range(trials)]
        after = [r for r in runs if r.results[0].success]
        rows.append({"first": a, "then": b, "first_succeeded": len(after),
                     "then_succeeded": sum(1 for r in after if len(r.results) > 1 and r.results[1].success)})
    return rows


def _repo_relative(path: Path) -> str:
    root = HERE.parents[2]
    return str(path.resolve().relative_to(root)) if path.resolve().is_relative_to(root) else str(path)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--skills-dir", type=Path, default=skills_dir("kitchen"))
    ap.add_argument("--part", choices=("skills", "tasks", "transitions"), default="skills")
    ap.add_argument("--trials", type=int, default=50)
    ap.add_argument("--tag", default="", help="a suffix of the output file: a variant's results")
    ap.add_argument("--tasks", nargs="+", default=list(TASKS), metavar="TASK",
                    help="--part tasks: these tasks only (default: the five above), e.g. a fine-tuned agent's own")
    ap.add_argument("--refiner", type=Path, default=None,
                    help="a SAC-N-GMM agent folder (skillgraph-train sac-n-gmm --scene kitchen): refine the skills")
    args = ap.parse_args()
    skills = load_skills(args.skills_dir, KITCHEN_SKILLS)
    t0 = time.perf_counter()
    refine = None if args.refiner is None else refiner_hook(SACPolicy(args.refiner, skills), skills)
    with KitchenWorld() as world:
        part = {"skills": single_skills, "tasks": functools.partial(tasks, which=tuple(args.tasks)),
                "transitions": transitions}[args.part]
        rows = part(functools.partial(run_task, world, skills, refine=refine), args.trials)
    doc = {"part": args.part, "skills_dir": _repo_relative(args.skills_dir),
           "skill_versions": {k: skill_version(v) for k, v in skills.items()}, "seeds": SEEDS, "rows": rows,
           "refiner": None if args.refiner is None else _repo_relative(args.refiner),
           "refiner_warnings": None if refine is None else refine.refiner.warnings,
           "wall_s": round(time.perf_counter() - t0, 1), "versions": versions()}
    name = args.part + (f"_{args.tag}" if args.tag else "")
    (HERE / f"{name}.json").write_text(json.dumps(doc, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
