"""Compare SAC-Q, SAC-U and main-only runs: learning curves per intention, final success.

    python -m skillgraph_cli.sacq_report recordings/train/sacq --out recordings/eval/sac-q
    python -m skillgraph_cli.sacq_report --compare "0 demos=recordings/train/sacq" \
        "100 demos=recordings/train/sacq_demos/d100" --method sac-q --out recordings/eval/sac-q-demos

Reads every ``<method>-s<seed>/eval.csv`` under the folder (written by ``skillgraph-train
sac-q``, also while a run is still going), plots the success rate of each intention's own
head against environment actions -- mean over seeds, the band spans the seeds; for the
gear assembly also each part's rate of being placed at the end (``eval_parts.csv``) -- and
writes ``results.json`` (per method and seed: last evaluation, actions, wall time, the
first evaluation where each intention reached 80 %) and ``curves.png``.

``--compare LABEL=FOLDER ...`` puts one method's runs from several folders (e.g. trained
with 0, 20 or 100 expert episodes mixed in, or with expert bags of different epsilon) on
one plot per intention: ``compare.png`` and ``compare.json``.
"""

from __future__ import annotations

import argparse
import csv
import json
import re
import sys
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from skillgraph.errors import SkillgraphError
from skillgraph.seeding import versions
from skillgraph.wire.intentions import INTENTIONS

RUN_NAME = re.compile(r"^(sac-q|sac-u|main-only)-s(\d+)$")
METHOD_COLOURS = {"sac-q": "tab:blue", "sac-u": "tab:orange", "main-only": "tab:gray"}


def read_runs(folder: Path) -> dict[str, dict[int, dict]]:
    """{method: {seed: {"curve": {intention: [(actions, success)]}, "log": [...], "summary": {...}}}}."""
    runs: dict[str, dict[int, dict]] = defaultdict(dict)
    for d in sorted(p for p in Path(folder).iterdir() if p.is_dir()):
        m = RUN_NAME.match(d.name)
        if not m or not (d / "eval.csv").is_file():
            continue
        curve: dict[str, list[tuple[int, float]]] = defaultdict(list)
        with open(d / "eval.csv", newline="") as f:
            for row in csv.DictReader(f):
                curve[row["intention"]].append((int(row["env_steps"]), float(row["success_rate"])))
        if (d / "eval_parts.csv").is_file():  # the assembly: each part placed at the end of the main head's episodes
            with open(d / "eval_parts.csv", newline="") as f:
                for row in csv.DictReader(f):
                    curve[f"{row['part']} placed ({row['intention']})"].append(
                        (int(row["env_steps"]), float(row["placed_at_end_rate"])))
        wall, fired = 0.0, {}
        if (d / "log.csv").is_file():
            with open(d / "log.csv", newline="") as f:
                rows = list(csv.DictReader(f))
            wall = float(rows[-1]["wall_s"]) if rows else 0.0
            fired = training_rewards(rows)
        summary = json.loads((d / "summary.json").read_text()) if (d / "summary.json").is_file() else None
        runs[m.group(1)][int(m.group(2))] = {"curve": dict(curve), "wall_s": wall, "summary": summary,
                                             "training_rewards": fired}
    if not runs:
        raise SkillgraphError(f"{folder}: no <method>-s<seed>/eval.csv runs under it")
    return runs


def training_rewards(rows: list[dict]) -> dict[str, dict]:
    """Per intention, from a run's log.csv (one row per training episode, whatever intention
    acted): the actions at the end of the first episode in which its reward fired, and the
    number of episodes in which it fired -- when the first stack happened, and how rare the
    rewards on the way are."""
    out = {}
    for key in (k for k in (rows[0] if rows else {}) if k.startswith("return_")):
        hits = [int(r["env_steps"]) for r in rows if float(r[key]) > 0]
        out[key[len("return_"):]] = {"first_fired_at_actions": hits[0] if hits else None,
                                     "episodes_fired": len(hits), "episodes": len(rows)}
    return out


def summarise(runs: dict[str, dict[int, dict]], threshold: float = 0.8) -> dict:
    out: dict = {}
    for method, seeds in runs.items():
        out[method] = {}
        for seed, run in seeds.items():
            last = {k: v[-1][1] for k, v in run["curve"].items()}
            first = {k: next((s for s, r in v if r >= threshold), None) for k, v in run["curve"].items()}
            actions = max((v[-1][0] for v in run["curve"].values()), default=0)
            out[method][str(seed)] = {"last_eval_actions": actions, "last_success": last,
                                      f"first_actions_at_{int(threshold * 100)}pct": first,
                                      "wall_s": run["wall_s"], "finished": run["summary"] is not None,
                                      "training_rewards": run.get("training_rewards", {})}
    return out


