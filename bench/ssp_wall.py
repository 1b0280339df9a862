"""SSP's wall time as a real training run, against the physics floor measured in the same run.

    python bench/ssp_wall.py                         # the shipped recipe, 500K interactions, seed 1
    python bench/ssp_wall.py --steps 31250 --seed 1 --reference recordings/train/sac-n-gmm-entry-s1/agent

Runs ``skillgraph-train sac-n-gmm --steps N --seed S`` (the trainer's defaults are the shipped
recipe; autoencoder pretraining included, its images recorded first if absent) as a child
process and times it end to end, under ``bench/machine_load.py``'s watch. The physics floor
is measured in the same run, before and after the training: ``stepSimulation`` calls per
second of the tabletop world (``--floor-seconds`` each), and the floor is ``N * 16 control
steps * 8 substeps / substeps_per_s / 2 cores`` (the formula of ``bench/sac.py``).

With ``--reference AGENT`` the trained agent's tensors are compared with a saved agent of
the same seed and worker count: the trainer's result depends on nothing else, so a speed-up
that changes no arithmetic leaves them equal, element for element.

Goals (issue 29), judged only on a quiet machine: wall <= 300 s, wall <= 3.0x the floor.
Results go to ``bench/ssp_wall.json``; the run's folder is a temporary one, deleted after.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import benchlib  # first: the checkout on sys.path

REPO = benchlib.REPO
GOAL_WALL_S = 300.0
GOAL_OVER_FLOOR = 3.0


def substeps_per_s(seconds: float) -> float:
    """``stepSimulation`` calls per second of a fresh tabletop world (the physics alone)."""
    from sim_bridge.tabletop.world import TabletopWorld

    world = TabletopWorld()
    try:
        return benchlib.rate(world._p.stepSimulation, seconds, warmup=50)
    finally:
        world.close()


def same_tensors(a: Path, b: Path) -> dict[str, Any]:
    """Whether two agent folders hold the same tensors (every .pt file, every tensor, exactly)."""
    import torch

    files, theirs = (sorted(p.name for p in d.glob("*.pt")) for d in (a, b))
    if files != theirs:
        return {"equal": False, "why": f"different checkpoint files: {files} vs {theirs}"}

    def flat(x: Any, prefix: str = "") -> dict[str, Any]:
        if isinstance(x, dict):
            return {k2: v2 for k, v in x.items() for k2, v2 in flat(v, f"{prefix}{k}.").items()}
        if isinstance(x, (list, tuple)):
            return {k2: v2 for i, v in enumerate(x) for k2, v2 in flat(v, f"{prefix}{i}.").items()}
        return {prefix.rstrip("."): x}

    for name in files:
        ta, tb = (flat(torch.load(d / name, weights_only=True)) for d in (a, b))
        if ta.keys() != tb.keys():
            return {"equal": False, "why": f"{name}: different entries"}
        for key, va in ta.items():
            vb = tb[key]
            same = torch.equal(va, vb) if isinstance(va, torch.Tensor) else va == vb
            if not same:
                return {"equal": False, "why": f"{name}: {key} differs"}
    return {"equal": True, "files": files}


def main(argv: list[str] | None = None) -> int:
    ap = benchlib.parser(__doc__, __file__)
    ap.add_argument("--steps", type=int, default=31_250, help="decisions (default 31250 = 500K interactions)")
    ap.add_argument("--seed", type=int, default=1, help="training seed (default 1)")
    ap.add_argument("--workers", type=int, default=2, help="environment processes (default 2)")
    ap.add_argument("--reference", type=Path, default=None, help="a saved agent of the same seed and workers")
    ap.add_argument("--floor-seconds", type=float, default=5.0, help="physics timing before and after (default 5)")
    args = ap.parse_args(argv)
    if args.steps < 1:
        ap.error("--steps must be >= 1")
    if args.reference is not None and not (args.reference / "agent.json").is_file():
        ap.error(f"--reference {args.reference}: not a saved agent folder (no agent.json)")
    watch = benchlib.start()
    floor_before = substeps_per_s(args.floor_seconds)
    with tempfile.TemporaryDirectory(prefix="ssp_wall_") as tmp:
        out = Path(tmp) / "run"
        cmd = [sys.executable, "-m", "skillgraph_cli.train", "sac-n-gmm", "--steps", str(args.steps),
               "--seed", str(args.seed), "--workers", str(args.workers), "--out", str(out)]
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, cwd=REPO, check=False)
        wall = time.perf_counter() - t0
        if proc.returncode != 0:
            print(f"the training run failed (exit {proc.returncode})", file=sys.stderr)
            return 1
        summary = (out / "summary.json").read_text()
        compared = same_tensors(out / "agent", args.reference) if args.reference else None
    floor_after = substeps_per_s(args.floor_seconds)
    rate = benchlib.median([floor_before, floor_after])
    assert rate is not None
    from sim_bridge.tabletop.layout import SUBSTEPS
    from skillgraph.sacngmm.macro_step import MACRO_STEP

    floor_s = args.steps * MACRO_STEP * SUBSTEPS / rate / 2
    trained = json.loads(summary)
    result = benchlib.header(__file__) | {
        "params": benchlib.params(args),
        "command": f"skillgraph-train sac-n-gmm --steps {args.steps} --seed {args.seed} --workers {args.workers}",
        "wall_s": wall,
        "training_elapsed_s": trained["elapsed_s"],
        "decisions_per_s": trained["decisions_per_s"],
        "success_rate_last_50": trained["success_rate_last_50"],
        "physics_substeps_per_s": {"before": floor_before, "after": floor_after, "median": rate},
        "physics_floor_formula": f"steps * {MACRO_STEP} * {SUBSTEPS} substeps / substeps_per_s / 2 cores",
        "physics_floor_s": floor_s,
        "wall_over_physics_floor": wall / floor_s,
        "same_agent_as_reference": compared,
        "goals_met": {"ssp_within_5_min": wall <= GOAL_WALL_S,
                      "ssp_within_3x_physics_floor": wall / floor_s <= GOAL_OVER_FLOOR},
    }
    benchlib.save(result, args.out, watch)
    print(json.dumps({k: result[k] for k in ("wall_s", "physics_floor_s", "wall_over_physics_floor",
                                             "same_agent_as_reference", "goals_met")}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
