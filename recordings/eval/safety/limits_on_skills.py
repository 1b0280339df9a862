"""Would the safety layer's default limits change a normal run? Counted on in-process task runs.

    python recordings/eval/safety/limits_on_skills.py > recordings/eval/safety/limits_on_skills.json

Runs the paper's eight four-skill tasks from seeds 30000-30024 (tuning seeds: never reported
elsewhere) with the shipped skills (n-gmm) and with the shipped SAC-N-GMM agent refining them,
entry moves on, and feeds every commanded target, with the pose it was commanded from, through
``skillgraph.safety.SafetyFilter`` with its defaults -- measuring only: the world steps with the
unfiltered target. Also the largest lead, path speed and path acceleration seen, beside the limits.
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np

from policies import SAC_N_GMM_AGENT, SKILLS_DIR
from sim_bridge.tabletop import skill_rollout as sr
from sim_bridge.tabletop.world import TabletopWorld
from skillgraph.sacngmm.policies import load_policy
from skillgraph.safety import SafetyFilter, SafetyLimits
from skillgraph.seeding import versions
from skillgraph.skill_ids import EVAL_TASKS
from skillgraph.skills.skill_file import load_skills

SEEDS = range(30000, 30025)


class Watched:
    """The world, with every step's target also fed to a safety filter (and the extremes kept)."""

    def __init__(self, world: TabletopWorld) -> None:
        self.world, self.filter = world, SafetyFilter()
        self.max = {"lead_m": 0.0, "speed_m_s": 0.0, "accel_m_s2": 0.0}
        self._last: np.ndarray | None = None
        self._step: np.ndarray | None = None

    def new_path(self) -> None:
        self.filter.engage(False)
        self._last = self._step = None

    def __getattr__(self, name: str):
        return getattr(self.world, name)

    def step(self, target_pos, target_quat, gripper_m):
        pos, t = self.world.ee_pose()[0], np.asarray(target_pos, float)
        self.filter.filter(pos, t)
        dt = self.filter.limits.dt_s
        self.max["lead_m"] = max(self.max["lead_m"], float(np.linalg.norm(t - pos)))
        if self._last is not None:
            step = t - self._last
            self.max["speed_m_s"] = max(self.max["speed_m_s"], float(np.linalg.norm(step)) / dt)
            if self._step is not None:
                self.max["accel_m_s2"] = max(self.max["accel_m_s2"], float(np.linalg.norm(step - self._step)) / dt**2)
            self._step = step
        self._last = t
        return self.world.step(target_pos, target_quat, gripper_m)


def main() -> None:
    skills = load_skills(SKILLS_DIR)
    out: dict = {"seeds": [SEEDS.start, SEEDS.stop - 1], "tasks": list(EVAL_TASKS),
                 "limits": SafetyLimits().__dict__, "versions": versions(), "policies": {}}
    for name in ("n-gmm", "sac-n-gmm"):
        world = Watched(TabletopWorld())
        t0, completed = time.perf_counter(), []
        for task in EVAL_TASKS:
            for seed in SEEDS:
                hook = sr.RefinerHook(world, load_policy(str(SAC_N_GMM_AGENT), skills)) if name == "sac-n-gmm" else None
                world.new_path()  # each task a fresh path
                completed.append(sr.run_task(world, task, skills, seed, hook=hook).completed)
        out["policies"][name] = {"task_runs": len(completed), "mean_completed": float(np.mean(completed)),
                                 "limit_acted": dict(world.filter.counters), "max_seen": world.max,
                                 "wall_s": round(time.perf_counter() - t0, 1)}
        print(name, out["policies"][name], file=sys.stderr, flush=True)
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
