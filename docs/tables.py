"""The results tables of docs/, built from the committed result JSON, so no number in them can
drift from its file.

    python docs/tables.py            # rewrite every table between its markers
    python docs/tables.py --check    # exit 1 naming each table that differs (tests/unit/test_docs.py)

A table sits in a page between ``<!-- table: NAME -->`` and ``<!-- end table -->``; NAME is a
function below, which reads the JSON and returns the table's markdown lines.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
EVAL = REPO / "recordings" / "eval"
FOUR_SKILL_TASKS = ("ABCD", "BACD", "CBAD", "DCBA", "ACBD", "BADC", "CADB", "DACB")
MARKER = re.compile(r"<!-- table: (?P<name>[a-z0-9_]+) -->\n(?P<body>.*?)<!-- end table -->", re.S)


def _json(relative: str) -> Any:
    return json.loads((EVAL / relative).read_text())


def _mean_std(task: dict[str, Any]) -> str:
    return f"{task['mean_completed']:.2f} ({task['std_over_seeds']:.2f})"


def any_start_tasks() -> list[str]:
    """Tabletop: skills completed per task, held-out seed sets 7 and 8, recordings/eval/any-start/."""
    runs = {name: _json(f"any-start/{name}/results.json")["per_task"]
            for name in ("n-gmm", "n-sac-gmm-s0", "sac-n-gmm-s0", "sac-n-gmm-s1")}
    lines = ["| task | N-GMM | N-SAC-GMM (seed 0) | SAC-N-GMM seed 0 | SAC-N-GMM seed 1 | SAC-N-GMM, both seeds "
             "| beats N-GMM | beats N-SAC-GMM |",
             "|---|---|---|---|---|---|---|---|"]
    for task in runs["n-gmm"]:
        both = (runs["sac-n-gmm-s0"][task]["mean_completed"] + runs["sac-n-gmm-s1"][task]["mean_completed"]) / 2

        def beats(name: str, both: float = both, task: str = task) -> str:
            return "yes" if round(both, 2) > round(runs[name][task]["mean_completed"], 2) else "**no**"

        lines.append(f"| {task} | " + " | ".join(_mean_std(runs[n][task]) for n in runs)
                     + f" | {both:.2f} | {beats('n-gmm')} | {beats('n-sac-gmm-s0')} |")
    means = {n: sum(runs[n][t]["mean_completed"] for t in FOUR_SKILL_TASKS) / len(FOUR_SKILL_TASKS) for n in runs}
    lines += ["", f"Mean over the 8 four-skill tasks: N-GMM {means['n-gmm']:.2f}, N-SAC-GMM (seed 0) "
              f"{means['n-sac-gmm-s0']:.2f}, SAC-N-GMM seed 0 {means['sac-n-gmm-s0']:.2f}, seed 1 "
              f"{means['sac-n-gmm-s1']:.2f}."]
    return lines


TABLES: dict[str, Callable[[], list[str]]] = {"any_start_tasks": any_start_tasks}


def render(page: str) -> str:
    """``page`` with every marked table rebuilt from its JSON."""
    def fill(m: re.Match[str]) -> str:
        name = m["name"]
        if name not in TABLES:
            raise SystemExit(f"docs/tables.py: no table named {name!r} (known: {', '.join(TABLES)})")
        return f"<!-- table: {name} -->\n" + "\n".join(TABLES[name]()) + "\n<!-- end table -->"
    return MARKER.sub(fill, page)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--check", action="store_true", help="do not write: exit 1 if a page's table differs")
    args = ap.parse_args(argv)
    stale = []
    for page in sorted((REPO / "docs").glob("*.md")):
        text = page.read_text()
        new = render(text)
        if new != text:
            stale.append(page.name)
            if not args.check:
                page.write_text(new)
    if stale:
        print(("differs from its JSON: " if args.check else "rewritten: ") + ", ".join(stale))
    return 1 if stale and args.check else 0


if __name__ == "__main__":
    sys.exit(main())
