"""N-GMM per-skill success and task completion against PyBullet's solver iterations (tuning seeds).

    python recordings/eval/physics/solver_iterations.py 20 >> runs.jsonl

The tabletop world steps with ``numSolverIterations=50``; this sets another count on one world
and runs the shipped skills (no refiner, entry moves on) from 50 SSP starts per skill (seeds
10000-10049, tuning set 0) and 25 trials of four tasks (seeds 20000-20024): whether a cheaper
solver leaves the skills' success unchanged, before any run is bought on it. One JSON line out.
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np

from sim_bridge.tabletop import skill_rollout as sr
from sim_bridge.tabletop.world import TabletopWorld
from skillgraph.skills.skill_file import load_skills


def main() -> None:
    iterations = int(sys.argv[1])
    skills = load_skills("policies/skills")
    world = TabletopWorld()
    world._p.setPhysicsEngineParameter(numSolverIterations=iterations)  # reset() leaves it as set
    out: dict = {"solver_iterations": iterations, "skills": {}, "tasks": {}}
    t0 = time.perf_counter()
    for sid, skill in skills.items():
        runs = sr.skill_success_rate(world, skill, range(10000, 10050))
        out["skills"][sid] = sum(r.success for r in runs) / len(runs)
    for task in ("ABCD", "DCBA", "CADB", "BADC"):
        done = [sr.run_task(world, task, skills, seed).completed for seed in range(20000, 20025)]
        out["tasks"][task] = float(np.mean(done))
    out["wall_s"] = time.perf_counter() - t0
    print(json.dumps(out))


if __name__ == "__main__":
    main()