def plot(runs: dict[str, dict[int, dict]], path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    seen = {k for seeds in runs.values() for r in seeds.values() for k in r["curve"]}
    intentions = [k for k in INTENTIONS if k in seen] + sorted(seen - set(INTENTIONS))
    fig, axes = plt.subplots(1, len(intentions), figsize=(3.2 * len(intentions), 3.0), sharey=True)
    for ax, name in zip(np.atleast_1d(axes), intentions, strict=True):
        for method, seeds in runs.items():
            curves = [r["curve"][name] for r in seeds.values() if name in r["curve"]]
            if not curves:
                continue
            n = min(len(c) for c in curves)  # seeds still running: their common prefix
            x = np.array([s for s, _ in curves[0][:n]])
            y = np.array([[v for _, v in c[:n]] for c in curves])
            ax.plot(x, y.mean(0), color=METHOD_COLOURS.get(method), label=f"{method} ({len(curves)} seeds)")
            ax.fill_between(x, y.min(0), y.max(0), color=METHOD_COLOURS.get(method), alpha=0.2)
        ax.set_title(name)
        ax.set_xlabel("environment actions")
        ax.set_ylim(-0.02, 1.02)
        ax.grid(alpha=0.3)
    np.atleast_1d(axes)[0].set_ylabel("success rate (own head)")
    labels: dict[str, object] = {}  # one legend for all panels: main-only appears on the main panel only
    for ax in np.atleast_1d(axes):
        for handle, label in zip(*ax.get_legend_handles_labels(), strict=True):
            labels.setdefault(label, handle)
    np.atleast_1d(axes)[0].legend(list(labels.values()), list(labels), fontsize=7, loc="upper left")
    fig.suptitle("Success of each intention's own head vs actions (band: min-max over seeds)", fontsize=9)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def compare(settings: dict[str, dict[str, dict[int, dict]]], method: str, out: Path) -> dict:
    """One method's curves from several folders (``settings``: label -> runs), one panel per
    intention: mean over seeds, band min-max. Writes ``compare.png``; returns the summary."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    chosen = {label: runs[method] for label, runs in settings.items() if method in runs}
    if not chosen:
        raise SkillgraphError(f"no {method} runs in any of {', '.join(settings)}")
    seen = {k for seeds in chosen.values() for r in seeds.values() for k in r["curve"]}
    intentions = [k for k in INTENTIONS if k in seen]
    fig, axes = plt.subplots(1, len(intentions), figsize=(3.2 * len(intentions), 3.0), sharey=True)
    colours = plt.get_cmap("viridis")(np.linspace(0.0, 0.85, len(chosen)))
    for ax, name in zip(np.atleast_1d(axes), intentions, strict=True):
        for colour, (label, seeds) in zip(colours, chosen.items(), strict=True):
            curves = [r["curve"][name] for r in seeds.values() if name in r["curve"]]
            n = min(len(c) for c in curves)
            x = np.array([s for s, _ in curves[0][:n]])
            y = np.array([[v for _, v in c[:n]] for c in curves])
            ax.plot(x, y.mean(0), color=colour, label=f"{label} ({len(curves)} seed{'s' * (len(curves) > 1)})")
            ax.fill_between(x, y.min(0), y.max(0), color=colour, alpha=0.2)
        ax.set_title(name)
        ax.set_xlabel("environment actions")
        ax.set_ylim(-0.02, 1.02)
        ax.grid(alpha=0.3)
    np.atleast_1d(axes)[0].set_ylabel("success rate (own head)")
    np.atleast_1d(axes)[0].legend(fontsize=7, loc="upper left")
    fig.suptitle(f"{method}: success of each intention vs actions (band: min-max over seeds)", fontsize=9)
    fig.tight_layout()
    out.mkdir(parents=True, exist_ok=True)
    fig.savefig(out / "compare.png", dpi=110)
    plt.close(fig)
    return {label: summarise({method: seeds})[method] for label, seeds in chosen.items()}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m skillgraph_cli.sacq_report", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("folder", type=Path, nargs="?", help="folder of <method>-s<seed> training runs")
    p.add_argument("--compare", nargs="+", metavar="LABEL=FOLDER", default=None,
                   help="compare one method's runs from several folders (see --method)")
    p.add_argument("--method", default="sac-q", help="with --compare: the method to compare (default sac-q)")
    p.add_argument("--out", type=Path, default=Path("recordings/eval/sac-q"), help="where results.json/curves.png go")
    args = p.parse_args(argv)
    if (args.folder is None) == (args.compare is None):
        p.error("give either a folder of runs or --compare LABEL=FOLDER ...")
    try:
        if args.compare is not None:
            settings = {}
            for item in args.compare:
                label, sep, folder = item.partition("=")
                if not sep or not label or not folder:
                    raise SkillgraphError(f"--compare takes LABEL=FOLDER, got {item!r}")
                settings[label] = read_runs(Path(folder))
            summary = compare(settings, args.method, args.out)
            (args.out / "compare.json").write_text(json.dumps(
                {"method": args.method, "settings": {k: str(v) for k, v in
                                                     (i.partition("=")[::2] for i in args.compare)},
                 "runs": summary, "versions": versions()}, indent=1) + "\n")
            print(f"written: {args.out / 'compare.json'}, {args.out / 'compare.png'}")
            return 0
        runs = read_runs(args.folder)
    except (SkillgraphError, OSError, ValueError, KeyError) as exc:
        print(f"sacq_report: error: {exc}", file=sys.stderr)
        return 2
    result: dict[str, Any] = {"runs": summarise(runs), "source": str(args.folder), "versions": versions()}
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "results.json").write_text(json.dumps(result, indent=1) + "\n")
    plot(runs, args.out / "curves.png")
    for method, seeds in result["runs"].items():
        for seed, r in seeds.items():
            print(f"{method:<10} seed {seed}: {r['last_eval_actions']:>7} actions  "
                  + "  ".join(f"{k} {v:.2f}" for k, v in r["last_success"].items()))
    print(f"written: {args.out / 'results.json'}, {args.out / 'curves.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
