"""Plots of evaluation results (matplotlib, headless). Input: the JSON dicts the
evaluation writes, one per policy, so several policies share one figure."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # headless: no display on robots and CI
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def _grouped_bars(ax, groups: list[str], series: dict[str, tuple[list[float], list[float]]], ylabel: str,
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


def _label(result: dict) -> str:
    """A result's name in a legend: its label (e.g. "sac-n-gmm-no-quat") or its policy."""
    return result.get("label") or result["policy"]


def plot_tasks(results: list[dict], out: Path, title: str = "Average number of skills completed per task") -> Path:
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


def plot_skills(results: list[dict], out: Path, title: str = "Per-skill success from random SSP starts") -> Path:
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
