"""Skills completed against the training budget: one curve per method, one line per training seed.

    python -m skillgraph_cli.budget_curves \\
        --point SAC-N-GMM 1 100000 recordings/eval/budget/sac-n-gmm-s1-at6250 \\
        --point N-SAC-GMM 1 100000 recordings/eval/budget/n-sac-gmm-s1-at6250 ... \\
        --out recordings/eval/budget

Each ``--point METHOD SEED INTERACTIONS DIR`` is one ``skillgraph-eval`` result
(``DIR/results.json``) of an agent trained with ``SEED`` for ``INTERACTIONS`` control steps
(the paper's count: 16 per decision); ``--baseline NAME DIR`` adds an untrained policy's
result as a dashed level. Written to ``--out``: ``budget_curves.png`` (the mean
over the eight four-skill tasks, then one panel per task: thin lines per seed, thick the mean
over seeds) and ``budget_curves.json`` (every point, and per budget which method is ahead on
how many tasks, a tie being within ``--tie``).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import defaultdict
from pathlib import Path
from typing import Any

from skillgraph.errors import SkillgraphError
from skillgraph.jsonfile import read_json
from skillgraph.skill_ids import EVAL_TASKS

TIE = 0.05  # the tie: two task scores within this are equal


def read_point(method: str, seed: str, interactions: str, folder: Path) -> dict[str, Any]:
    """One point: the per-task mean skills completed of ``folder/results.json``."""
    try:
        n, s = int(interactions), int(seed)
    except ValueError as exc:
        raise SkillgraphError(f"--point {method} {seed} {interactions} {folder}: seed and interactions are "
                              f"integers") from exc
    result = read_json(folder / "results.json", "evaluation result", SkillgraphError)
    per_task = result.get("per_task", {})
    missing = [t for t in EVAL_TASKS if t not in per_task]
    if missing:
        raise SkillgraphError(f"{folder / 'results.json'}: no result for tasks {missing} (evaluate the eight "
                              f"four-skill tasks)")
    tasks = {t: float(per_task[t]["mean_completed"]) for t in EVAL_TASKS}
    return {"method": method, "seed": s, "interactions": n, "results": str(folder), "tasks": tasks,
            "mean": sum(tasks.values()) / len(tasks)}


def over_seeds(points: list[dict[str, Any]]) -> dict[str, dict[int, dict[str, float]]]:
    """{method: {interactions: {task or "mean": the mean over that budget's seeds}}}, the methods in
    the order of their first point (the first two are the ones ``ahead_counts`` compares)."""
    groups: dict[tuple[str, int], list[dict[str, Any]]] = defaultdict(list)
    for p in points:
        groups[(p["method"], p["interactions"])].append(p)
    order = list(dict.fromkeys(p["method"] for p in points))
    out: dict[str, dict[int, dict[str, float]]] = {}
    for (method, n), group in sorted(groups.items(), key=lambda kv: (order.index(kv[0][0]), kv[0][1])):
        cell = {t: sum(p["tasks"][t] for p in group) / len(group) for t in EVAL_TASKS}
        cell["mean"] = sum(cell[t] for t in EVAL_TASKS) / len(EVAL_TASKS)
        out.setdefault(method, {})[n] = cell
    return out


def ahead_counts(means: dict[str, dict[int, dict[str, float]]], tie: float = TIE) -> list[dict[str, Any]]:
    """For each budget both of the first two methods have: on how many tasks each is strictly ahead."""
    if len(means) < 2:
        return []
    a, b = list(means)[:2]
    rows = []
    for n in sorted(set(means[a]) & set(means[b])):
        diff = {t: means[a][n][t] - means[b][n][t] for t in EVAL_TASKS}
        rows.append({"interactions": n, f"{a} ahead": sum(d > tie for d in diff.values()),
                     f"{b} ahead": sum(d < -tie for d in diff.values()),
                     "ties": sum(abs(d) <= tie for d in diff.values()), "difference": diff})
    return rows


def plot(points: list[dict[str, Any]], means: dict[str, dict[int, dict[str, float]]], out: Path,
         baseline: dict[str, Any] | None = None) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = ["mean", *EVAL_TASKS]
    fig, axes = plt.subplots(3, 3, figsize=(10, 8), sharex=True)
    colours = dict(zip(means, plt.rcParams["axes.prop_cycle"].by_key()["color"], strict=False))
    for ax, panel in zip(axes.flat, panels, strict=True):
        for method, by_n in means.items():
            seeds = sorted({p["seed"] for p in points if p["method"] == method})
            for s in seeds:
                mine = sorted((p["interactions"], p["mean"] if panel == "mean" else p["tasks"][panel])
                              for p in points if p["method"] == method and p["seed"] == s)
                ax.plot([x / 1e3 for x, _ in mine], [y for _, y in mine], color=colours[method], lw=0.8,
                        alpha=0.45, marker=".")
            ns = sorted(by_n)
            ax.plot([n / 1e3 for n in ns], [by_n[n][panel] for n in ns], color=colours[method], lw=2.2,
                    marker="o", label=f"{method} (mean of {len(seeds)} seeds)")
        if baseline is not None:  # an unrefined policy: no budget, one level
            ax.axhline(baseline["mean"] if panel == "mean" else baseline["tasks"][panel], color="0.4", ls="--",
                       lw=1.2, label=f"{baseline['method']} (no training)")
        ax.set_title("mean of the 8 four-skill tasks" if panel == "mean" else panel, fontsize=9)
        ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("SSP interactions (thousands)")
    for ax in axes[:, 0]:
        ax.set_ylabel("skills completed")
    axes.flat[0].legend(fontsize=7, loc="lower right")
    fig.suptitle("Skills completed against the SSP budget (thin: one training seed)")
    fig.tight_layout()
    path = out / "budget_curves.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m skillgraph_cli.budget_curves", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--point", nargs=4, action="append", required=True,
                    metavar=("METHOD", "SEED", "INTERACTIONS", "DIR"), help="one evaluated agent (repeat)")
    ap.add_argument("--baseline", nargs=2, metavar=("NAME", "DIR"), default=None,
                    help="an untrained policy's result (e.g. N-GMM), drawn as a dashed level")
    ap.add_argument("--out", type=Path, required=True, help="folder for budget_curves.png and .json")
    ap.add_argument("--tie", type=float, default=TIE, help=f"task scores within this are a tie (default {TIE})")
    args = ap.parse_args(argv)
    try:
        points = [read_point(m, s, n, Path(d)) for m, s, n, d in args.point]
        base = read_point(args.baseline[0], "0", "0", Path(args.baseline[1])) if args.baseline else None
    except SkillgraphError as exc:
        print(f"budget_curves: {exc}", file=sys.stderr)
        return 2
    means = over_seeds(points)
    args.out.mkdir(parents=True, exist_ok=True)
    summary = {"points": points, "over_seeds": {m: {str(n): v for n, v in by.items()} for m, by in means.items()},
               "ahead": ahead_counts(means, args.tie), "tie": args.tie, "baseline": base}
    (args.out / "budget_curves.json").write_text(json.dumps(summary, indent=1) + "\n")
    print(f"written: {plot(points, means, args.out, base)}, {args.out / 'budget_curves.json'}")
    for row in summary["ahead"]:
        print(json.dumps({k: v for k, v in row.items() if k != "difference"}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
