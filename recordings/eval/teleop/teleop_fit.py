"""A skill learned from teleoperation: how well does D fitted from Twist-driven demonstrations run?

    python recordings/eval/teleop/teleop_fit.py [--sessions 2]      # -> teleop_fit.json

Each session is ``skillgraph teleop --skill D --episodes 6 --seed 0 --record`` driven by the
scripted person (``skillgraph-scripted-teleop``: the scripted expert of D, followed by velocity
commands only, in real time) while an intruder sends a wild Twist at 50 Hz. Its bag is fitted
with ``skillgraph-fit``'s defaults (K = 8, k-means, seed 0) and the skill runs in process from
the held-out SSP starts 100-129, each from a fresh world (no demonstration started there; in
lockstep the graph runs the same steps). For comparison: the expert's own first six demonstrations of D
(``recordings/demos/D``, seeds 0-5, lockstep) fitted alike, and the shipped D.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from policies import SKILLS_DIR
from sim_bridge.tabletop.skill_rollout import skill_success_rate
from sim_bridge.tabletop.world import TabletopWorld
from skillgraph.sacngmm.fitting import fit_skill
from skillgraph.seeding import versions
from skillgraph.skills.skill_file import load_skill

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[2]
HELD_OUT = range(100, 130)
EPISODES = 6
BIN = Path(sys.executable).parent


def _session(out: Path) -> tuple[Path, dict]:
    """One teleop session's bag and result."""
    session = subprocess.Popen([str(BIN / "skillgraph"), "teleop", "--skill", "D", "--trusted-publisher",
                                "/scripted_person", "--episodes", str(EPISODES), "--record", "--out", str(out)],
                               stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                               env={**os.environ, "PYTHONUNBUFFERED": "1"})
    assert session.stdout is not None
    helpers: list[subprocess.Popen] = []
    try:
        for line in session.stdout:
            if m := re.search(r"in ROS domain (\d+)", line):
                for extra in (["--skill", "D"], ["--intruder", "--name", "intruder"]):
                    helpers.append(subprocess.Popen([str(BIN / "skillgraph-scripted-teleop"), *extra, "--domain-id",
                                                     m.group(1)], stdout=subprocess.DEVNULL))
                break
        session.communicate(timeout=300)
    finally:
        for h in helpers:
            h.terminate()
            h.wait(timeout=10)
    run_dir = next(out.iterdir())
    return run_dir / "bag", json.loads((run_dir / "result.json").read_text())


def _solved(skill) -> list[int]:
    """The held-out starts ``skill`` solves, each from a fresh world (what the graph's sim starts from)."""
    solved = []
    for seed in HELD_OUT:
        with TabletopWorld() as world:
            if skill_success_rate(world, skill, [seed])[0].success:
                solved.append(seed)
    return solved


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sessions", type=int, default=2)
    args = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.sessions):
            t0 = time.monotonic()
            bag, result = _session(Path(tmp) / f"s{i}")
            skill, fit = fit_skill([bag], "D", init="kmeans")
            solved = _solved(skill)
            rows.append({"session": i, "wall_s": round(time.monotonic() - t0, 1),
                         "episodes_succeeded": result["successes"], "episodes": len(result["episodes"]),
                         "steps": [o["steps"] for o in result["episodes"]],
                         "intruder_refused": result["refused_from"].get("/intruder", 0),
                         "accepted": result["counters"]["teleop_accepted"],
                         "demonstrations": len(skill.metadata["demos"][0]["segments"]),
                         "held_out_solved": len(solved), "held_out_failed": sorted(set(HELD_OUT) - set(solved))})
            print(rows[-1], file=sys.stderr, flush=True)
    expert, _ = fit_skill(sorted((REPO / "recordings/demos/D").iterdir())[:EPISODES], "D", init="kmeans")
    doc = {"what": __doc__.split("\n\n")[0].strip(), "held_out_seeds": [HELD_OUT.start, HELD_OUT.stop - 1],
           "demo_seeds": list(range(EPISODES)), "fit": {"k": 8, "init": "kmeans", "seed": 0},
           "sessions": rows, "expert_six_demos_solved": len(_solved(expert)),
           "shipped_D_solved": len(_solved(load_skill(SKILLS_DIR / "D.json"))), "of": len(HELD_OUT),
           "versions": versions()}
    (HERE / "teleop_fit.json").write_text(json.dumps(doc, indent=1) + "\n")
    print(json.dumps(doc, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
