"""Plots of evaluation results (matplotlib, headless). Input: the JSON dicts the
evaluation writes, one per policy, so several policies share one figure."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")  # headless: no display on robots and CI
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.axes import Axes  # noqa: E402
from matplotlib.image import AxesImage  # noqa: E402

from skillgraph.skill_ids import SKILL_IDS  # noqa: E402


def _grouped_bars(ax: Axes, groups: list[str], series: dict[str, tuple[list[float], list[float]]], ylabel: str,
                  ylim: float | None) -> None:
    n = max(len(series), 1)
    width = 0.8 / n
    x = np.arange(len(groups))
    for i, (name, (values, errors)) in enumerate(series.items()):
        ax.bar(x + (i - (n - 1) / 2) * width, values, width, yerr=errors, capsize=3, label=name)
    ax.set_xticks(x, groups)
    ax.set_ylabel(ylabel)
    if ylim is not None:
        ax.set_ylim(0, ylim)
    ax.grid(axis="y", alpha=0.3)
    ax.legend(loc="upper right", fontsize=8)


def _label(result: dict[str, Any]) -> str:
    """A result's name in a legend: its label (e.g. "sac-n-gmm-no-quat") or its policy."""
    label: str = result.get("label") or result["policy"]
    return label


def plot_tasks(results: list[dict[str, Any]], out: Path,
               title: str = "Average number of skills completed per task") -> Path:
    """Figure 4 style: per task, the mean number of skills completed (error bar: std over seeds)."""
    # The tasks every result has (evaluations may cover different sets), in the first's order.
    tasks = [t for t in results[0]["per_task"] if all(t in r["per_task"] for r in results)]
    series = {}
    for r in results:
        means = [r["per_task"][t]["mean_completed"] for t in tasks]
        stds = [r["per_task"][t]["std_over_seeds"] for t in tasks]
        series[_label(r)] = (means, stds)
    longest = max(len(t.replace("'", "")) for t in tasks)
    fig, ax = plt.subplots(figsize=(max(6.0, 0.9 * len(tasks) + 2), 3.6))
    _grouped_bars(ax, tasks, series, "skills completed", ylim=longest + 0.2)
    ax.set_title(title)
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


def plot_skills(results: list[dict[str, Any]], out: Path,
                title: str = "Per-skill success from random SSP starts") -> Path:
    skills = list(results[0]["per_skill"].keys())
    series = {_label(r): ([100.0 * r["per_skill"][s]["success_rate"] for s in skills], [0.0] * len(skills))
              for r in results}
    fig, ax = plt.subplots(figsize=(6.5, 3.4))
    _grouped_bars(ax, skills, series, "success (%)", ylim=105)
    ax.set_title(title)
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


def _heat_panel(ax: Axes, skills: list[str], pairs: dict[str, dict[str, Any]], rate_key: str, successes_key: str,
                title: str) -> AxesImage:
    """One 7x7 panel: rows = first skill X, columns = next skill Y, cells = Y's success (%)."""
    grid = np.full((len(skills), len(skills)), np.nan)
    for i, x in enumerate(skills):
        for j, y in enumerate(skills):
            p = pairs.get(f"{x}>{y}")
            if i == j or p is None:
                continue
            if p[rate_key] is not None:
                grid[i, j] = 100.0 * p[rate_key]
            text = f"{p[successes_key]}/{p['feasible']}" if p["feasible"] else "no\nstart"
            ax.text(j, i, text, ha="center", va="center", fontsize=7)
    # Grey: the diagonal, unmeasured pairs and pairs with no feasible start.
    cmap = plt.get_cmap("RdYlGn").with_extremes(bad="#dddddd")
    image = ax.imshow(np.ma.masked_invalid(grid), cmap=cmap, vmin=0.0, vmax=100.0)
    ax.set_xticks(range(len(skills)), skills)
    ax.set_yticks(range(len(skills)), skills)
    ax.set_xlabel("next skill Y")
    ax.set_ylabel("first skill X (raw GMM)")
    ax.set_title(title, fontsize=10)
    return image


def plot_transitions(result: dict[str, Any], out: Path, skills: list[str] | None = None) -> Path:
    """The transition matrix as a heatmap: Y's success rate (%) when Y starts where X left the
    world, with successes/feasible starts in each cell; left the policy, right the scripted
    expert on the same starts (the ceiling). ``result``: the dict ``transitions.json`` holds
    (``pairs`` keyed ``"X>Y"``, ``label`` or ``policy``, ``params.seed_sets``)."""
    pairs = result["pairs"]
    if skills is None:  # the skills the pairs name, in the order of SKILL_IDS
        named = {s for p in pairs.values() for s in (p["prev"], p["skill"])}
        skills = [s for s in SKILL_IDS if s in named]
    name = _label(result)
    fig, axes = plt.subplots(1, 2, figsize=(11.0, 4.9), layout="constrained")
    _heat_panel(axes[0], skills, pairs, "policy_rate", "policy_successes", f"{name}: Y's success")
    image = _heat_panel(axes[1], skills, pairs, "expert_rate", "expert_successes",
                        "scripted expert on the same starts (ceiling)")
    fig.colorbar(image, ax=list(axes), shrink=0.8, label="success (%)")
    params = result.get("params", {})
    seed_sets = params.get("seed_sets", [])
    seeds = ("seed set " if len(seed_sets) == 1 else "seed sets ") + ", ".join(str(s) for s in seed_sets)
    trials = f", {params['transition_trials']} starts per pair and seed set" if "transition_trials" in params else ""
    fig.suptitle(f"Y started where X left the world: {name}, {seeds}{trials}")
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


CURVE_WINDOW = 50  # episodes in a training curve's moving mean (as the summary's success_rate_last_50)


def trailing_mean(values: Sequence[float], window: int = CURVE_WINDOW) -> np.ndarray:
    """The mean of each value and the up to ``window - 1`` before it: one point per value.

    A mean over full windows only leaves one point for a run of ``window`` episodes or fewer
    (a blank curve); here the first points average what there is so far.
    """
    v = np.asarray(values, float)
    sums = np.cumsum(np.concatenate([[0.0], v]))
    ends = np.arange(1, v.size + 1)
    starts = np.maximum(ends - window, 0)
    means: np.ndarray = (sums[ends] - sums[starts]) / (ends - starts)
    return means


def plot_success_curve(successes: list[bool], out: Path, window: int = CURVE_WINDOW) -> Path:
    """``out``: the success of each finished episode (in finishing order) as its trailing mean."""
    fig, ax = plt.subplots(figsize=(6, 3))
    if successes:
        # markers while there are few points: a single episode is a dot, not an invisible line
        ax.plot(np.arange(1, len(successes) + 1), trailing_mean(successes, window),
                marker="o" if len(successes) < window else None, markersize=3)
    ax.set_xlabel("episode")
    ax.set_ylabel(f"success (moving mean of {window})")
    ax.set_ylim(0, 1)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
