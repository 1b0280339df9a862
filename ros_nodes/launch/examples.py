"""Example graph runs for ``skillgraph-eval --record-examples N``: N recorded graph runs per
task, labelled by their own results, and a video of the first success and the first failure
of each task.

    python -m ros_nodes.launch.examples --tasks ABCD --trials 2 --seed-base 70000 --policy n-gmm --out DIR

``skillgraph-eval`` (which needs no ROS) starts this as a process, as a user would start
``skillgraph run``; it writes ``DIR/examples.json``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from policies import SKILLS_DIR
from ros_nodes.launch.launcher import run_task
from skillgraph.errors import SkillgraphError
from skillgraph.skill_ids import parse_task
from skillgraph.views.video import write_video


def record_task(task: str, trials: int, seed_base: int, policy: str, refiner: str, skills_dir: str, out: Path) -> dict:
    """One task's trials on the graph and the videos of its first success and first failure."""
    done = []
    for i in range(trials):
        seed = seed_base + i
        res = run_task(task, seed=seed, record=True, policy=policy, refiner=refiner,
                       skills_dir=skills_dir, out=out / "runs", static_every=2, log=lambda *a: None)
        if res.result is None or res.bag is None:
            raise SkillgraphError(f"task {task}, seed {seed}: the graph run gave no result "
                                  f"(died: {res.died}); logs in {res.run_dir}")
        done.append({"seed": seed, "completed": res.result["completed"],
                     "success": res.result["completed"] == len(parse_task(task)), "bag": str(res.bag),
                     "trusted": res.faults.trusted})
    videos = {}
    for kind, want in (("success", True), ("failure", False)):
        pick = next((t for t in done if t["success"] is want), None)
        if pick is not None:
            slug = task.replace("'", "p")
            videos[kind] = str(write_video(pick["bag"], out / f"{slug}_{kind}.mp4", fps=15).path)
    return {"trials": done, "videos": videos}


def record_examples(tasks: list[str], trials: int, seed_base: int, policy: str, refiner: str, skills_dir: str,
                    out: Path) -> dict:
    summary: dict = {"policy": policy, "refiner": refiner, "seed_base": seed_base, "tasks": {}}
    for task in tasks:
        summary["tasks"][task] = rec = record_task(task, trials, seed_base, policy, refiner, skills_dir, out)
        print(f"examples of {task}: {sum(t['success'] for t in rec['trials'])}/{len(rec['trials'])} completed "
              f"on the graph; videos: {', '.join(f'{k} {v}' for k, v in rec['videos'].items()) or 'none'}")
    out.mkdir(parents=True, exist_ok=True)
    (out / "examples.json").write_text(json.dumps(summary, indent=1) + "\n")
    return summary


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m ros_nodes.launch.examples", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--tasks", nargs="+", required=True, help="task strings, e.g. ABCD")
    p.add_argument("--trials", type=int, default=1, help="recorded graph runs per task (default 1)")
    p.add_argument("--seed-base", type=int, required=True, help="trial i runs seed SEED_BASE + i")
    p.add_argument("--policy", default="n-gmm", choices=("n-gmm", "sac-n-gmm"), help="the graph's policy")
    p.add_argument("--refiner", default="none", help="the refiner node's policy: none or an agent folder")
    p.add_argument("--skills-dir", default=str(SKILLS_DIR), help="skill files (default: the shipped skills)")
    p.add_argument("--out", type=Path, required=True, help="runs, videos and examples.json go here")
    args = p.parse_args(argv)
    if args.trials < 1:
        p.error(f"--trials must be >= 1, got {args.trials}")
    try:
        record_examples(args.tasks, args.trials, args.seed_base, args.policy, args.refiner, args.skills_dir, args.out)
    except SkillgraphError as exc:
        print(f"{p.prog}: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
