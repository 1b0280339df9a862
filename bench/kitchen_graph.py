"""The kitchen graph's speed in lockstep against the in-process kitchen env, in the same run.

    python bench/kitchen_graph.py [--rounds 3]

Each round, in alternating order: (graph) ``skillgraph run --scene kitchen`` of the D4RL task with
the shipped kitchen skills (kitchen bridge, executor, sequencer, recorder of ``/ee_pose`` and
``/sequencer/progress``; lockstep; no camera), its rate = the task's control steps / the wall time
the recorder saw them take: from the last copy of the first state (the bridge repeats it every
0.5 s until the graph has started) to the state the sequencer judged "done" (after it the graph
idles until it stops, a step per 50 ms watchdog tick of the executor); ``steps_per_s_all_poses``
is the old measure, every ``/ee_pose`` between the first and the last received, start-up wait and
idle end included; (env) FrankaKitchen-v1's
own ``KitchenEnv.step`` with a zero action, steps/s, in this process; (in-process) the same task
and skills driven without ROS (``sim_bridge.kitchen.rollout.run_task``: the controller, the env
step and GMR), steps/s. The goal (issue 31): graph >= 0.5x the env.
"""

from __future__ import annotations

import tempfile
import time

import benchlib  # bench/benchlib.py: it puts this checkout on sys.path
import numpy as np

from policies import skills_dir
from ros_nodes.launch.kitchen import KitchenRunSpec, run_kitchen
from sim_bridge.kitchen.rollout import run_task
from sim_bridge.kitchen.world import KitchenWorld
from skillgraph.bags.rosbag import read_bag
from skillgraph.skill_ids import KITCHEN_D4RL_TASK, KITCHEN_SKILLS
from skillgraph.skills.skill_file import load_skills
from skillgraph.wire import topics as tn

SEED = 6100
ENV_STEPS = 300


def _stamp(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def loop_rate(poses: list[tuple[int, int]], done_ns: int) -> tuple[int, float]:
    """(steps, steps/s) of the states ``poses`` ((receipt ns, stamp ns) in order) from the last copy
    of the first state to the first copy of the state stamped ``done_ns``."""
    first = poses[0][1]
    t0 = max(t for t, s in poses if s == first)
    t1 = min(t for t, s in poses if s == done_ns)
    steps = len({s for _, s in poses if first < s <= done_ns})
    return steps, steps / ((t1 - t0) * 1e-9)


def graph_rate(seed: int) -> dict:
    with tempfile.TemporaryDirectory(prefix="kitchen_bench_") as tmp:
        res = run_kitchen(KitchenRunSpec(seed=seed, record=True, static_every=0, out=tmp,
                                         recorder={"include": [tn.EE_POSE, tn.SEQUENCER_PROGRESS]}),
                          log=lambda *_: None)
        if not res.ok or res.bag is None:
            return {}
        msgs = read_bag(res.bag, [tn.EE_POSE, tn.SEQUENCER_PROGRESS])
    poses = [(t, _stamp(m)) for t, m in msgs[tn.EE_POSE]]
    done_ns = min(_stamp(m) for _, m in msgs[tn.SEQUENCER_PROGRESS] if m.state == "done")
    loop_steps, steps_per_s = loop_rate(poses, done_ns)
    times = [t for t, _ in poses]
    return {"steps": sum(s["steps"] for s in res.result["skills"]), "loop_steps": loop_steps,
            "steps_per_s": steps_per_s,
            "steps_per_s_all_poses": (len(times) - 1) / ((times[-1] - times[0]) * 1e-9)}


def env_rate(world: KitchenWorld) -> float:
    world.reset(SEED)
    zero = np.zeros(9)
    t0 = time.perf_counter()
    for _ in range(ENV_STEPS):
        world.env.step(zero)
    return ENV_STEPS / (time.perf_counter() - t0)


def in_process_rate(world: KitchenWorld, skills: dict, seed: int) -> float:
    t0 = time.perf_counter()
    run = run_task(world, skills, KITCHEN_SKILLS.parse_task(KITCHEN_D4RL_TASK), seed)
    return sum(r.steps for r in run.results) / (time.perf_counter() - t0)


def main() -> int:
    ap = benchlib.parser(__doc__, __file__)
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    watch = benchlib.start()
    skills = load_skills(skills_dir("kitchen"), KITCHEN_SKILLS)
    rows = []
    with KitchenWorld() as world:
        def run(side: str) -> dict:
            if side == "graph":
                return graph_rate(SEED)
            if side == "env":
                return {"steps_per_s": env_rate(world)}
            return {"steps_per_s": in_process_rate(world, skills, SEED)}

        for r in range(args.rounds):
            row = {side: run(side) for side in benchlib.in_turn(r, ["graph", "env", "in_process"])}
            if row["graph"]:
                row["ratio_graph_env"] = row["graph"]["steps_per_s"] / row["env"]["steps_per_s"]
                row["ratio_graph_in_process"] = row["graph"]["steps_per_s"] / row["in_process"]["steps_per_s"]
            rows.append(row)
            print(f"round {r + 1}: graph {row['graph'].get('steps_per_s', float('nan')):.1f} steps/s, env "
                  f"{row['env']['steps_per_s']:.1f}, in-process {row['in_process']['steps_per_s']:.1f}; "
                  f"graph/env {row.get('ratio_graph_env', float('nan')):.3f}", flush=True)
    ok = [row for row in rows if "ratio_graph_env" in row]
    result = {**benchlib.header(__file__), "params": benchlib.params(args), "seed": SEED, "rounds": rows,
              "median_ratio_graph_env": benchlib.median(r["ratio_graph_env"] for r in ok),
              "median_ratio_graph_in_process": benchlib.median(r["ratio_graph_in_process"] for r in ok),
              "goal": "graph >= 0.5x the in-process kitchen env (env.step)"}
    result["goals"] = {"graph_vs_env": (result["median_ratio_graph_env"] or 0) >= 0.5}
    benchlib.save(result, args.out, watch)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
