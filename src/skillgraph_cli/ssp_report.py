"""Success of each skill pair in an SSP run with chained starts, early against late.

    python -m skillgraph_cli.ssp_report recordings/train/sac-n-gmm-chain-s1/log.csv
    python -m skillgraph_cli.ssp_report LOG.csv --parts 4 --json pairs.json

Reads the ``log.csv`` that ``skillgraph-train sac-n-gmm --chain-starts P`` writes (one row
per finished episode; ``prev_skill`` names the skill that ran first, unrefined, and set
the start) and prints, for every (first skill, episode skill) pair, successes/episodes in
each of ``--parts`` consecutive slices of the run: what the refiner learned to chain, and
what it never did. Episodes with the plain SSP start are one more row, ``(SSP) > skill``.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from collections import defaultdict
from pathlib import Path

from skillgraph.errors import SkillgraphError

PLAIN = "(SSP)"


def read_log(path: Path) -> list[dict[str, str]]:
    """The rows of an SSP ``log.csv``; SkillgraphError naming the file if it has no ``prev_skill``."""
    try:
        with open(path, newline="") as f:
            rows = list(csv.DictReader(f))
    except OSError as exc:
        raise SkillgraphError(f"{path}: cannot read: {exc}") from exc
    need = {"skill", "success", "prev_skill"}
    if rows and not need <= set(rows[0]):
        raise SkillgraphError(f"{path}: not an SSP log with chained starts (columns {sorted(rows[0])}, "
                              f"need {sorted(need)}; written by skillgraph-train sac-n-gmm --chain-starts)")
    return rows


def pair_success(rows: list[dict[str, str]], parts: int = 2) -> dict[str, list[tuple[int, int]]]:
    """{"A>D": [(successes, episodes) per slice]} over ``parts`` equal slices of the episodes in order."""
    if parts < 1:
        raise ValueError(f"parts must be >= 1, got {parts}")
    out: dict[str, list[list[int]]] = defaultdict(lambda: [[0, 0] for _ in range(parts)])
    n = len(rows)
    for i, r in enumerate(rows):
        key = f"{r['prev_skill'] or PLAIN}>{r['skill']}"
        cell = out[key][min(i * parts // max(n, 1), parts - 1)]
        cell[0] += int(r["success"])
        cell[1] += 1
    return {k: [(c[0], c[1]) for c in v] for k, v in sorted(out.items())}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m skillgraph_cli.ssp_report", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("log", type=Path, help="log.csv of an SSP run with --chain-starts")
    ap.add_argument("--parts", type=int, default=2, help="consecutive slices of the run to compare (default 2)")
    ap.add_argument("--json", type=Path, default=None, help="also write the table here")
    args = ap.parse_args(argv)
    try:
        table = pair_success(read_log(args.log), args.parts)
    except (SkillgraphError, ValueError) as exc:
        print(f"ssp_report: {exc}", file=sys.stderr)
        return 2
    width = max((len(k) for k in table), default=4)
    print(f"{'pair':<{width}}  " + "  ".join(f"part {i + 1:<6}" for i in range(args.parts)))
    for key, cells in table.items():
        print(f"{key:<{width}}  " + "  ".join(f"{s:>4}/{n:<6}" for s, n in cells))
    if args.json:
        doc = {"log": str(args.log), "parts": args.parts, "pairs": {k: [list(c) for c in v] for k, v in table.items()}}
        args.json.write_text(json.dumps(doc, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
