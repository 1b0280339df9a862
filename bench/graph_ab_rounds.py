"""The lockstep graph ratio of this checkout against another one (its "before"), round by round.

    git worktree add ../before <COMMIT>
    python bench/graph_ab_rounds.py --before ../before --rounds 8     # -> bench/graph_ab_rounds.json

Each round runs ``bench/graph_ab.py`` of the other checkout and of this one, in turn, each with
its own code first on PYTHONPATH (the venv is this one's), so the host's drift falls on both;
the sides compare by their medians and by the median of the per-round ratios.
"""

from __future__ import annotations

import os
import statistics
import subprocess
from pathlib import Path

import benchlib  # the checkout on sys.path


def one(checkout: Path, label: str) -> dict:
    """The side's own code first on PYTHONPATH: the venv (and its editable install) is this checkout's."""
    return benchlib.graph_ab(checkout, label, env={"PYTHONPATH": f"{checkout / 'src'}{os.pathsep}{checkout}"})


def main(argv: list[str] | None = None) -> int:
    p = benchlib.parser(__doc__, __file__)
    p.add_argument("--before", type=Path, required=True, help="the other checkout (a git worktree)")
    p.add_argument("--rounds", type=int, default=8)
    args = p.parse_args(argv)
    before_commit = subprocess.run(["git", "-C", str(args.before), "rev-parse", "HEAD"], capture_output=True,
                                   text=True, check=False).stdout.strip()
    watch = benchlib.start()
    sides = {"before": args.before.resolve(), "after": benchlib.REPO}
    rounds = benchlib.alternating_rounds(args.rounds, sides, lambda label: one(sides[label], label))
    ok = [r for r in rounds if all("ratio" in v for v in r.values())]
    medians = {k: statistics.median(r[k]["ratio"] for r in ok) for k in sides}
    result = {**benchlib.header(__file__), "params": benchlib.params(args), "before_commit": before_commit,
              "rounds": rounds, "rounds_failed": len(rounds) - len(ok), "median_ratio": medians,
              "after_over_before_medians": round(medians["after"] / medians["before"], 3),
              "after_over_before_per_round_median": round(statistics.median(
                  r["after"]["ratio"] / r["before"]["ratio"] for r in ok), 3)}
    benchlib.save(result, args.out, watch)
    print(f"medians: before {medians['before']:.3f}, after {medians['after']:.3f}; after/before "
          f"{result['after_over_before_medians']} (per round {result['after_over_before_per_round_median']})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
