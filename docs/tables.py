"""The results pages' numbers, built from or checked against the committed result JSON, so no
number in them can drift from its file.

    python docs/tables.py            # check: exit 1 naming each page and table or quote that differs
    python docs/tables.py --write    # rewrite every table between its markers

Two mechanisms, both run by tests/unit/test_docs.py:

* **Tables.** A table sits in a page between ``<!-- table: NAME -->`` and ``<!-- end table -->``;
  NAME is a function below (``TABLES``), which reads the JSON and returns the block's markdown
  lines (the table, and where a sentence is mostly numbers, that sentence too). ``--write``
  rebuilds every block; the check fails when a page's block differs from what its function builds.
* **Quotes.** A number in prose is a ``Quote`` in ``QUOTES``: the page, the text as it stands
  there with ``{}`` where the number goes, the JSON it comes from (``file#key/path``; a file
  alone hands its whole document to ``fmt``) and how the page writes it. The check fails when
  the page does not contain the text with the formatted value in it (runs of whitespace count as
  one space, so a quote holds wherever the page's lines break; a ``.csv`` source is its rows). A source
  ``git:COMMIT:file#key`` is a result file as committed then (an earlier run the page cites by
  its commit); those are checked where the git history is there, skipped otherwise.
"""

from __future__ import annotations

import argparse
import csv
import gzip
import json
import math
import re
import subprocess
import sys
import textwrap
from collections.abc import Callable, Iterable
from functools import cache
from pathlib import Path
from typing import Any, NamedTuple

REPO = Path(__file__).resolve().parents[1]
RESULTS_PAGES = ("docs/tabletop.md", "docs/stacking.md", "docs/assembly.md", "docs/benchmarks.md",
                 "docs/scaling.md", "docs/graph.md", "docs/kitchen.md", "README.md")
SKILLS = ("A", "B", "C", "D", "A'", "B'", "C'")
FOUR_SKILL_TASKS = ("ABCD", "BACD", "CBAD", "DCBA", "ACBD", "BADC", "CADB", "DACB")
SEVEN_SKILL_TASKS = ("ABCDA'B'C'", "DCBAC'B'A'")
PARTS = ("spacer_a", "gear_a", "spacer_b", "gear_b", "spacer_c", "gear_c")
WRAP: dict[str, Any] = {"width": 96, "break_long_words": False, "break_on_hyphens": False}
MARKER = re.compile(r"<!-- table: (?P<name>[a-z0-9_]+) -->\n(?P<body>.*?)<!-- end table -->", re.S)


class HistoryMissing(Exception):
    """A ``git:`` source whose commit is not in this clone (shallow or no .git)."""


@cache
def _json(relative: str) -> Any:
    """A committed result file, ``relative`` to the repository root (a .csv: its rows as dicts)."""
    path = REPO / relative
    if path.suffix == ".csv":
        with path.open(newline="") as f:
            return list(csv.DictReader(f))
    return json.loads(path.read_text())


@cache
def _json_at(commit: str, relative: str) -> Any:
    """A result file as it was committed in ``commit`` (an earlier run the page cites)."""
    try:
        out = subprocess.run(["git", "-C", str(REPO), "show", f"{commit}:{relative}"],
                             capture_output=True, text=True, check=False, timeout=30)
    except (OSError, subprocess.SubprocessError) as e:
        raise HistoryMissing(f"git show {commit}:{relative}: {e}") from e
    if out.returncode != 0:
        raise HistoryMissing(f"git show {commit}:{relative}: {out.stderr.strip()}")
    return json.loads(out.stdout)


def value(source: str) -> Any:
    """``file#key/path`` (or ``git:COMMIT:file#key/path``) -> the value; no ``#``: the document."""
    file, _, keys = source.partition("#")
    if file.startswith("git:"):
        _, commit, path = file.split(":", 2)
        node = _json_at(commit, path)
    else:
        node = _json(file)
    for key in keys.split("/") if keys else ():
        node = node[int(key)] if isinstance(node, list) else node[key]
    return node


# --- formatting, as the pages write numbers ---------------------------------------------------

def _n(x: float) -> str:
    """An integer with thousands separators, halves rounded up: 31,250; 1828.5 -> 1,829."""
    return f"{math.floor(x + 0.5):,}"


def _f2(x: float) -> str:
    """Two decimals, halves rounded up (a mean of two-decimal values such as 1.365 -> 1.37)."""
    return f"{math.floor(x * 100 + 0.5 + 1e-9) / 100:.2f}"


def _pct(successes: int, n: int) -> str:
    """``90 %``; one decimal where a whole number would round up to 100 % or down to 0 %."""
    p = 100 * successes / n
    whole = f"{p:.0f}"
    if (whole == "100" and successes != n) or (whole == "0" and successes):
        return f"{p:.1f} %"
    return f"{whole} %"


def _frac(successes: int, n: int) -> str:
    return f"{successes}/{n} ({_pct(successes, n)})"


def _mean_std(task: dict[str, Any]) -> str:
    return f"{task['mean_completed']:.2f} ({task['std_over_seeds']:.2f})"


def _min(seconds: float, digits: int = 1) -> str:
    return f"{seconds / 60:.{digits}f} min"


def _range(values: Iterable[float], fmt: str = "{:.2f}") -> str:
    """``lo-hi`` of the values as formatted (one value if they format alike)."""
    vs = sorted(values)
    lo, hi = fmt.format(vs[0]), fmt.format(vs[-1])
    return lo if lo == hi else f"{lo}-{hi}"


def _row(*cells: object) -> str:
    return "|" + "".join(f" {c} |" if str(c) else " |" for c in cells)


def _header(*cells: str) -> list[str]:
    return [_row(*cells), "|" + "---|" * len(cells)]


def _beats(a: float, b: float) -> str:
    a, b = round(a, 2), round(b, 2)
    return "yes" if a > b else "tie" if a == b else "**no**"


# --- docs/tabletop.md -------------------------------------------------------------------------

EVAL = "recordings/eval"


def _eval(name: str) -> Any:
    return _json(f"{EVAL}/{name}/results.json")


def ngmm_skills() -> list[str]:
    """N-GMM (K = 4 skills) per skill from SSP starts: recordings/eval/n-gmm/results.json."""
    per_skill = _eval("n-gmm")["per_skill"]
    return [*_header("skill", "success"),
            *(_row(s, _frac(per_skill[s]["successes"], per_skill[s]["trials"])) for s in SKILLS)]


def _first_failures(task: dict[str, Any]) -> str:
    counts = sorted(task["first_failure"].items(), key=lambda kv: -kv[1])   # stable: ties in file order
    return ", ".join(f"{skill}: {n}" for skill, n in counts)


def ngmm_tasks() -> list[str]:
    """N-GMM (K = 4 skills) per task: recordings/eval/n-gmm/results.json."""
    per_task = _eval("n-gmm")["per_task"]
    lines = _header("task", "mean", "std over seeds", "per-seed means", "which skill broke the chain (count)")
    for t in FOUR_SKILL_TASKS:
        task = per_task[t]
        lines.append(_row(t, f"{task['mean_completed']:.2f}", f"{task['std_over_seeds']:.2f}",
                          ", ".join(f"{m:.2f}" for m in task["per_seed_mean"]), _first_failures(task)))
    return lines


def gmm_bench() -> list[str]:
    """GMR and EM speed against gmr: bench/gmm.json."""
    b = _json("bench/gmm.json")
    q, r = b["median"]["queries_per_s"], b["ratios"]
    by_n = r["batch_ours_over_gmr_by_n"]
    fits, info = b["median"]["fit"], b["fit_info"]
    capped = [s for s in info if info[s]["gmr_hit_iteration_cap"]]
    lines = [*_header("measure", "ours (R^3 x R^3 x S^3)", "gmr (Euclidean, quaternion as 4 numbers)",
                      "ratio ours/gmr"),
             _row("GMR, one query (the executor's step)", f"{_n(q['ours_single'])} q/s",
                  f"{_n(q['gmr_single_best'])} q/s", f"**{r['single_ours_over_gmr_single']:.2f}x**")]
    for n in (100, 1000, 10000):
        ratio = f"{by_n[str(n)]:.2f}x"
        lines.append(_row(f"GMR, batch of {_n(n)}", f"{_n(q[f'ours_batch_{n}'])} q/s",
                          f"{_n(q[f'gmr_batch_{n}'])} q/s", f"**{ratio}**" if n == 1000 else ratio))
    lines += [_row("plain per-sample Python loop of our GMR (one query)", f"{_n(q['loop_single'])} q/s", "",
                   f"ours {r['single_ours_over_loop_single']:.2f}x"),
              "",
              *textwrap.wrap(f"EM fit time per skill (ours converges, "
              f"{_range((i['ours_iterations'] for i in info.values()), '{}')} iterations; gmr stops at its "
              f"{b['params']['gmr_fit']['n_iter']}-iteration cap for {len(capped)} of {len(info)}):", **WRAP),
              "",
              *_header("skill", "ours (s)", "gmr (s)"),
              *(_row(s, f"{f['ours_s']:.2f}", f"{f['gmr_s']:.3f}") for s, f in fits.items()),
              "",
              *textwrap.wrap(f"Goals: our single-query GMR at least as fast as gmr's "
              f"({'met' if b['goals_met']['single_query_at_least_gmr_single'] else '**not** met'}, "
              f"{r['single_ours_over_gmr_single']:.2f}x), batch faster than gmr's batch (met at 1,000 queries, "
              f"{by_n['1000']:.2f}x; {'**not** ' if by_n['10000'] < 1 else ''}at 10,000, {by_n['10000']:.2f}x), "
              f"EM under a second per skill ({'met' if b['goals_met']['em_under_1s_every_skill'] else '**not** met'}, "
              f"at most {max(f['ours_s'] for f in fits.values()):.2f} s). gmr's Euclidean EM is "
              f"~{1 / r['em_gmr_over_ours_median_over_skills']:.1f}x faster per fit (median over the skills); "
              f"it also does less: no Frechet means, no unit quaternions.", **WRAP)]
    return lines


K4_RUNS = {"N-GMM": "n-gmm", "N-SAC-GMM": "n-sac-gmm", "SAC-N-GMM": "sac-n-gmm", "40K decisions": "sac-n-gmm-40k",
           "chained SSP, 20K": "sac-n-gmm-chain", "chained SSP, 40K": "sac-n-gmm-chain40k"}


def k4_tasks() -> list[str]:
    """The K = 4 evaluation per task: recordings/eval/{n-gmm,n-sac-gmm,sac-n-gmm,sac-n-gmm-40k,
    sac-n-gmm-chain,sac-n-gmm-chain40k}/results.json."""
    runs = {label: _eval(name)["per_task"] for label, name in K4_RUNS.items()}
    lines = _header("task", "N-GMM", "N-SAC-GMM", "SAC-N-GMM", "beats N-GMM", "beats N-SAC-GMM", "40K decisions",
                    "chained SSP, 20K", "chained SSP, 40K")
    for t in FOUR_SKILL_TASKS + SEVEN_SKILL_TASKS:
        ours = runs["SAC-N-GMM"][t]["mean_completed"]
        lines.append(_row(t, *(_mean_std(runs[k][t]) for k in ("N-GMM", "N-SAC-GMM", "SAC-N-GMM")),
                          _beats(ours, runs["N-GMM"][t]["mean_completed"]),
                          _beats(ours, runs["N-SAC-GMM"][t]["mean_completed"]),
                          *(_mean_std(runs[k][t]) for k in ("40K decisions", "chained SSP, 20K", "chained SSP, 40K"))))
    return lines


def k4_skills() -> list[str]:
    """The K = 4 evaluation per skill from SSP starts: the same six results.json."""
    runs = {label: _eval(name)["per_skill"] for label, name in K4_RUNS.items()}
    lines = _header("skill", *runs)
    for s in SKILLS:
        lines.append(_row(s, *(_frac(r[s]["successes"], r[s]["trials"]) for r in runs.values())))
    return lines


TRANSITIONS_BEFORE = {"N-GMM": f"{EVAL}/transitions-n-gmm/transitions.json",
                      "SAC-N-GMM": f"{EVAL}/transitions-sac-n-gmm/transitions.json"}
TRANSITIONS_AFTER = {"N-GMM": f"{EVAL}/any-start/transitions-n-gmm/transitions.json",
                     "SAC-N-GMM": f"{EVAL}/any-start/transitions-sac-n-gmm/transitions.json"}


def _rates(file: str, who: str) -> dict[str, tuple[int, int]]:
    """pair -> (successes, feasible starts) of the policy or, ``who="expert"``, of the expert."""
    key = "expert_successes" if who == "expert" else "policy_successes"
    return {p: (v[key], v["feasible"]) for p, v in _json(file)["pairs"].items() if v["feasible"]}


def _transition_counts(rates: dict[str, tuple[int, int]]) -> tuple[int, int, int, int, int]:
    """(pairs below 80 %, below 95 %, at 0 %, successes, feasible starts)."""
    below = [s / n for s, n in rates.values()]
    return (sum(r < 0.8 for r in below), sum(r < 0.95 for r in below), sum(r == 0 for r in below),
            sum(s for s, _ in rates.values()), sum(n for _, n in rates.values()))


def transitions_summary() -> list[str]:
    """Transitions before -> after, summed: recordings/eval/transitions-*/transitions.json (before)
    and recordings/eval/any-start/transitions-*/transitions.json (after)."""
    return _transitions_summary(TRANSITIONS_BEFORE, TRANSITIONS_AFTER)


def _transitions_summary(before_files: dict[str, str], after_files: dict[str, str]) -> list[str]:
    lines = _header("", "pairs below 80 %", "below 95 %", "at 0 %", "Y's successes over all feasible starts")
    rows = {"expert": (_rates(before_files["N-GMM"], "expert"), _rates(after_files["N-GMM"], "expert"))}
    rows |= {who: (_rates(before_files[who], who), _rates(after_files[who], who)) for who in ("N-GMM", "SAC-N-GMM")}
    after_pairs = _json(after_files["N-GMM"])["pairs"]
    extended = _json(after_files["N-GMM"])["params"]["expert_max_steps"]
    limit = _json(after_files["N-GMM"])["params"]["max_steps_per_skill"]
    for who, (before, after) in rows.items():
        b, a = _transition_counts(before), _transition_counts(after)
        bold = (lambda s: f"**{s}**") if who == "SAC-N-GMM" else (lambda s: s)
        cells = [f"{b[i]} -> {bold(a[i])}" for i in range(3)]
        if who == "expert":
            notes = [f"{p} {after[p][0]}/{after[p][1]} within {limit} steps; "
                     f"{after_pairs[p]['expert_successes_extended']}/{after[p][1]} within {extended}"
                     for p in after if after[p][0] / after[p][1] < 0.95]
            cells[1] += f" ({'; '.join(notes)})" if notes else ""
        lines.append(_row(f"{who}, before -> after", *cells,
                          f"{_frac(b[3], b[4])} -> {bold(_frac(a[3], a[4]))}"))
    return lines


def _matrix(who: str, before_files: dict[str, str] = TRANSITIONS_BEFORE,
            after_files: dict[str, str] = TRANSITIONS_AFTER) -> list[str]:
    before, after = _rates(before_files[who], who), _rates(after_files[who], who)
    lines = _header("X \\ Y", *SKILLS)
    for x in SKILLS:
        cells = []
        for y in SKILLS:
            p = f"{x}>{y}"
            cells.append("" if x == y else f"{before[p][0]}/{before[p][1]} -> {after[p][0]}/{after[p][1]}")
        lines.append(_row(f"**{x}**", *cells))
    return lines


def transitions_sac_n_gmm() -> list[str]:
    """SAC-N-GMM's transition matrix, before -> after: the two sac-n-gmm transitions.json."""
    return _matrix("SAC-N-GMM")


def transitions_n_gmm() -> list[str]:
    """N-GMM's transition matrix, before -> after: the two n-gmm transitions.json."""
    return _matrix("N-GMM")


# Entry moves, on the reporting seed sets 100 and 101: without (128 steps) -> with (160 steps).
ENTRY_BEFORE = {"N-GMM": f"{EVAL}/entry/transitions-n-gmm-before/transitions.json",
                "SAC-N-GMM": f"{EVAL}/entry/transitions-sac-n-gmm-before/transitions.json"}
ENTRY_AFTER = {"N-GMM": f"{EVAL}/entry/transitions-n-gmm/transitions.json",
               "SAC-N-GMM": f"{EVAL}/entry/transitions-sac-n-gmm/transitions.json"}


def entry_transitions_summary() -> list[str]:
    """Transitions without -> with entry moves, summed: recordings/eval/entry/transitions-*/transitions.json."""
    return _transitions_summary(ENTRY_BEFORE, ENTRY_AFTER)


def entry_transitions_sac_n_gmm() -> list[str]:
    """SAC-N-GMM's transition matrix without -> with entry moves (reporting sets 100 and 101)."""
    return _matrix("SAC-N-GMM", ENTRY_BEFORE, ENTRY_AFTER)


def entry_transitions_n_gmm() -> list[str]:
    """N-GMM's transition matrix without -> with entry moves (reporting sets 100 and 101)."""
    return _matrix("N-GMM", ENTRY_BEFORE, ENTRY_AFTER)


ENTRY_TASKS = {"N-GMM": "entry/n-gmm", "SAC-N-GMM seed 0 (the shipped agent)": "entry/sac-n-gmm-s0",
               "SAC-N-GMM seed 1 (trained with entry moves)": "entry/sac-n-gmm-entry-s1",
               "SAC-N-GMM seed 2 (trained with entry moves)": "entry/sac-n-gmm-entry-s2"}


def entry_tasks() -> list[str]:
    """Skills completed per task, reporting sets 100 and 101: recordings/eval/entry/*/results.json;
    the last column the SAC-N-GMM training seeds' mean."""
    runs = {name: _eval(folder)["per_task"] for name, folder in ENTRY_TASKS.items()}
    seeds = [r for name, r in runs.items() if name.startswith("SAC-N-GMM")]
    lines = _header("task", *runs, "SAC-N-GMM, mean over the training seeds")
    first = next(iter(runs.values()))
    for task in first:
        over = sum(r[task]["mean_completed"] for r in seeds) / len(seeds)
        lines.append(_row(task, *(_mean_std(r[task]) for r in runs.values()), f"{over:.2f}"))
    means = [sum(r[t]["mean_completed"] for t in FOUR_SKILL_TASKS) / len(FOUR_SKILL_TASKS) for r in runs.values()]
    over = sum(means[list(runs).index(name)] for name in runs if name.startswith("SAC-N-GMM")) / len(seeds)
    lines.append(_row("mean of the 8 four-skill tasks", *(f"{m:.2f}" for m in means), f"{over:.2f}"))
    return lines


BUDGET = "recordings/eval/budget/budget_curves.json"


def budget_tasks() -> list[str]:
    """Per task, each method's mean over its training seeds at each budget, and per budget on how
    many tasks each is strictly ahead (a tie within the file's ``tie``): recordings/eval/budget/
    budget_curves.json (python -m skillgraph_cli.budget_curves)."""
    doc = _json(BUDGET)
    over = doc["over_seeds"]
    cols = [(m, n) for n in sorted({int(n) for by in over.values() for n in by}) for m in over]
    lines = _header("task", *(f"{m}, {n // 1000}K" for m, n in cols))
    for task in (*FOUR_SKILL_TASKS, "mean"):
        lines.append(_row("mean of the 8" if task == "mean" else task,
                          *(f"{over[m][str(n)][task]:.2f}" for m, n in cols)))
    a, b = list(over)[:2]
    at = "; ".join(f"at {row['interactions'] // 1000}K {a} on {row[a + ' ahead']}, {b} on {row[b + ' ahead']}, "
                   f"{row['ties']} ties" for row in doc["ahead"])
    return [*lines, "", *textwrap.wrap(f"Strictly ahead (a tie is within {doc['tie']:g}): {at}.", **WRAP)]


def budget_seeds() -> list[str]:
    """Each training seed's mean over the 8 four-skill tasks at each budget: the same file."""
    points = _json(BUDGET)["points"]
    runs = sorted({(p["method"], p["seed"]) for p in points})
    budgets = sorted({p["interactions"] for p in points})
    mean = {(p["method"], p["seed"], p["interactions"]): p["mean"] for p in points}
    lines = _header("method, training seed", *(f"{n // 1000}K" for n in budgets))
    for m, seed in runs:
        lines.append(_row(f"{m}, seed {seed}", *(f"{mean[(m, seed, n)]:.2f}" if (m, seed, n) in mean else "--"
                                                for n in budgets)))
    return lines


def solver_iterations() -> list[str]:
    """N-GMM success against PyBullet's solver iterations: recordings/eval/physics/solver_iterations.json."""
    runs = _json(f"{EVAL}/physics/solver_iterations.json")["runs"]
    tasks = list(runs[0]["tasks"])
    lines = _header("solver iterations", *SKILLS, *tasks)
    for r in runs:
        lines.append(_row(r["solver_iterations"], *(_of(50)(r["skills"][s]) for s in SKILLS),
                          *(f"{r['tasks'][t]:.2f}" for t in tasks)))
    return lines


def safety_limits() -> list[str]:
    """The safety layer's limits against what the skills command: recordings/eval/safety/limits_on_skills.json."""
    d = _json(f"{EVAL}/safety/limits_on_skills.json")
    lines = _header("policy", "task runs", "mean completed", "lead, max", "path speed, max", "path acceleration, max",
                    "lead/speed/accel limits acted", "workspace clamps")
    for name, r in d["policies"].items():
        acted = sum(r["limit_acted"][k] for k in ("safety_lead", "safety_speed", "safety_accel"))
        lines.append(_row(name, r["task_runs"], f"{r['mean_completed']:.2f}", f"{r['max_seen']['lead_m']:.3f} m",
                          f"{r['max_seen']['speed_m_s']:.2f} m/s", f"{r['max_seen']['accel_m_s2']:.1f} m/s^2",
                          acted, r["limit_acted"]["safety_workspace"]))
    lim = d["limits"]
    lines.append(_row("limit", "", "", f"{lim['max_lead_m']:.3f} m", f"{lim['max_speed_m_s']:.2f} m/s",
                      f"{lim['max_accel_m_s2']:.1f} m/s^2", "", ""))
    return lines


def latency_table() -> list[str]:
    """Skills completed per task against an injected pose-target latency: recordings/eval/latency/latency_table.json."""
    d = _json(f"{EVAL}/latency/latency_table.json")
    tasks = list(next(iter(d["table"].values()))["per_task"])
    lines = _header("target latency", *tasks, "mean", "untrusted runs")
    for latency, r in d["table"].items():
        lines.append(_row(f"{latency} ms", *(f"{r['per_task'][t]:.0f}" for t in tasks), f"{r['mean_completed']:.2f}",
                          f"{r['untrusted']} of {r['runs']}"))
    return lines


def teleop_fit() -> list[str]:
    """Skill D fitted from teleop sessions, and from expert demonstrations: recordings/eval/teleop/teleop_fit.json."""
    d = _json(f"{EVAL}/teleop/teleop_fit.json")
    lo, hi, n = d["held_out_seeds"][0], d["held_out_seeds"][1], d["of"]
    lines = _header("demonstrations of D (seeds 0-5)", "episodes succeeded", "intruder's Twists refused",
                    f"held-out starts {lo}-{hi} solved")
    for r in d["sessions"]:
        lines.append(_row(f"teleop session {r['session'] + 1} (scripted person, real time)",
                          f"{r['episodes_succeeded']}/{r['episodes']}", str(r["intruder_refused"]),
                          f"{r['held_out_solved']}/{n}"))
    lines.append(_row("the scripted expert's own six (lockstep)", "", "", f"{d['expert_six_demos_solved']}/{n}"))
    lines.append(_row("the shipped D (8 SSP + transition demonstrations)", "", "", f"{d['shipped_D_solved']}/{n}"))
    return lines


def server_timeline() -> list[str]:
    """The skill server's action timeline from a client: bench/skill_server_timeline.json."""
    d = _json("bench/skill_server_timeline.json")
    g, c, p = d["goal"], d["cancel"], d["preempt"]
    status = {4: "SUCCEEDED", 5: "CANCELED", 6: "ABORTED"}
    w = g["wall_s"]
    skills = ", ".join(f"{o[0]} from {w[o[0] + '_seen']:.1f} s" for o in g["outcomes"][1:])
    steps = ", ".join(str(o[2]) for o in g["outcomes"])
    return [*_header("goal", "timeline"),
            _row(g["goal"], f"accepted {w['accepted']:.3f} s, first feedback {w['first_feedback']:.3f} s (the world "
                 f"reset in between), {skills}, result {w['result']:.1f} s: {status[g['status']]}, {g['message']} "
                 f"({steps} steps), {g['feedback_msgs']} feedback messages"),
            _row(c["goal"], f"cancel answered {c['wall_s']['cancel_answered']:.3f} s, result "
                 f"{c['wall_s']['result']:.3f} s: {status[c['status']]}; the stop "
                 f"{c['steps_from_last_seen_pose_to_stop']:g} step(s) after the last pose the client had seen, the "
                 f"first held target {c['steps_from_stop_to_first_held_target']:g} step(s) after the stop"),
            _row(p["goals"], f"second accepted {p['wall_s']['second_accepted']:.3f} s, first goal's result "
                 f"{p['wall_s']['first_result']:.3f} s: {status[p['first']['status']]} (\"{p['first']['message']}\"); "
                 f"second goal's first feedback {p['wall_s']['second_first_feedback']:.3f} s, its result "
                 f"{p['wall_s']['second_result']:.1f} s: {status[p['second']['status']]}, {p['second']['message']}")]


def any_start_tasks() -> list[str]:
    """Tabletop: skills completed per task, held-out seed sets 7 and 8, recordings/eval/any-start/."""
    runs = {name: _eval(f"any-start/{name}")["per_task"]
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


def _both_seeds(task: str) -> float:
    return sum(_eval(f"any-start/sac-n-gmm-s{seed}")["per_task"][task]["mean_completed"] for seed in (0, 1)) / 2


def any_start_goals() -> list[str]:
    """The skill-chaining issue's goals: the any-start transitions.json and results.json, the fine-tuning
    results, the shipped agent's training summary and bench/sac.json."""
    expert = _rates(TRANSITIONS_AFTER["N-GMM"], "expert")
    pairs = _json(TRANSITIONS_AFTER["N-GMM"])["pairs"]
    limit = _json(TRANSITIONS_AFTER["N-GMM"])["params"]["max_steps_per_skill"]
    extended = _json(TRANSITIONS_AFTER["N-GMM"])["params"]["expert_max_steps"]
    ngmm, ours = _rates(TRANSITIONS_AFTER["N-GMM"], "N-GMM"), _rates(TRANSITIONS_AFTER["SAC-N-GMM"], "SAC-N-GMM")

    def met(ok: bool, detail: str = "") -> str:
        return "met" + detail if ok else "not met" + detail

    low_expert = [p for p, (k, n) in expert.items() if k / n < 0.95]
    expert_text = f"{len(expert) - len(low_expert)} of {len(expert)}" + "".join(
        f"; {p} {expert[p][0]}/{expert[p][1]} ({_pct(*expert[p])}) within the {limit}-step limit, "
        f"{pairs[p]['expert_successes_extended']}/{expert[p][1]} within {extended}" for p in low_expert)
    ngmm_low = [p for p, (k, n) in ngmm.items() if k / n < 0.8]
    ours_low = [p for p, (k, n) in ours.items() if k / n < 0.95]
    ours_80 = sorted((p for p, (k, n) in ours.items() if k / n < 0.8), key=lambda p: ours[p][0] / ours[p][1])
    both = {t: _both_seeds(t) for t in FOUR_SKILL_TASKS + SEVEN_SKILL_TASKS}
    weak = [t for t in FOUR_SKILL_TASKS if round(both[t], 2) < 3.5]
    seven_ok = [t for t in SEVEN_SKILL_TASKS if round(both[t], 2) >= 6]
    base = {n: _eval(f"any-start/{n}")["per_task"] for n in ("n-gmm", "n-sac-gmm-s0", "sac-n-gmm-s0")}
    lost_ngmm = [t for t in FOUR_SKILL_TASKS if round(both[t], 2) <= round(base["n-gmm"][t]["mean_completed"], 2)]
    nsac = {t: round(base["n-sac-gmm-s0"][t]["mean_completed"], 2) for t in FOUR_SKILL_TASKS}
    beat_nsac = [t for t in FOUR_SKILL_TASKS if round(both[t], 2) > nsac[t]]
    ties = [t for t in FOUR_SKILL_TASKS if round(both[t], 2) == nsac[t]]
    s0 = {t: round(base["sac-n-gmm-s0"][t]["mean_completed"], 2) for t in FOUR_SKILL_TASKS}
    s0_wins = [t for t in FOUR_SKILL_TASKS if s0[t] > nsac[t]]
    s0_losses = [t for t in FOUR_SKILL_TASKS if s0[t] < nsac[t]]
    tuned = {t: round(_eval(f"any-start/finetune-{t}/finetuned")["per_task"][t]["mean_completed"], 2)
             - round(_eval(f"any-start/finetune-{t}/ssp-500k")["per_task"][t]["mean_completed"], 2)
             for t in ("DCBA", "CBAD")}
    trained = _json(f"{EVAL}/any-start/training/sac-n-gmm-any-s0/summary.json")
    floor = _json("bench/sac.json")["projection"]["ssp_over_physics_floor"]
    minutes = trained["elapsed_s"] / 60
    return [*_header("goal", "measured", ""),
            _row("expert >= 95 % on every feasible transition", expert_text,
                 met(not low_expert, f" ({len(low_expert)} pair)" if len(low_expert) == 1 else "")),
            _row("N-GMM >= 80 % on every transition",
                 f"{len(ngmm) - len(ngmm_low)} of {len(ngmm)} ({len(ngmm_low)} below, "
                 f"{sum(ngmm[p][0] == 0 for p in ngmm_low)} of them at 0)", met(not ngmm_low)),
            _row("SAC-N-GMM >= 95 % on every transition",
                 f"{len(ours) - len(ours_low)} of {len(ours)} ({len(ours_80)} below 80 %: "
                 + ", ".join(f"{p} {ours[p][0]}/{ours[p][1]}" for p in ours_80) + ")", met(not ours_low)),
            _row("SAC-N-GMM >= 3.5 of 4 on each of the 8 tasks (2 training seeds)",
                 f"{len(FOUR_SKILL_TASKS) - len(weak)} of {len(FOUR_SKILL_TASKS)} ("
                 + ", ".join(f"{t} {both[t]:.2f}" for t in weak) + ")", met(not weak)),
            _row(">= 6 of 7 on both 7-skill tasks", ", ".join(f"{t} {both[t]:.2f}" for t in SEVEN_SKILL_TASKS),
                 met(len(seven_ok) == 2, "" if len(seven_ok) == 2 else f" ({len(seven_ok)} of 2)")),
            _row("beats N-GMM and N-SAC-GMM on 8 of 8",
                 f"N-GMM: {8 - len(lost_ngmm)} of 8 (not "
                 + ", ".join(f"{t} {both[t]:.2f} vs {base['n-gmm'][t]['mean_completed']:.2f}" for t in lost_ngmm)
                 + f"); N-SAC-GMM (seed 0): {len(beat_nsac)} of 8 (ties on "
                 + ", ".join(f"{t} {nsac[t]:.2f}" for t in ties)
                 + "; seed 0 alone beats it on " + ", ".join(s0_wins) + " and loses "
                 + ", ".join(f"{t} {s0[t]:.2f} vs {nsac[t]:.2f}" for t in s0_losses) + ")",
                 met(not lost_ngmm and len(beat_nsac) == 8)),
            _row("fine-tuning lifts a weak task by >= 0.5", f"DCBA {tuned['DCBA']:+.2f} (CBAD {tuned['CBAD']:+.2f})",
                 "met on the weakest task" if tuned["DCBA"] >= 0.5 else "not met"),
            _row("the shipped agent completes `make demo`'s task 4/4", "4/4 (the README's `make demo` output)", "met"),
            _row("SSP of 500K interactions <= 5 min on 2 cores",
                 f"{minutes:.1f} min measured (shared machine); the recipe's 2-core bound {floor:.1f}x the physics "
                 'floor ("SAC benchmark")', met(minutes <= 5))]


def finetune() -> list[str]:
    """Task fine-tuning: recordings/eval/any-start/finetune-<task>/{ssp-250k,ssp-500k,finetuned}/results.json."""
    lines = _header("task", "SSP 250K (the start)", "SSP 500K (the shipped agent)", "250K SSP + 250K fine-tuning",
                    "fine-tuned vs SSP 500K")
    for t in ("DCBA", "CBAD"):
        start, ssp, tuned = (_eval(f"any-start/finetune-{t}/{run}")["per_task"][t]
                             for run in ("ssp-250k", "ssp-500k", "finetuned"))
        gain = round(tuned["mean_completed"], 2) - round(ssp["mean_completed"], 2)
        won = gain > 0
        tuned_cell = (f"**{tuned['mean_completed']:.2f}** ({tuned['std_over_seeds']:.2f})" if won
                      else _mean_std(tuned))
        lines.append(_row(t, _mean_std(start), _mean_std(ssp), tuned_cell,
                          f"**{gain:+.2f}**" if won else f"{gain:+.2f}"))
    return lines


# --- docs/stacking.md -------------------------------------------------------------------------

DEMOS = f"{EVAL}/sac-q-demos"


def _heldout(agent: str) -> dict[str, Any]:
    for r in _json(f"{DEMOS}/heldout.json")["results"]:
        if r["agent"] == f"recordings/train/sacq_demos/{agent}/agent":
            return r["modes"]
    raise KeyError(f"{DEMOS}/heldout.json: no agent {agent}")


def sacq_demos_runs() -> list[str]:
    """SAC-Q / SAC-U / main-only with expert bags: recordings/eval/sac-q-demos/{results,compare,heldout}.json,
    the shipped agent from policies/sac_q/training_summary.json, the no-demo runs from recordings/eval/sac-q/."""
    shipped = _json("policies/sac_q/training_summary.json")
    runs = _json(f"{DEMOS}/results.json")["runs"]
    compare = _json(f"{DEMOS}/compare.json")["runs"]
    rows = [(m.upper() if m != "main-only" else m, m, s, "d100_eps0.2", runs[m][s])
            for m in ("sac-q", "sac-u", "main-only") for s in ("0", "1")]
    rows += [("SAC-Q, 20 demos", "sac-q", "0", "d20_eps0.2", compare["20 demos, eps 0.2"]["0"]),
             ("SAC-Q, 100 demos with epsilon 0.5", "sac-q", "0", "d100_eps0.5", compare["100 demos, eps 0.5"]["0"])]
    lines = _header("run (100 demos, epsilon 0.2, mix 0.25 unless said)", "seed", "training eval, last (10 sampled)",
                    "**held-out greedy** (100)", "**held-out sampled** (100)", "wall")
    for label, method, seed, demos, run in rows:
        held = _heldout(f"{demos}/{method}-s{seed}")
        greedy, sampled = (f"{held[m]['stack']['success_rate']:.2f}" for m in ("greedy", "sampled"))
        if (method, int(seed), demos) == (shipped["algorithm"], shipped["seed"], "d100_eps0.2"):
            greedy, sampled = f"**{greedy}**", f"**{sampled}**"
        lines.append(_row(label, seed, f"{run['last_success']['stack']:.1f}", greedy, sampled, _min(run["wall_s"])))
    scratch = [r for m in _json(f"{EVAL}/sac-q/results.json")["runs"].values() for r in m.values()]
    full = [r["wall_s"] for r in scratch if r["last_eval_actions"] == 120000]
    lines.append(_row('SAC-Q / SAC-U / main-only, no demos (2026-12-15, "From scratch")', "0, 1",
                      f"{max(r['last_success']['stack'] for r in scratch):.1f}", "-", "-",
                      f"{_range((w / 60 for w in full), '{:.0f}')} min"))
    return lines


INTENTIONS = ("reach", "move", "lift", "hover", "stack")


def sacq_scratch_120k() -> list[str]:
    """SAC-Q from scratch, 120K actions: recordings/eval/sac-q/results.json."""
    runs = _json(f"{EVAL}/sac-q/results.json")["runs"]
    lines = _header("method", "seed", "actions", *INTENTIONS, "wall time")
    for method in ("sac-q", "sac-u", "main-only"):
        for seed, r in runs[method].items():
            heads = [f"{r['last_success'][i]:.1f}" if i in r["last_success"] else "-" for i in INTENTIONS]
            lines.append(_row(method, seed, _n(r["last_eval_actions"]), *heads, _min(r["wall_s"], 0)))
    return lines


def sacq_scratch_1m() -> list[str]:
    """SAC-Q from scratch, 1M actions: recordings/eval/sac-q-scratch-1m/results.json."""
    runs = _json(f"{EVAL}/sac-q-scratch-1m/results.json")["runs"]["sac-q"]
    lines = _header("seed", "reach / move / lift / hover / stack head, last evaluation", "first lift", "first hover",
                    "**first stack**", "episodes with: lift / hover / stack")
    for seed, r in runs.items():
        tr = r["training_rewards"]
        lines.append(_row(seed, " / ".join(f"{r['last_success'][i]:.1f}" for i in INTENTIONS),
                          _n(tr["lift"]["first_fired_at_actions"]), _n(tr["hover"]["first_fired_at_actions"]),
                          f"**{_n(tr['stack']['first_fired_at_actions'])}**",
                          " / ".join(_n(tr[i]["episodes_fired"]) for i in ("lift", "hover", "stack"))))
    return lines


# From scratch with the place intentions (skillgraph/StackPlace-v0) against the 1M run of seed 0.
SCRATCH_PLACE = f"{EVAL}/sac-q-scratch-place/runs/sac-q-s0"
SCRATCH_1M_S0 = f"{EVAL}/sac-q-scratch-1m/runs/sac-q-s0"


def _fired_per_bin(log_gz: str, names: Iterable[str], width: int) -> dict[int, dict[str, float]]:
    """The share of training episodes in which each reward fired, per ``width`` actions."""
    import gzip

    bins: dict[int, list[dict[str, str]]] = {}
    with gzip.open(REPO / log_gz, "rt") as f:
        for r in csv.DictReader(f):
            bins.setdefault(int(r["env_steps"]) // width, []).append(r)
    return {k: {n: sum(float(r[f"return_{n}"]) > 0 for r in rs) / len(rs) for n in names}
            for k, rs in sorted(bins.items())}


def sacq_scratch_place() -> list[str]:
    """Training episodes with each reward, per 100K actions: Stack-v0 (1M run, seed 0) and StackPlace-v0."""
    base = _fired_per_bin(f"{SCRATCH_1M_S0}/log.csv.gz", ("lift", "hover", "stack"), 100_000)
    place = _fired_per_bin(f"{SCRATCH_PLACE}/log.csv.gz",
                           ("lift", "place_over_red", "hover", "release_on_red", "stack"), 100_000)
    lines = _header("actions", "Stack-v0: lift / hover / stack", "StackPlace-v0: lift / place over red / hover / "
                    "release on red / stack")
    for k in sorted(place):
        b = " / ".join(f"{v:.3f}" for v in base[k].values()) if k in base else ""
        lines.append(_row(f"{k * 100}K-{(k + 1) * 100}K", b, " / ".join(f"{v:.3f}" for v in place[k].values())))
    return lines


def sacq_scratch_place_evals() -> list[str]:
    """The StackPlace-v0 run's in-training evaluations of every head (eval.csv)."""
    rows = list(csv.DictReader((REPO / SCRATCH_PLACE / "eval.csv").open()))
    heads = list(dict.fromkeys(r["intention"] for r in rows))
    lines = _header("actions", *heads)
    for step in dict.fromkeys(r["env_steps"] for r in rows):
        got = {r["intention"]: float(r["success_rate"]) for r in rows if r["env_steps"] == step}
        lines.append(_row(_n(int(step)), *(f"{got[h]:.1f}" for h in heads)))
    return lines


# From scratch with the approach intention (StackApproach-v0), and with the cues too, seed 0.
SCRATCH_APPROACH = {"StackApproach-v0": f"{EVAL}/stack-approach/sac-q-s0",
                    "StackApproachCues-v0": f"{EVAL}/stack-approach-cues/sac-q-s0"}
APPROACH_STONES = ("lift", "place_over_red", "low_over_red", "release_on_red", "stack")


def sacq_scratch_approach() -> list[str]:
    """Training episodes with each stepping stone's reward, per 100K actions, of every approach
    run on disk (the runs not yet finished are left out), with StackPlace-v0's for reference."""
    runs = {"StackPlace-v0": _fired_per_bin(f"{SCRATCH_PLACE}/log.csv.gz", APPROACH_STONES[:2] + APPROACH_STONES[3:],
                                            100_000)}
    for name, folder in SCRATCH_APPROACH.items():
        if (REPO / folder / "log.csv.gz").is_file():
            runs[name] = _fired_per_bin(f"{folder}/log.csv.gz", APPROACH_STONES, 100_000)
    lines = _header("actions", *(f"{n}: {' / '.join(next(iter(b.values())).keys())}".replace("_", " ")
                                 for n, b in runs.items()))
    for k in sorted({k for b in runs.values() for k in b}):
        lines.append(_row(f"{k * 100}K-{(k + 1) * 100}K",
                          *(" / ".join(f"{v:.3f}" for v in b[k].values()) if k in b else "" for b in runs.values())))
    return lines


def sacq_scratch_approach_heldout() -> list[str]:
    """The approach runs' held-out stacks (main head, sacq_eval results.json) and their wall time."""
    lines = _header("env", "actions", "wall (min, all parts)", "stacked, greedy", "stacked, sampled",
                    "heads that fire, tuning seeds (sampled)")
    for name, folder in SCRATCH_APPROACH.items():
        if not (REPO / folder / "results.json").is_file():
            continue
        res = json.loads((REPO / folder / "results.json").read_text())
        summary = json.loads((REPO / folder / "training_summary.json").read_text())
        n = res["protocol"]["episodes"]
        modes = res["results"][0]["modes"]
        tuning = json.loads((REPO / folder / "tuning_all_1m.json").read_text())["results"][0]["modes"]["sampled"]
        fired = ", ".join(f"{h} {v['success_rate']:.2f}" for h, v in tuning.items() if v["success_rate"] > 0)
        lines.append(_row(name, _n(summary["env_steps"]), f"{_logged_wall_s(f'{folder}/log.csv.gz') / 60:.0f}",
                          f"{round(modes['greedy']['stack']['success_rate'] * n)}/{n}",
                          f"{round(modes['sampled']['stack']['success_rate'] * n)}/{n}", fired))
    return lines


# --- docs/assembly.md -------------------------------------------------------------------------

LADDER = {"all four (forward and reverse orders)": f"{EVAL}/assembly/ladder/bc-main-s0/summary.json",
          "the two forward-order bags": f"{EVAL}/assembly/ladder/bc-main-forward-s0/summary.json"}
# Variants of the forward-order row, one factor each (the rung's own tables).
LADDER_VARIANTS = {
    "forward, + DAgger 4 x 20 relabelled clone episodes": f"{EVAL}/assembly/ladder/dagger-forward-s0/summary.json",
    "forward, torso 512-512, head 128, 100 epochs": f"{EVAL}/assembly/ladder/bc-forward-wide-s0/summary.json",
}
# Rungs (b) and (c): SAC-Q on one part, then one shaft, each with the forward-order expert bags.
SACQ_LADDER = {
    "(b) spacer a: SAC-Q, mix 0.5, bc-weight 1": f"{EVAL}/assembly/ladder/b-spacer_a-sacq-bc1-s0",
    "(b) spacer a: SAC-Q, mix 0.5 (no demonstration term)": f"{EVAL}/assembly/ladder/b-spacer_a-sacq-s0",
    "(b) spacer a: SAC-Q, mix 0.5, bc-weight 1, Q-filtered": f"{EVAL}/assembly/ladder/b-spacer_a-sacq-bc1qf-s0",
    "(c) shaft a: SAC-Q, mix 0.5, bc-weight 1": f"{EVAL}/assembly/ladder/c-shaft_a-sacq-bc1-s0",
    "(c) shaft a: the same, torso 256-256, head 64": f"{EVAL}/assembly/ladder/c-shaft_a-sacq-bc1-w256-s0",
    "(c) shaft a: 256-256, scheduling period xi 150 (one intention per episode)":
        f"{EVAL}/assembly/ladder/c-shaft_a-sacq-bc1-w256-xi150-s0",
    "(c) shaft a: 256-256, half the episodes started along the expert (--expert-resets 0.5)":
        f"{EVAL}/assembly/ladder/c-shaft_a-sacq-bc1-w256-er05-s0",
    "(c) shaft a: 256-256, batch 64 windows (twice the default)":
        f"{EVAL}/assembly/ladder/c-shaft_a-sacq-bc1-w256-b64-s0",
    "(c) shaft a: per-intention networks (128-128 each, head 32), nothing shared":
        f"{EVAL}/assembly/ladder/c-shaft_a-sacq-bc1-per-intention-s0",
}
# Rung (c) again, 2026-12-24: the demonstration term's weight, twice the budget, the grasp
# intentions and the observation's cues (sim_bridge.assembly.observation), one factor each
# against the 256-256 row above.
SACQ_LADDER_CUES = {
    "(c) shaft a: 256-256, bc-weight 4": f"{EVAL}/assembly/ladder/c-shaft_a-sacq-bc4-w256-s0",
    "(c) shaft a: 256-256, twice the budget (resumed at 60K: the wall time is the second half's)":
        f"{EVAL}/assembly/ladder/c-shaft_a-sacq-bc1-w256-120k-s0",
    "(c) shaft a: 256-256, + grasp intentions (AssemblyShaftAGrasps-v0)":
        f"{EVAL}/assembly/ladder/c-shaft_a-grasps-sacq-bc1-w256-s0",
    "(c) shaft a: 256-256, + the cues (AssemblyShaftACues-v0)":
        f"{EVAL}/assembly/ladder/c-shaft_a-cues-sacq-bc1-w256-s0",
}
# Rung (a) for the cues: the forward-order clone at the SAC-Q agent's width, with and without.
LADDER_CUES = {
    "forward, torso 256-256, head 64": f"{EVAL}/assembly/ladder/bc-forward-w256-s0/summary.json",
    "forward, torso 256-256, head 64, + the 18 cues (--cues)":
        f"{EVAL}/assembly/ladder/bc-forward-cues-w256-s0/summary.json",
    "forward, torso 256-256, head 64, + the 18 cues + 6 over-seat cues (--cues seats)":
        f"{EVAL}/assembly/ladder/bc-forward-seatcues-w256-s0/summary.json",
}
# Starts along the expert's path (skillgraph_cli.sacq_phases): which phase a head fails in.
PHASES = {"(c) shaft a, SAC-Q 256-256": f"{EVAL}/assembly/phases/c-shaft_a-sacq-bc1-w256-s0/phases.json"}


def _eval_episodes(summary: dict[str, Any]) -> int:
    m = re.search(r"--eval-episodes (\d+)", summary["command"])
    if not m:
        raise KeyError("summary.json: the command names no --eval-episodes")
    return int(m[1])


def bc_ladder(rows: dict[str, str] | None = None) -> list[str]:
    """Rung (a), behaviour cloning of the main head: recordings/eval/assembly/ladder/*/summary.json."""
    lines = _header("bags", "episodes (train / val)", "expert steps", "accuracy train / val",
                    "assembled (greedy, sampled)", "placed at the end, greedy (sampled)")
    for label, file in (rows or LADDER).items():
        s = _json(file)
        n = _eval_episodes(s)
        modes = {m: s["evaluation"]["modes"][m]["assemble"] for m in ("greedy", "sampled")}
        placed = [f"{p} {modes['greedy']['placed_at_end'][p]:.2f} ({modes['sampled']['placed_at_end'][p]:.2f})"
                  for p in PARTS if modes["greedy"]["placed_at_end"][p] or modes["sampled"]["placed_at_end"][p]]
        lines.append(_row(label, f"{s['episodes']['train']} / {s['episodes']['validation']}",
                          _n(s["expert_steps"]["train"]),
                          f"{s['train_accuracy'][-1]:.3f} / {s['val_accuracy'][-1]:.3f}",
                          f"{modes['greedy']['successes']}/{n}, {modes['sampled']['successes']}/{n}",
                          ", ".join(placed) or "none"))
    return lines


def bc_ladder_variants() -> list[str]:
    """Rung (a)'s variants of the forward-order clone: one factor each."""
    return bc_ladder(LADDER_VARIANTS)


def bc_ladder_cues() -> list[str]:
    """Rung (a) with and without the observation's cues, at the SAC-Q agent's width."""
    return bc_ladder(LADDER_CUES)


HORIZONTAL = {"forward", "backward", "left", "right"}


def bc_confusions() -> list[str]:
    """Rung (a)'s forward-order clone: its most frequent disagreements on held-out expert steps."""
    s = _json(LADDER["the two forward-order bags"])
    lines = _header("expert's action", "clone's action", "held-out expert steps", "share of them", "kind")
    for c in s["val_confusions"]:
        both = {c["expert"], c["clone"]} <= HORIZONTAL
        kind = ("one horizontal move for another (harmless while both offsets remain)" if both
                else "vertical or gripper for another: loses alignment or the part")
        lines.append(_row(c["expert"], c["clone"], c["steps"], f"{c['share_of_steps']:.3f}", kind))
    return lines


def sacq_phases(files: dict[str, str] | None = None) -> list[str]:
    """The main head (greedy) after k expert actions: what held at the start, what it fired then."""
    lines = _header("agent", "expert actions first", "held at the start (in half the episodes or more)",
                    "fired after it (greedy)",
                    "fired after it (sampled)")
    for label, file in (files or PHASES).items():
        ph = _json(file)
        for g, smp in zip(ph["modes"]["greedy"], ph["modes"]["sampled"], strict=True):
            held = ", ".join(n for n, v in g["held_at_start"].items() if v >= 0.5) or "nothing"
            lines.append(_row(f"{label}, seeds {ph['seeds']}", g["expert_steps"], held,
                              ", ".join(f"{n} {v:.2f}" for n, v in g["fired"].items()),
                              ", ".join(f"{n} {v:.2f}" for n, v in smp["fired"].items())))
    return lines


SCRATCH_DIAGNOSIS = "recordings/eval/sac-q-scratch-place/diagnosis"


def sacq_scratch_phases() -> list[str]:
    """The from-scratch StackPlace run's stack head after k expert actions."""
    return sacq_phases({"StackPlace-v0 seed 0 at 850K, stack head": f"{SCRATCH_DIAGNOSIS}/phases_stack/phases.json"})


def sacq_scratch_chains() -> list[str]:
    """The same agent's heads chained (sacq_eval --schedule): which rewards fired."""
    lines = _header("heads in turn (actions each)", "greedy: fired in the episodes", "sampled: fired in the episodes")
    shown = ("lift", "place_over_red", "hover", "release_on_red", "stack")
    for folder in sorted((REPO / SCRATCH_DIAGNOSIS).glob("chain_*")):
        doc = _json(f"{SCRATCH_DIAGNOSIS}/{folder.name}/results.json")
        run = doc["results"][0]
        cells = [", ".join(f"{n} {run['modes'][m]['fired'][n]:.2f}" for n in shown) for m in ("greedy", "sampled")]
        lines.append(_row(" > ".join(run["schedule"]) + f" ({doc['protocol']['seeds']})", *cells))
    return lines


def sacq_ladder(rows: dict[str, str] | None = None) -> list[str]:
    """Rungs (b) and (c): training_summary.json and the tuning-seed results.json of each run."""
    lines = _header("rung and variant", "actions (wall)", "main head, tuning seeds (greedy, sampled)",
                    "in-training evaluations of the main head (10 episodes each)")
    for label, folder in (rows or SACQ_LADDER).items():
        t = _json(f"{folder}/training_summary.json")
        res = _json(f"{folder}/results.json")
        modes, n = res["results"][0]["modes"], res["protocol"]["episodes"]
        main = t["eval_protocol"]["intentions"][-1]
        g, smp = modes["greedy"][main], modes["sampled"][main]
        rows = list(csv.DictReader((REPO / folder / "eval.csv").open()))
        curve = ", ".join(f"{int(r['env_steps']) // 1000}K {float(r['success_rate']):.1f}"
                          for r in rows if r["intention"] == main)
        lines.append(_row(label, f"{_n(t['env_steps'])} ({t['wall_s'] / 60:.0f} min)",
                          f"{g['successes']}/{n}, {smp['successes']}/{n} ({res['protocol']['seeds']})", curve))
    return lines


# Rung (d), the whole assembly with the cues: each training seed's run, evaluated on held-out seeds.
RUNG_D = {0: f"{EVAL}/assembly/rung-d/sac-q-s0", 1: f"{EVAL}/assembly/rung-d/sac-q-s1"}


def _logged_wall_s(log_gz: str) -> float:
    """A run's wall time over all its resumed parts: each part's log restarts its wall clock."""
    total, last = 0.0, 0.0
    with gzip.open(REPO / log_gz, "rt") as f:
        for r in csv.DictReader(f):
            w = float(r["wall_s"])
            if w < last:
                total += last
            last = w
    return total + last


def _assembled(results: dict[str, Any], mode: str) -> str:
    """Episodes assembled at the end, of a sacq_eval results.json's first agent."""
    r = results["results"][0]["modes"][mode]["assemble"]
    return str(round(r["success_at_end_rate"] * results["protocol"]["episodes"]))


def sacq_assembly_heldout() -> list[str]:
    """Rung (d): held-out in-process results (results.json) and training (training_summary.json, eval.csv)."""
    lines = _header("training seed", "actions (wall)", "assembled at the end, greedy", "assembled at the end, sampled",
                    "each part placed at the end, greedy / sampled", "in-training evaluations (5 sampled episodes)")
    for seed, folder in RUNG_D.items():
        if not (REPO / folder / "results.json").is_file():
            continue
        t, res = _json(f"{folder}/training_summary.json"), _json(f"{folder}/results.json")
        modes, n = res["results"][0]["modes"], res["protocol"]["episodes"]
        g, smp = modes["greedy"]["assemble"], modes["sampled"]["assemble"]
        parts = ", ".join(f"{p} {g['placed_at_end'][p]:.2f} / {smp['placed_at_end'][p]:.2f}"
                          for p in g["placed_at_end"])
        rows = list(csv.DictReader((REPO / folder / "eval.csv").open()))
        curve = ", ".join(f"{int(r['env_steps']) // 1000}K {float(r['success_rate']):.1f}" for r in rows)
        lines.append(_row(seed, f"{_n(t['env_steps'])} ({_logged_wall_s(f'{folder}/log.csv.gz') / 60:.0f} min)",
                          f"{round(g['success_at_end_rate'] * n)}/{n}",
                          f"{round(smp['success_at_end_rate'] * n)}/{n} (seeds {res['protocol']['seeds']})",
                          parts, curve))
    return lines


# The curve against the number of expert episodes: rung (d)'s recipe, training seed 0, 150K actions.
DEMOS_CURVE = {
    20: ("the first 20 of the forward-order bags", f"{EVAL}/assembly/rung-d/sac-q-demos20-s0"),
    50: ("the first 50 of the forward-order bags", f"{EVAL}/assembly/rung-d/sac-q-demos50-s0"),
    100: ("the two forward-order bags", RUNG_D[0]),
    200: ("the four bags, forward and reverse orders", f"{EVAL}/assembly/rung-d/sac-q-demos200-s0"),
}


def sacq_assembly_demos() -> list[str]:
    """Rung (d), training seed 0: held-out assembly against the expert episodes mixed in (the
    points not yet run are left out)."""
    lines = _header("expert episodes", "bags", "actions (wall)", "assembled, greedy", "assembled, sampled",
                    "each part placed, sampled")
    for episodes, (bags, folder) in DEMOS_CURVE.items():
        if not (REPO / folder / "results.json").is_file():
            continue
        t, res = _json(f"{folder}/training_summary.json"), _json(f"{folder}/results.json")
        modes, n = res["results"][0]["modes"], res["protocol"]["episodes"]
        smp = modes["sampled"]["assemble"]
        lines.append(_row(episodes, bags,
                          f"{_n(t['env_steps'])} ({_logged_wall_s(f'{folder}/log.csv.gz') / 60:.0f} min)",
                          f"{round(modes['greedy']['assemble']['success_at_end_rate'] * n)}/{n}",
                          f"{round(smp['success_at_end_rate'] * n)}/{n}",
                          ", ".join(f"{p} {v:.2f}" for p, v in smp["placed_at_end"].items())))
    return lines


def sacq_ladder_cues() -> list[str]:
    """Rung (c), 2026-12-24: one factor each against the 256-256 row of ``sacq_ladder``."""
    return sacq_ladder(SACQ_LADDER_CUES)


# --- docs/benchmarks.md -----------------------------------------------------------------------

def bench_sim() -> list[str]:
    """The simulator against panda-gym: bench/sim.json."""
    b = _json("bench/sim.json")
    m, r = b["median"], b["ratios"]
    return [*_header("measure", "ours", "panda-gym (same run)", "ratio"),
            _row("physics steps/s (Panda + desk, 240 Hz)", _n(m["physics_steps_per_s"]), "", ""),
            _row("control steps/s (IK + 8 substeps)", _n(m["control_steps_per_s"]),
                 f"PandaReach-v3 {_n(m['panda_gym_reach_steps_per_s'])} env steps/s",
                 f"**{r['control_steps_vs_panda_gym_reach']:.2f}x**"),
            _row("", "", f"PandaStack-v3 {_n(m['panda_gym_stack_steps_per_s'])} env steps/s",
                 f"{r['control_steps_vs_panda_gym_stack']:.2f}x"),
            _row("Gymnasium env steps/s (random actions, state obs)", _n(m["env_steps_per_s"]),
                 f"PandaReach-v3 {_n(m['panda_gym_reach_steps_per_s'])}", f"{r['env_steps_vs_panda_gym_reach']:.2f}x"),
            _row("gripper camera 64x64 frames/s", _n(m["gripper_camera_fps"]), "", ""),
            _row("control steps/s with the gripper image every 16 control steps",
                 _n(m["control_steps_per_s_with_image_every_16"]), "", ""),
            _row("real-time factor, state only", f"{m['real_time_factor_state_only']:.1f}x", "", ""),
            _row("real-time factor, gripper image every 16 control steps",
                 f"**{m['real_time_factor_with_image_every_16']:.1f}x**", "", "")]


def bench_sac() -> list[str]:
    """Our SAC against stable-baselines3: bench/sac.json."""
    b = _json("bench/sac.json")
    m = b["median"]
    rounds = [r["ratio_ours_vs_sb3"] for r in b["rounds"]]
    met = "met" if b["goals_met"]["ours_updates_at_least_sb3"] else "**not met**"
    return [*_header("measure", "ours", "stable-baselines3", "ratio"),
            _row("SAC gradient updates/s", f"{m['ours_sac_updates_per_s']:.1f}", f"{m['sb3_sac_updates_per_s']:.1f}",
                 f"**{m['ratio_ours_vs_sb3']:.2f}x** (rounds {_range(rounds)}; goal >= 1x: {met})"),
            _row("autoencoder train step (32 images), paper-size AE", f"{m['ae_train_step_ms']:.0f} ms", "(none)", ""),
            _row("whole agent update (SAC + latents of 64 images + AE step)", f"{m['agent_update_ms']:.0f} ms", "", ""),
            _row("shipped agent's update (256x256, frozen AE, cached latents) + act",
                 f"{m['recipe_update_ms']:.1f} + {m['recipe_act_ms']:.2f} ms", "", ""),
            _row("SSP decisions/s, 1 / 2 env processes (random deltas)",
                 f"{m['decisions_per_s_1proc']:.1f} / {m['decisions_per_s_2proc']:.1f}", "", ""),
            _row("physics substeps/s (the world alone)", _n(m["physics_substeps_per_s"]), "", "")]


def bench_projection() -> list[str]:
    """500K interactions projected from bench/sac.json, and the shipped agent's measured training
    (recordings/eval/any-start/training/sac-n-gmm-any-s0/summary.json)."""
    p = _json("bench/sac.json")["projection"]
    trained = _json(f"{EVAL}/any-start/training/sac-n-gmm-any-s0/summary.json")
    decisions_per_s = _json("bench/sac.json")["median"]["decisions_per_s_2proc"]

    def hm(hours: float) -> str:
        return f"{hours:.2f} h" if hours >= 1 else f"{hours * 60:.1f} min"

    return [*_header("what", f"{_n(p['interactions'])} interactions ({_n(p['decisions'])} decisions)"),
            _row("paper-size agent with online AE, 2-core lower bound", hm(p["two_core_bound_hours"])),
            _row("the shipped recipe (256x256, frozen AE), 2-core lower bound", hm(p["recipe_two_core_bound_hours"])),
            _row(f"collection alone, 2 processes, no learning at all ({decisions_per_s:.1f} decisions/s)",
                 hm(p["collection_floor_hours"])),
            _row(f"physics substeps alone ({_n(p['interactions'] * 8)} substeps on 2 cores)",
                 hm(p["physics_floor_hours"])),
            _row(f"measured: the shipped any-start agent's training ({trained['decisions_per_s']:.1f} decisions/s)",
                 f"{_n(trained['elapsed_s'])} s ({_min(trained['elapsed_s'])})")]


def bench_sacq() -> list[str]:
    """The SAC-Q scenes' speed: bench/sacq_env.json, bench/sacq_updates.json."""
    e, u = _json("bench/sacq_env.json"), _json("bench/sacq_updates.json")
    m, r = e["median"], e["ratios"]
    report = e["report_actions_per_s"]
    goal = e["goals"]["assembly_actions_per_s_min"]
    met = "met" if e["goals"]["assembly_state_met"] and e["goals"]["assembly_expert_met"] else "**not met**"
    upd = u["ratio_sacq_over_one_step"]
    demos = [r["last_eval_actions"] / r["wall_s"] for m in _json(f"{DEMOS}/results.json")["runs"].values()
             for r in m.values()]
    scratch = [r["last_eval_actions"] / r["wall_s"]
               for r in _json(f"{EVAL}/sac-q-scratch-1m/results.json")["runs"]["sac-q"].values()]
    return [*_header("measure", "value", "against", "ratio"),
            _row("stacking env actions/s, state observation (random actions)",
                 f"{_n(m['stack_state_actions_per_s'])} ({_n(m['stack_state_actions_per_s_cpu_time'])} per CPU-second)",
                 f"the report's Gazebo: {report} actions/s", f"**{_n(r['stack_state_vs_report'])}x**"),
            _row("stacking env actions/s, two 64x64 head images", _n(m["stack_image_actions_per_s"]),
                 f"{report} actions/s", f"{_n(r['stack_image_vs_report'])}x"),
            _row("tabletop env steps/s in the same run", _n(m["tabletop_skill_A_actions_per_s"]), "",
                 f"stack state {r['stack_state_vs_tabletop']:.2f}x (16 substeps per action vs 8)"),
            _row("gear-assembly env actions/s, state observation: random / the expert's actions",
                 f"{_n(m['assembly_state_actions_per_s'])} / {_n(m['assembly_expert_actions_per_s'])}",
                 "stacking env, same rounds",
                 f"{r['assembly_state_vs_stack_state']:.2f}x / {r['assembly_expert_vs_stack_state']:.2f}x "
                 f"(goal >= {goal:.0f} actions/s: {met})"),
            _row("SAC-Q updates/s (32 windows x 8 steps, 5 heads, Retrace)", _n(u["sacq_updates_per_s"]["median"]),
                 f"one-step discrete SAC, same nets and 256 transitions: "
                 f"{_n(u['one_step_sac_updates_per_s']['median'])}",
                 f"**{upd:.2f}x** -- goal >= 1x: {'met' if upd >= 1 else '**not met**'}"),
            _row("SAC-Q training from the 100-episode bag, one update per 2 actions, two runs at a time "
                 "(actions / wall time, evaluations included)", f"{_range(demos, '{:.0f}')} actions/s", "", ""),
            _row("SAC-Q from scratch, one update per 8 actions (the 1M-action runs), two at a time",
                 f"{_range(scratch, '{:.0f}')} actions/s", "", "")]


def bench_graph() -> list[str]:
    """The node graph against the same loop in process: bench/graph.json, bench/recorder_cameras.json."""
    g, c = _json("bench/graph.json"), _json("bench/recorder_cameras.json")
    m, r = g["median"], g["ratios"]
    rounds = [x["graph_none"]["steps_per_s"] / x["inproc_none"] for x in g["rounds"]]
    cams = c["cameras"]
    lost = {t: v["lost"] for t, v in cams["per_topic"].items() if v["lost"]}
    paced = c["paced"]

    def goal(ok: bool, text: str) -> str:
        return f"{text}: met" if ok else f"{text}: **not met**"

    lost_text = ", ".join(f"{n} `{t}`" for t, n in sorted(lost.items(), key=lambda kv: -kv[1]))
    return [*_header("measure", "graph", "in-process / peer", "ratio", "goal"),
            _row(f"closed-loop control steps/s, no images ({len(rounds)} rounds)", _n(m["graph_lockstep_steps_per_s"]),
                 _n(m["inprocess_steps_per_s"]),
                 f"**{r['graph_lockstep_vs_inprocess']:.2f}x** (rounds {_range(rounds)})",
                 ">= 0.5x: **not robustly met** (below)"),
            _row("same, gripper image every 16 steps", _n(m["graph_lockstep_img16_steps_per_s"]),
                 _n(m["inprocess_img16_steps_per_s"]), f"**{r['graph_lockstep_img16_vs_inprocess']:.2f}x**",
                 ">= 0.5x: at the line"),
            _row("sim <-> executor only (no sequencer hop)", _n(m["graph_two_node_steps_per_s"]),
                 _n(m["inprocess_two_node_steps_per_s"]), f"{r['graph_two_node_vs_inprocess']:.2f}x", "(information)"),
            _row("latency pose target(t) -> state(t+1) published, p50 / p99",
                 f"{m['latency_target_to_applied_us_p50'] / 1000:.2f} / "
                 f"{m['latency_target_to_applied_us_p99'] / 1000:.2f} ms",
                 f"one control step {m['control_step_us_p50'] / 1000:.2f} ms", "", ""),
            _row("recorder on the full graph with images: dropped messages",
                 f"{m['recorder_dropped_reliable']} reliable, {m['recorder_dropped_best_effort']} best effort", "", "",
                 goal(g["goals_met"]["zero_reliable_drops_at_design_rate"], "0")),
            _row(f"two 640x480 rgb8 cameras at {cams['camera_hz']:.0f} Hz ({cams['camera_mb_per_s']:.0f} MB/s) + the "
                 f"graph at full speed, {cams['window_s']:.0f} s",
                 f"{cams['camera_lost']} camera frames lost; {cams['lost_total']} graph messages lost ({lost_text}), "
                 f"all counted as `seq_gaps` in `stats.json`; recorder {cams['recorder_cpu_cores']:.2f} cores", "", "",
                 goal(c["goals_met"]["two_vga_cameras_plus_graph_zero_loss"], "0 lost")),
            _row("highest lossless paced rate vs the same publisher's offered rate (21 KB images + poses)",
                 f"{_n(paced['lossless_max_msgs_per_s'])} msg/s lossless",
                 f"{_n(paced['offered_max_msgs_per_s'])} msg/s offered", f"**{paced['lossless_fraction']:.2f}x**",
                 goal(c["goals_met"]["lossless_paced_rate_at_least_0.8x_offered"], ">= 0.8x"))]


# --- docs/scaling.md --------------------------------------------------------------------------

def scale() -> list[str]:
    """Collection on Ray, local processes and AsyncVectorEnv: bench/scale.json."""
    b = _json("bench/scale.json")
    d, r = b["decisions_per_s_median"], b["ratios"]
    goals = {k.split(" >= ")[0]: (float(k.split(" >= ")[1]), ok) for k, ok in b["goals_met"].items()}

    def goal(key: str) -> str:
        at_least, ok = goals[key]
        return f">= {at_least:g}x: {'met' if ok else '**not met**'}"

    def rate(key: str) -> str:
        return f"{d[key]:.1f}" if d[key] < 100 else _n(d[key])

    return [*_header("collection", "decisions/s", "ratio", "goal"),
            _row("SAC-Q: `AsyncVectorEnv`, 2 env processes, policy in the main process", rate("async_vector_2"),
                 "1", ""),
            _row("SAC-Q: Ray, 2 actors (`--engine ray --workers 2`)", rate("ray_2"),
                 f"**{r['ray_2_over_async_vector_2']:.2f}x** of AsyncVectorEnv", goal("ray_2_over_async_vector_2")),
            _row("SAC-Q: Ray, 1 actor", rate("ray_1"), f"2 actors: **{r['ray_2_over_ray_1']:.2f}x** of 1",
                 goal("ray_2_over_ray_1")),
            _row("SAC-Q: local processes, 2 (`--workers 2`)", rate("local_2"),
                 f"{r['local_2_over_async_vector_2']:.2f}x of AsyncVectorEnv", ""),
            _row("SAC-Q: Ray, 2 actors on a 2-node loopback cluster", rate("cluster_2"),
                 f"**{r['cluster_2_over_ray_2']:.2f}x** of single-node Ray", goal("cluster_2_over_ray_2")),
            _row("SSP: `AsyncVectorEnv`, 2 env processes (today's trainer)", rate("ssp_async_vector_2"), "1", ""),
            _row("SSP: `RayVectorEnv`, 2 actors (`sac-n-gmm --engine ray`)", rate("ssp_ray_2"),
                 f"**{r['ssp_ray_2_over_async_vector_2']:.2f}x** of AsyncVectorEnv",
                 goal("ssp_ray_2_over_async_vector_2")),
            _row("SSP: `RayVectorEnv`, 1 actor", rate("ssp_ray_1"),
                 f"2 actors: **{r['ssp_ray_2_over_ray_1']:.2f}x** of 1", goal("ssp_ray_2_over_ray_1"))]


RERUNS = {"busy": "bench/reruns/2026-12-23-issue27", "quiet": "bench/reruns/2026-12-23-issue27-quiet"}
RERUN_RATIOS = (  # (benchmark, ratio, key path in its JSON)
    ("graph", "lockstep graph / in-process", "ratios/graph_lockstep_vs_inprocess"),
    ("graph", "same, image every 16 / in-process", "ratios/graph_lockstep_img16_vs_inprocess"),
    ("graph", "sim <-> executor only / in-process", "ratios/graph_two_node_vs_inprocess"),
    ("graph_timeline", "graph with probe / in-process", "ratio_with_probe"),
    ("gmm", "single query ours / gmr", "ratios/single_ours_over_gmr_single"),
    ("gmm", "batch 1000 ours / gmr", "ratios/batch1000_ours_over_gmr_batch1000"),
    ("sacq_updates", "SAC-Q / one-step SAC updates", "ratio_sacq_over_one_step"),
    ("sacq_env", "stack (state) / tabletop env", "ratios/stack_state_vs_tabletop"),
    ("sacq_env", "assembly / stack (state)", "ratios/assembly_state_vs_stack_state"),
    ("video", "MP4 / GIF time", "mp4_over_gif_time"),
    ("foxglove", "with a client / plain run", "ratios/foxglove_client_over_plain"),
    ("recorder_cameras", "lossless / offered rate", "paced/lossless_fraction"),
)


def _at(doc: Any, path: str) -> Any:
    for part in path.split("/"):
        doc = doc[part]
    return doc


def _rerun_cell(folder: str, bench: str, path: str) -> str:
    f = REPO / folder / f"{bench}.json"
    if not f.is_file():
        return "not rerun"
    doc = _json(f"{folder}/{bench}.json")
    return f"{_at(doc, path):.3f} ({'quiet' if doc['machine_load']['quiet'] else 'busy'})"


def bench_reruns() -> list[str]:
    """Issue 27's benchmark reruns against the committed bench/*.json, ratio by ratio."""
    lines = _header("benchmark", "ratio", "before (bench/NAME.json)", "rerun, busy", "rerun, quiet")
    for bench, label, path in RERUN_RATIOS:
        before = _json(f"bench/{bench}.json")
        lines.append(_row(f"`{bench}.py`", label,
                          f"{_at(before, path):.3f} ({'quiet' if before['machine_load']['quiet'] else 'busy'})",
                          _rerun_cell(RERUNS["busy"], bench, path), _rerun_cell(RERUNS["quiet"], bench, path)))
    return lines


def bench_sacq_training() -> list[str]:
    """SAC-Q throughput: bench/sacq_training.json (a whole training), bench/sacq_updates.json and
    bench/sacq_updates_19heads.json (the update, as published and --fast-update)."""
    t = _json("bench/sacq_training.json")
    quiet = "quiet" if t["machine_load"]["quiet"] else "busy: no goal claimed"
    ratio = t["ratio_ahead_over_baseline"]
    lines = [*_header("measure", "value", "against", "ratio"),
             _row(f"SAC-Q training actions/s, stacking, one update per 8 actions, {t['ahead']['recipe'].split(',')[0]} "
                  f"({t['params']['rounds']} rounds of {_n(t['params']['steps'])} actions, {quiet})",
                  _n(t["ahead"]["median_actions_per_s"]),
                  f"the 1M runs' recipe, collection in the learner: {_n(t['baseline']['median_actions_per_s'])}",
                  f"**{ratio:.2f}x** (rounds {', '.join(f'{r:.2f}' for r in t['ratios_per_round'])}) -- "
                  f"goal >= 2x: {'met' if t['goal_met'] else '**not met**'}")]
    for file, what in (("bench/sacq_updates.json", "5 heads (stacking), 29 inputs"),
                       ("bench/sacq_updates_19heads.json", "19 heads (the assembly's), 91 inputs")):
        u = _json(file)
        one = f"one-step discrete SAC, same nets: {_n(u['one_step_sac_updates_per_s']['median'])}"
        for label, key, ratio_key in (("as published", "sacq_updates_per_s", "ratio_sacq_over_one_step"),
                                      ("--fast-update", "sacq_fast_updates_per_s", "ratio_fast_over_one_step")):
            r = u[ratio_key]
            lines.append(_row(f"SAC-Q updates/s, {what}, {label} ({u['params']['rounds']} rounds)",
                              _n(u[key]["median"]), one,
                              f"**{r:.2f}x** -- goal >= 1.05x: {'met' if r >= 1.05 else '**not met**'}"))
    return lines


KITCHEN = f"{EVAL}/kitchen"


def kitchen_experts() -> list[str]:
    """The kitchen's scripted experts from randomised starts: recordings/eval/kitchen/experts.json."""
    d = _json(f"{KITCHEN}/experts.json")
    lines = _header("subtask", "successes", "mean steps to success", "other subtasks completed on the way")
    for r in d["rows"]:
        lines.append(_row(r["skill"], f"{r['successes']}/{r['episodes']}", f"{r['mean_steps_success']:.1f}",
                          ", ".join(r["side_effects"]) or "none"))
    return lines


def kitchen_skills() -> list[str]:
    """The kitchen's GMM skills alone, held-out starts: recordings/eval/kitchen/skills.json."""
    d = _json(f"{KITCHEN}/skills.json")
    lines = _header("skill", "N-GMM successes", "mean steps to success", "runs the safety filter acted in")
    for r in d["rows"]:
        steps = f"{r['mean_steps_success']:.1f}" if r["mean_steps_success"] is not None else "-"
        lines.append(_row(r["skill"], f"{r['successes']}/{r['trials']}", steps, str(r["runs_with_safety_acts"])))
    return lines


def kitchen_tasks() -> list[str]:
    """The kitchen's tasks, two held-out seed sets: recordings/eval/kitchen/tasks.json."""
    d = _json(f"{KITCHEN}/tasks.json")
    lines = _header("task", "seed set", "N-GMM in order (the sequencer)", "the env's count (any order)",
                    "runs by skills completed in order (0, 1, 2, 3, 4)")
    for r in d["rows"]:
        lines.append(_row(r["task"].replace(" ", " -> "),
                          f"{r['seed_set'][-1]} ({r['first_seed']}+, {r['trials']} runs)",
                          f"{r['mean_completed_in_order']:.2f}", f"{r['mean_env_completed_any_order']:.2f}",
                          ", ".join(map(str, r["completed_histogram"]))))
    return lines


def kitchen_sac_tasks() -> list[str]:
    """N-GMM beside SAC-N-GMM on the kitchen's tasks, same seeds: recordings/eval/kitchen/tasks{,_sac_n_gmm}.json."""
    plain = {(r["task"], r["seed_set"]): r for r in _json(f"{KITCHEN}/tasks.json")["rows"]}
    lines = _header("task", "seed set", "N-GMM in order", "SAC-N-GMM in order", "SAC-N-GMM, the env's count",
                    "SAC-N-GMM runs by skills completed in order (0, 1, 2, 3, 4)")
    for r in _json(f"{KITCHEN}/tasks_sac_n_gmm.json")["rows"]:
        base = plain[(r["task"], r["seed_set"])]
        seeds = f"{r['seed_set'][-1]} ({r['first_seed']}+, {r['trials']} runs)"
        lines.append(_row(r["task"].replace(" ", " -> "), seeds, f"{base['mean_completed_in_order']:.2f}",
                          f"**{r['mean_completed_in_order']:.2f}**",
                          f"{r['mean_env_completed_any_order']:.2f}", ", ".join(map(str, r["completed_histogram"]))))
    return lines


def kitchen_transitions(name: str = "transitions") -> list[str]:
    """Skill b where skill a left the kitchen: recordings/eval/kitchen/transitions.json."""
    d = _json(f"{KITCHEN}/{name}.json")
    ids = list(dict.fromkeys(r["first"] for r in d["rows"]))
    cell = {(r["first"], r["then"]): r for r in d["rows"]}
    lines = ["| after \\ then | " + " | ".join(ids) + " |", "|---|" + "---|" * len(ids)]
    for a in ids:
        cells = []
        for b in ids:
            r = cell.get((a, b))
            cells.append("" if r is None else f"{r['then_succeeded']}/{r['first_succeeded']}")
        lines.append(_row(a, *cells))
    return lines


def kitchen_sac_transitions() -> list[str]:
    """The transition matrix with the SAC-N-GMM refiner: recordings/eval/kitchen/transitions_sac_n_gmm.json."""
    return kitchen_transitions("transitions_sac_n_gmm")


def kitchen_finetune() -> list[str]:
    """Task fine-tuning in the kitchen, by quarter of its episodes: recordings/eval/kitchen/finetune/."""
    rows = _json(f"{KITCHEN}/finetune/log.csv")
    summary = _json(f"{KITCHEN}/finetune/summary.json")
    lines = _header("episodes (in the order they ended)", "skills completed in order, mean", "whole task done")
    q = len(rows) // 4
    for i in range(4):
        lo, hi = i * q, (i + 1) * q if i < 3 else len(rows)
        part = rows[lo:hi]
        done = sum(float(r["return"]) for r in part) / 10 / len(part)
        lines.append(_row(f"{lo + 1}-{hi}", f"{done:.2f}",
                          f"{sum(r['success'] == '1' for r in part)}/{len(part)}"))
    lines.append(_row(f"all {summary['episodes_finished']} ({_n(summary['decisions'])} decisions)", "", ""))
    return lines


def kitchen_gripper() -> list[str]:
    """Each kitchen skill fitted with and without a gripper channel: recordings/eval/kitchen/gripper_ablation.json."""
    d = _json(f"{KITCHEN}/gripper_ablation.json")
    lines = _header("skill", "K", f"with a gripper channel (seeds {d['seeds']})", "position only")
    for r in d["rows"]:
        lines.append(_row(r["skill"], str(r["k"]), f"{r['with_channel']}/{r['trials']}",
                          f"{r['position_only']}/{r['trials']}"))
    return lines


def kitchen_published() -> list[str]:
    """The D4RL task beside published curves: recordings/eval/kitchen/{tasks,published}.json."""
    ours = [r for r in _json(f"{KITCHEN}/tasks.json")["rows"]
            if r["task"] == "microwave kettle bottom_burner light_switch"]
    pub = _json(f"{KITCHEN}/published.json")
    mean = sum(r["mean_completed_in_order"] for r in ours) / len(ours)
    env = sum(r["mean_env_completed_any_order"] for r in ours) / len(ours)
    n = sum(r["trials"] for r in ours)
    lines = _header("method", "average subtasks completed (of 4)", "online environment steps", "source")
    lines.append(_row("**skillgraph N-GMM** (12 expert demonstrations a skill, no RL)",
                      f"**{mean:.2f}** in order ({env:.2f} by the env's any-order count), {n} held-out runs", "0",
                      "this page, measured"))
    sac = [r for r in _json(f"{KITCHEN}/tasks_sac_n_gmm.json")["rows"] if r["task"] == ours[0]["task"]]
    summary = _json("policies/kitchen/sac_n_gmm/training_summary.json")
    lines.append(_row("**skillgraph SAC-N-GMM** (the same skills, refined by SSP)",
                      f"**{sum(r['mean_completed_in_order'] for r in sac) / len(sac):.2f}** in order "
                      f"({sum(r['mean_env_completed_any_order'] for r in sac) / len(sac):.2f} by the env's count), "
                      f"{sum(r['trials'] for r in sac)} held-out runs", _n(summary["control_steps_approx"]),
                      "this page, measured"))
    for r in pub["rows"]:
        src = pub["sources"][r["source"]]
        lines.append(_row(r["method"], f"about {r['about']:.1f}", _n(r["env_steps"]),
                          f"{src['title'].split(' (')[0]}, {src['figure'].split(',')[0]} (read off the curve)"))
    return lines


def kitchen_speed() -> list[str]:
    """The kitchen graph against the env, same run: bench/kitchen_graph.json."""
    d = _json("bench/kitchen_graph.json")
    lines = _header("round", "graph (lockstep) steps/s", "env.step steps/s", "in-process skills steps/s",
                    "graph / env")
    for i, r in enumerate(d["rounds"], 1):
        lines.append(_row(str(i), f"{r['graph']['steps_per_s']:.1f}", f"{r['env']['steps_per_s']:.1f}",
                          f"{r['in_process']['steps_per_s']:.1f}", f"{r['ratio_graph_env']:.3f}"))
    lines.append(_row("median", "", "", "", f"**{d['median_ratio_graph_env']:.3f}**"))
    return lines


TABLES: dict[str, Callable[[], list[str]]] = {f.__name__: f for f in (
    ngmm_skills, ngmm_tasks, gmm_bench, k4_tasks, k4_skills, transitions_summary, transitions_sac_n_gmm,
    transitions_n_gmm, entry_transitions_summary, entry_transitions_sac_n_gmm, entry_transitions_n_gmm,
    entry_tasks, budget_tasks, budget_seeds, solver_iterations, safety_limits, server_timeline, latency_table,
    teleop_fit, kitchen_experts, kitchen_skills, kitchen_tasks, kitchen_transitions, kitchen_published, kitchen_speed,
    kitchen_gripper, kitchen_sac_tasks, kitchen_sac_transitions, kitchen_finetune,
    any_start_tasks, finetune, any_start_goals,
    sacq_demos_runs, sacq_scratch_120k, sacq_scratch_1m, sacq_scratch_place, sacq_scratch_place_evals,
    sacq_scratch_phases, sacq_scratch_chains, sacq_scratch_approach, sacq_scratch_approach_heldout,
    sacq_assembly_heldout, sacq_assembly_demos,
    bc_ladder, bc_ladder_variants, bc_ladder_cues, bc_confusions, sacq_ladder, sacq_ladder_cues, sacq_phases,
    bench_sim, bench_sac, bench_projection, bench_sacq, bench_sacq_training, bench_graph, bench_reruns,
    scale)}


# --- numbers in prose -------------------------------------------------------------------------

class Quote(NamedTuple):
    """``text`` (with ``{}`` for each number) occurs in ``page`` once filled with ``fmt(*values)``."""
    page: str
    text: str
    sources: tuple[str, ...]
    fmt: Callable[..., str | tuple[str, ...]]

    def expected(self) -> str:
        out = self.fmt(*(value(s) for s in self.sources))
        return self.text.format(*((out,) if isinstance(out, str) else out))


def q(page: str, text: str, *sources: str, fmt: Callable[..., str | tuple[str, ...]] = str) -> Quote:
    return Quote(page, text, sources, fmt)


def _of(n: int) -> Callable[[float], str]:
    """A rate as successes out of ``n``: 0.95 -> ``19/20``."""
    return lambda rate: f"{round(rate * n)}/{n}"


def _runs(doc: dict[str, Any]) -> list[dict[str, Any]]:
    """Every run of a sacq_report results.json (methods x seeds)."""
    return [r for m in doc["runs"].values() for r in m.values()]


def _heldout_all(doc: dict[str, Any], agents: str, mode: str) -> list[float]:
    return [r["modes"][mode]["stack"]["success_rate"] for r in doc["results"] if agents in r["agent"]]


STACK_DEMOS = "recordings/demos_stack"
SCRATCH_1M = f"{EVAL}/sac-q-scratch-1m"
STACKING = "docs/stacking.md"
STACKING_QUOTES = [
    q(STACKING, "(seeds 100000-100099; {} stacked at the end, the stack reward fired in {})",
      f"{STACK_DEMOS}/expert_eps0.2_seed100000/result.json",
      fmt=lambda d: (f"{round(100 * d['stack_success_rate'])}", f"{sum(e['stack_fired'] for e in d['episodes'])}")),
    q(STACKING, "(seeds 200000-200099; {} stacked at the end)", f"{STACK_DEMOS}/expert_eps0.5_seed200000/result.json",
      fmt=lambda d: f"{round(100 * d['stack_success_rate'])}"),
    q(STACKING, "({} actions/s each over the whole wall time", f"{DEMOS}/results.json",
      fmt=lambda d: _range((r["last_eval_actions"] / r["wall_s"] for r in _runs(d)), "{:.0f}")),
    q(STACKING, "every method stacks\nin {} minutes of training", f"{DEMOS}/results.json",
      fmt=lambda d: _range((r["wall_s"] / 60 for r in _runs(d)), "{:.0f}")),
    q(STACKING, "held-out success {} greedy and {} sampled", f"{DEMOS}/heldout.json",
      fmt=lambda d: tuple(_range(_heldout_all(d, "d100_eps0.2/", m)) for m in ("greedy", "sampled"))),
    q(STACKING, "seed 1 (sampled only: {} greedy)", f"{DEMOS}/heldout.json",
      fmt=lambda d: f"{_heldout_all(d, 'd100_eps0.2/sac-q-s1/', 'greedy')[0]:.2f}"),
    q(STACKING, "are not enough in 120K actions ({} / {})", f"{DEMOS}/heldout.json",
      fmt=lambda d: tuple(f"{_heldout_all(d, 'd20_eps0.2/sac-q-s0/', m)[0]:.2f}" for m in ("greedy", "sampled"))),
    q(STACKING, "0.5, only {} % of which end stacked",
      f"{STACK_DEMOS}/expert_eps0.5_seed200000/result.json#stack_success_rate", fmt=lambda r: f"{round(100 * r)}"),
    q(STACKING, "**{} stacked greedy, {} sampled**", f"{DEMOS}/graph_heldout_950000_greedy.json#stack_success_rate",
      f"{DEMOS}/graph_heldout_950000_sampled.json#stack_success_rate", fmt=lambda g, s: (_of(20)(g), _of(20)(s))),
    q(STACKING, "with other jobs: {} actions/s each over the wall time", f"{EVAL}/sac-q/results.json",
      fmt=lambda d: _range((r["last_eval_actions"] / r["wall_s"] for r in _runs(d) if r["finished"]), "{:.0f}")),
    q(STACKING, "beside other work: {} min each, {} actions/s of training", f"{SCRATCH_1M}/runs/sac-q-s0/summary.json",
      f"{SCRATCH_1M}/runs/sac-q-s1/summary.json",
      fmt=lambda *runs: (_range((r["wall_s"] / 60 for r in runs), "{:.0f}"),
                         _range((r["actions_per_s"] for r in runs), "{:.0f}"))),
    q(STACKING, "(the 120K runs: per 2): {} updates per run", f"{SCRATCH_1M}/runs/sac-q-s0/summary.json#updates",
      f"{SCRATCH_1M}/runs/sac-q-s1/summary.json#updates", fmt=lambda a, b: _n(a) if a == b else f"{_n(a)} and {_n(b)}"),
    q(STACKING, "in how many of the {} episodes",
      f"{SCRATCH_1M}/results.json#runs/sac-q/0/training_rewards/stack/episodes", fmt=_n),
    q(STACKING, "but twice per run in {} episodes", f"{SCRATCH_1M}/results.json#runs/sac-q",
      fmt=lambda runs: _n(runs["0"]["training_rewards"]["stack"]["episodes"])
      if {r["training_rewards"]["stack"]["episodes_fired"] for r in runs.values()} == {2} else "(not twice)"),
    q(STACKING, "both final agents stack {}, greedy and\nsampled", f"{SCRATCH_1M}/heldout/sac-q-s0_900000-900099.json",
      f"{SCRATCH_1M}/heldout/sac-q-s1_900000-900099.json",
      fmt=lambda *docs: _of(100)(max(r["modes"][m]["stack"]["success_rate"]
                                     for d in docs for r in d["results"] for m in ("greedy", "sampled")))),
]

TABLETOP = "docs/tabletop.md"


def _task(name: str, task: str) -> dict[str, Any]:
    return _eval(name)["per_task"][task]


def _broke(name: str, task: str, skill: str, seed_set: str | None = None) -> int:
    """Trials of ``task`` in ``name``'s results.json (one seed set, or all) whose first failure was ``skill``."""
    raw = _eval(name)["raw"]["tasks"][task]
    return sum(next((s for s, ok, _ in trial["skills"] if not ok), None) == skill
               for key, trials in raw.items() if seed_set is None or key == seed_set for trial in trials)


def _skill_rates(name: str) -> list[float]:
    return [v["successes"] / v["trials"] for v in _eval(name)["per_skill"].values()]


def _mean_tasks(name: str) -> float:
    return sum(_task(name, t)["mean_completed"] for t in FOUR_SKILL_TASKS) / len(FOUR_SKILL_TASKS)


def _wins(name: str, other: str) -> int:
    return sum(round(_task(name, t)["mean_completed"], 2) > round(_task(other, t)["mean_completed"], 2)
               for t in FOUR_SKILL_TASKS)


def _pct_range(rates: Iterable[float]) -> str:
    return _range((100 * r for r in rates), "{:.0f}")


def _pairs_both(pred: Callable[[float], bool]) -> list[str]:
    n, s = _rates(TRANSITIONS_BEFORE["N-GMM"], "N-GMM"), _rates(TRANSITIONS_BEFORE["SAC-N-GMM"], "SAC-N-GMM")
    return [p for p in n if pred(n[p][0] / n[p][1]) and pred(s[p][0] / s[p][1])]


def _elapsed(name: str) -> str:
    return _n(_eval(name)["elapsed_s"])


def _e(name: str) -> str:
    """The results.json of an evaluation, as a Quote source."""
    return f"{EVAL}/{name}/results.json"


ANY = "any-start"
C_A = "C>A'"
SSP500_DCBA = f"{ANY}/finetune-DCBA/ssp-500k"
TABLETOP_QUOTES = [
    q("README.md", "SSP of 500K interactions in 5 minutes (a quiet run took {} min)", "bench/ssp_wall.json",
      fmt=lambda d: f"{d['wall_s'] / 60:.1f}"),
    q("README.md", "the shared agent is ahead on {} of 8 tasks at\n  100K interactions and on {} at 250K", BUDGET,
      fmt=lambda d: (str(d["ahead"][0]["SAC-N-GMM ahead"]), "none" if d["ahead"][1]["SAC-N-GMM ahead"] == 0
                     else str(d["ahead"][1]["SAC-N-GMM ahead"]))),
    q(TABLETOP, "at 100K it is ahead on {} of 8 tasks ({} against {})", BUDGET,
      fmt=lambda d: (str(d["ahead"][0]["SAC-N-GMM ahead"]), f"{d['over_seeds']['SAC-N-GMM']['100000']['mean']:.2f}",
                     f"{d['over_seeds']['N-SAC-GMM']['100000']['mean']:.2f}")),
    q(TABLETOP, "the raw skills (N-GMM, dashed: {})", BUDGET, fmt=lambda d: f"{d['baseline']['mean']:.2f}"),
    q(TABLETOP, "within the trials' noise of each other ({} and {})", BUDGET,
      fmt=lambda d: (f"{d['over_seeds']['SAC-N-GMM']['250000']['mean']:.2f}",
                     f"{d['over_seeds']['N-SAC-GMM']['250000']['mean']:.2f}")),
    q(TABLETOP, "**Not met: SAC-N-GMM is not ahead at 250K** ({} of 8;", BUDGET,
      fmt=lambda d: str(d["ahead"][1]["SAC-N-GMM ahead"])),
    q(TABLETOP, "On the quiet machine (`bench/ssp_wall.json`) it took **{} s** ({}\nmin; the training loop {} s at {} "
      "decisions/s), {}x the physics floor of {} s", "bench/ssp_wall.json",
      fmt=lambda d: (_n(d["wall_s"]), f"{d['wall_s'] / 60:.1f}", _n(d["training_elapsed_s"]),
                     f"{d['decisions_per_s']:.1f}", f"{d['wall_over_physics_floor']:.1f}", _n(d["physics_floor_s"]))),
    q("docs/benchmarks.md", "took **{} s** ({} min), {}x the physics floor measured in the same run ({} s)",
      "bench/ssp_wall.json", fmt=lambda d: (_n(d["wall_s"]), f"{d['wall_s'] / 60:.1f}",
                                            f"{d['wall_over_physics_floor']:.1f}", _n(d["physics_floor_s"]))),
    q(TABLETOP, "(seeds 1 and 2 took {} and {} s on a machine",
      "recordings/eval/entry/training/sac-n-gmm-entry-s1/summary.json",
      "recordings/eval/entry/training/sac-n-gmm-entry-s2/summary.json",
      fmt=lambda a, b: (_n(a["elapsed_s"]), _n(b["elapsed_s"]))),
    q("docs/tabletop.md", "an entry move took about 50 steps ({}-{},\n  `policy_entry_steps` in each trial of the "
                          "JSON) and no successful skill more than {} in all.", ENTRY_AFTER["SAC-N-GMM"],
      fmt=lambda d: (str(min(t["policy_entry_steps"] for t in d["raw"] if t["feasible"] and t["policy_entry_steps"])),
                     str(max(t["policy_entry_steps"] for t in d["raw"] if t["feasible"])),
                     str(max(t["policy_steps"] for t in d["raw"] if t["feasible"] and t["policy_success"])))),
    q(TABLETOP, "On the held-out transition starts (seed sets 1 and 2) the\nexpert solves {} of {} within 128 steps: "
      "all but {} ({}/{}; {}/{} within 240)", TRANSITIONS_AFTER["N-GMM"],
      fmt=lambda d: (lambda r, low: (str(sum(k for k, _ in r.values())), str(sum(n for _, n in r.values())), low,
                                     str(r[low][0]), str(r[low][1]), str(d["pairs"][low]["expert_successes_extended"]),
                                     str(r[low][1])))(
          _rates(TRANSITIONS_AFTER["N-GMM"], "expert"),
          next(p for p, (k, n) in _rates(TRANSITIONS_AFTER["N-GMM"], "expert").items() if k < n))),
    q(TABLETOP, "every fit converged, in {} EM iterations, {} s)", *(f"policies/skills/{s}.json#metadata/fit" for s in
      ("A", "B", "C", "D", "A_prime", "B_prime", "C_prime")),
      fmt=lambda *f: (_range((x["iterations"] for x in f), "{}"), _range((x["fit_seconds"] for x in f), "{:.1f}"))
      if all(x["converged"] for x in f) else ("(not all converged)", "")),
    q(TABLETOP, "2026-12-14; re-run 2026-12-15 with two 7-skill tasks added, {} s on one worker", _e("n-gmm"),
      fmt=lambda d: _n(d["elapsed_s"])),
    q(TABLETOP, "alone, the raw skills succeed {} % of the time from SSP starts", _e("n-gmm"),
      fmt=lambda d: _pct_range(_skill_rates("n-gmm"))),
    q(TABLETOP, "BACD and BADC break\nat A in {} of 100 trials), B after C (CBAD, {} of 100), C after D (DCBA, {}), "
      "B after C and\nC after A (ACBD, {} and {}), D after A (CADB, {}) and D after C (ABCD, {})", _e("n-gmm"),
      fmt=lambda d: tuple(str(d["per_task"][t]["first_failure"][k]) for t, k in
                          (("BACD", "A"), ("CBAD", "B"), ("DCBA", "C"), ("ACBD", "B"), ("ACBD", "C"), ("CADB", "D"),
                           ("ABCD", "D")))
      if d["per_task"]["BADC"]["first_failure"]["A"] == d["per_task"]["BACD"]["first_failure"]["A"] else ("?",) * 7),
    q(TABLETOP, "medians, BLAS single-threaded, {} (`bench/gmm.json` now, the machine judged quiet;",
      "bench/gmm.json", fmt=lambda b: b["timestamp_utc"][:10] if b["machine_load"]["quiet"] else "(not quiet)"),
    q(TABLETOP, "the first run, 2026-12-14, on a faster host, gave {}x for one query and {}x at 1,000 queries",
      "git:c78fb81:bench/gmm.json#ratios", fmt=lambda r: (f"{r['single_ours_over_gmr_single']:.2f}",
                                                          f"{r['batch1000_ours_over_gmr_batch1000']:.2f}")),
    q(TABLETOP, "2-core CPU (the paper: {} h on an RTX 2080 Ti)", "bench/sac.json#projection/paper_hours_rtx2080ti",
      fmt=lambda h: f"{h:g}"),
    q(TABLETOP, "\"ABCDA'B'C'\" \"DCBAC'B'A'\"` ({} s), `--policy n-sac-gmm --agents recordings/train/n-sac-gmm-s0\n"
      "recordings/train/n-sac-gmm-s1` ({} s on one worker), `--policy n-gmm` ({} s on one worker)",
      _e("sac-n-gmm"), _e("n-sac-gmm"), _e("n-gmm"), fmt=lambda *d: tuple(_n(x["elapsed_s"]) for x in d)),
    q(TABLETOP, "**SAC-N-GMM beats N-GMM on {} of the 8 tasks**", _e("sac-n-gmm"),
      fmt=lambda _: str(_wins("sac-n-gmm", "n-gmm"))),
    q(TABLETOP, "N-SAC-GMM on {} (ties CBAD, loses BACD and BADC by {} and {};", _e("sac-n-gmm"), _e("n-sac-gmm"),
      fmt=lambda a, b: (str(_wins("sac-n-gmm", "n-sac-gmm")),
                        *(f"{b['per_task'][t]['mean_completed'] - a['per_task'][t]['mean_completed']:.2f}"
                          for t in ("BACD", "BADC")))),
    q(TABLETOP, "It loses CADB to N-GMM ({} vs {})", _e("sac-n-gmm"), _e("n-gmm"),
      fmt=lambda a, b: tuple(f"{x['per_task']['CADB']['mean_completed']:.2f}" for x in (a, b))),
    q(TABLETOP, "the raw skills already get C and A\nright {} % of the time", _e("n-gmm"),
      fmt=lambda d: f"{100 - _broke('n-gmm', 'CADB', 'C') - _broke('n-gmm', 'CADB', 'A'):.0f}"),
    q(TABLETOP, "seed 0's agent breaks A after C in {} of 50 trials ({}; seed 1:\n{}). N-SAC-GMM's seed 1 breaks it "
      "the same way ({})", _e("sac-n-gmm"), _e("n-sac-gmm"),
      fmt=lambda a, b: (str(_broke("sac-n-gmm", "CADB", "A", "0")),
                        *(f"{m:.2f}" for m in a["per_task"]["CADB"]["per_seed_mean"]),
                        f"{b['per_task']['CADB']['per_seed_mean'][1]:.2f}")),
    q(TABLETOP, "(every skill >= {} % from SSP\nstarts, against {} % raw)", _e("sac-n-gmm"),
      fmt=lambda _: (f"{100 * min(_skill_rates('sac-n-gmm') + _skill_rates('n-sac-gmm')):.0f}",
                     _pct_range(_skill_rates("n-gmm")))),
    q(TABLETOP, "(`recordings/eval/sac-n-gmm-chain/`, {} s; `recordings/eval/sac-n-gmm-chain40k/`, {} s)",
      _e("sac-n-gmm-chain"), _e("sac-n-gmm-chain40k"), fmt=lambda *d: tuple(_n(x["elapsed_s"]) for x in d)),
    q(TABLETOP, "BACD {} -> {} (20K) -> {}\n(40K; seed 1's agent {}), BADC {} -> {} -> {}.", _e("sac-n-gmm"),
      fmt=lambda _: (*(f"{_task(n, 'BACD')['mean_completed']:.2f}" for n in ("sac-n-gmm", "sac-n-gmm-chain",
                                                                           "sac-n-gmm-chain40k")),
                     f"{_task('sac-n-gmm-chain40k', 'BACD')['per_seed_mean'][1]:.2f}",
                     *(f"{_task(n, 'BADC')['mean_completed']:.2f}" for n in ("sac-n-gmm", "sac-n-gmm-chain",
                                                                           "sac-n-gmm-chain40k")))),
    q(TABLETOP, "single skills\nfell (A' {} %, B' {} %, C {} %) and ABCD dropped to {}", _e("sac-n-gmm-chain"),
      fmt=lambda d: (*(f"{100 * d['per_skill'][k]['success_rate']:.0f}" for k in ("A'", "B'", "C")),
                     f"{d['per_task']['ABCD']['mean_completed']:.2f}")),
    q(TABLETOP, "at 40K the single skills are back\nat {} %, DACB rises to {}, and the mean over the 8 tasks is {} "
      "(SAC-N-GMM at 20K {},\nN-SAC-GMM {}, N-GMM {}) (ABCD {} and ACBD {} stay below it). Against N-GMM it is again "
      "{} of 8:\nCADB {} vs {} (C fails first in {} of 100 trials", _e("sac-n-gmm-chain40k"),
      fmt=lambda d: (_pct_range(_skill_rates("sac-n-gmm-chain40k")), f"{d['per_task']['DACB']['mean_completed']:.2f}",
                     *(_f2(_mean_tasks(n)) for n in ("sac-n-gmm-chain40k", "sac-n-gmm", "n-sac-gmm", "n-gmm")),
                     *(f"{d['per_task'][t]['mean_completed']:.2f}" for t in ("ABCD", "ACBD")),
                     str(_wins("sac-n-gmm-chain40k", "n-gmm")), f"{d['per_task']['CADB']['mean_completed']:.2f}",
                     f"{_task('n-gmm', 'CADB')['mean_completed']:.2f}",
                     str(d["per_task"]["CADB"]["first_failure"]["C"]))),
    q(TABLETOP, "`recordings/eval/sac-n-gmm-40k/`, {} s) -- does not get there: mean {} over the 8 tasks,\nBACD {}, "
      "BADC {}, DACB {}, and ABCD even falls to {} (below N-GMM; {} of 8), with every\nsingle skill at {} % from "
      "SSP starts", _e("sac-n-gmm-40k"),
      fmt=lambda d: (_n(d["elapsed_s"]), f"{_mean_tasks('sac-n-gmm-40k'):.2f}",
                     *(f"{d['per_task'][t]['mean_completed']:.2f}" for t in ("BACD", "BADC", "DACB", "ABCD")),
                     str(_wins("sac-n-gmm-40k", "n-gmm")), _pct_range(_skill_rates("sac-n-gmm-40k")))),
    q(TABLETOP, "without quaternion refinement: {}.", _e("sac-n-gmm-no-quat"),
      fmt=lambda d: ", ".join(f"{t} {_task('sac-n-gmm', t)['mean_completed']:.2f} / "
                              f"{d['per_task'][t]['mean_completed']:.2f}" for t in FOUR_SKILL_TASKS)),
    q(TABLETOP, "beats N-GMM on {} of 8 (not {}: {}); per skill it stays at {} % from SSP starts",
      _e("sac-n-gmm-no-quat"),
      fmt=lambda d: (lambda lost: (str(8 - len(lost)), ", ".join(lost),
                                   ", ".join(f"{d['per_task'][t]['mean_completed']:.2f} vs "
                                             f"{_task('n-gmm', t)['mean_completed']:.2f}" for t in lost),
                                   _pct_range(_skill_rates("sac-n-gmm-no-quat"))))(
          [t for t in FOUR_SKILL_TASKS if round(d["per_task"][t]["mean_completed"], 2)
           <= round(_task("n-gmm", t)["mean_completed"], 2)])),
    q(TABLETOP, "so a pair can score differently inside a task: D>C is {} here", TRANSITIONS_BEFORE["N-GMM"],
      fmt=lambda d: f"{d['pairs']['D>C']['policy_successes']}/{d['pairs']['D>C']['feasible']}"),
    q(TABLETOP, "`recordings/eval/transitions-n-gmm/` ({} s) and `recordings/eval/transitions-sac-n-gmm/` (the shipped "
      "agent, {} s). **{} of 42 pairs are below 80 % for N-GMM and {} for SAC-N-GMM, {} for both; {} and {} are at "
      "0 %, {} for both**", *TRANSITIONS_BEFORE.values(),
      fmt=lambda a, b: (_n(a["elapsed_s"]), _n(b["elapsed_s"]),
                        *(str(_transition_counts(_rates(f, w))[0]) for w, f in TRANSITIONS_BEFORE.items()),
                        str(len(_pairs_both(lambda r: r < 0.8))),
                        *(str(_transition_counts(_rates(f, w))[2]) for w, f in TRANSITIONS_BEFORE.items()),
                        str(len(_pairs_both(lambda r: r == 0))))),
    q(TABLETOP, "0 %, {} for both** (among them {})", TRANSITIONS_BEFORE["N-GMM"],
      fmt=lambda _: (str(len(_pairs_both(lambda r: r == 0))),
                     "A>D, C>B, C>B', A'>A, B'>B" if {"A>D", "C>B", "C>B'", "A'>A", "B'>B"} <= set(
                         _pairs_both(lambda r: r == 0)) else "(not all at 0 for both)")),
    q(TABLETOP, "expert solves every feasible start within 240 steps and {} of 42 pairs within 128 (the\n{} below 95 %",
      TRANSITIONS_BEFORE["N-GMM"],
      fmt=lambda d: (lambda r: (str(sum(k / n >= 0.95 for k, n in r.values())),
                                str(sum(k / n < 0.95 for k, n in r.values()))))(
          _rates(TRANSITIONS_BEFORE["N-GMM"], "expert"))
      if all(v["expert_successes_extended"] == v["feasible"] for v in d["pairs"].values()) else ("?", "?")),
    q(TABLETOP, "(SSP success of the last 50 episodes {} and {} for seeds 0 and 1)",
      f"{EVAL}/{ANY}/training/sac-n-gmm-any-s0/summary.json#success_rate_last_50",
      f"{EVAL}/{ANY}/training/sac-n-gmm-any-s1/summary.json#success_rate_last_50",
      fmt=lambda a, b: (f"{a:.2f}", f"{b:.2f}")),
    q(TABLETOP, "C>A'\n({}) is at the expert's own 128-step ceiling ({})", TRANSITIONS_AFTER["SAC-N-GMM"],
      fmt=lambda d: tuple(f"{d['pairs'][C_A]['policy_successes' if who == 'policy' else 'expert_successes']}/"
                          f"{d['pairs'][C_A]['feasible']}" for who in ("policy", "expert"))),
    q(TABLETOP, "`recordings/eval/any-start/<name>/results.json`, {} s\nfor N-GMM, {} s and {} s for the two agents",
      _e(f"{ANY}/n-gmm"), _e(f"{ANY}/sac-n-gmm-s0"), _e(f"{ANY}/sac-n-gmm-s1"),
      fmt=lambda *d: tuple(_n(x["elapsed_s"]) for x in d)),
    q(TABLETOP, "same total budget ({} decisions each, {} in all, {} s)",
      f"{EVAL}/{ANY}/training/n-sac-gmm-any-s0/summary.json",
      fmt=lambda d: (_n(d["decisions_per_skill"]), _n(d["decisions"]), _n(d["elapsed_s"]))),
    q(TABLETOP, "--workers 2`, {} s). Per skill from SSP starts (seeds 10000-10099): N-GMM {} %, SAC-N-GMM\n{} % "
      "(seed 0) and {} % (seed 1).", _e(f"{ANY}/n-sac-gmm-s0"),
      fmt=lambda d: (_n(d["elapsed_s"]), *(_pct_range(_skill_rates(f"{ANY}/{n}"))
                                           for n in ("n-gmm", "sac-n-gmm-s0", "sac-n-gmm-s1")))),
    q(TABLETOP, "The shipped agent (seed 0) completes {} of 4 on average and\n{}/7 on ABCDA'B'C'; every task but DCBA "
      "is >= {}.", _e(f"{ANY}/sac-n-gmm-s0"),
      fmt=lambda d: (f"{_mean_tasks(f'{ANY}/sac-n-gmm-s0'):.2f}",
                     f"{d['per_task'][SEVEN_SKILL_TASKS[0]]['mean_completed']:.0f}",
                     f"{min(d['per_task'][t]['mean_completed'] for t in FOUR_SKILL_TASKS if t != 'DCBA'):.2f}")),
    q(TABLETOP, "it breaks A after C in {} of 100 CADB trials ({}; seed 0: {}) and D after C in {} of 100 ABCD "
      "trials, so over both seeds CADB is {} -- below the raw\nskills' {} -- and ABCD {} against N-GMM's perfect {}.",
      _e(f"{ANY}/sac-n-gmm-s1"),
      fmt=lambda d: (str(_broke(f"{ANY}/sac-n-gmm-s1", "CADB", "A")), f"{d['per_task']['CADB']['mean_completed']:.2f}",
                     f"{_task(f'{ANY}/sac-n-gmm-s0', 'CADB')['mean_completed']:.2f}",
                     str(_broke(f"{ANY}/sac-n-gmm-s1", "ABCD", "D")), f"{_both_seeds('CADB'):.2f}",
                     f"{_task(f'{ANY}/n-gmm', 'CADB')['mean_completed']:.2f}", f"{_both_seeds('ABCD'):.2f}",
                     f"{_task(f'{ANY}/n-gmm', 'ABCD')['mean_completed']:.2f}")),
    q(TABLETOP, "(seed 0\nthen broke A after C in {} of 50 CADB trials)", _e("sac-n-gmm"),
      fmt=lambda _: str(_broke("sac-n-gmm", "CADB", "A", "0"))),
    q(TABLETOP, "shipped agent (DCBA {} and CBAD {} on the held-out task seeds)", _e(f"{ANY}/sac-n-gmm-s0"),
      fmt=lambda d: tuple(f"{d['per_task'][t]['mean_completed']:.2f}" for t in ("DCBA", "CBAD"))),
    q(TABLETOP, "15,625 decisions of whole-task episodes each ({} counted: the two workers step in pairs; "
      "DCBA {} s, CBAD {} s)",
      f"{EVAL}/{ANY}/training/finetune-DCBA-s0/summary.json", f"{EVAL}/{ANY}/training/finetune-CBAD-s0/summary.json",
      fmt=lambda a, b: (_n(a["decisions"]), _n(a["elapsed_s"]), _n(b["elapsed_s"]))),
    q(TABLETOP, "On the weakest task fine-tuning lifts it by {} skills (goal >= 0.5: met): B after C, which broke "
      "{} of 100 DCBA trials after SSP, breaks {}.", _e(f"{ANY}/finetune-DCBA/finetuned"),
      fmt=lambda d: (f"{d['per_task']['DCBA']['mean_completed'] - _task(SSP500_DCBA, 'DCBA')['mean_completed']:.2f}",
                     str(_task(SSP500_DCBA, "DCBA")["first_failure"].get("B", 0)),
                     "none" if not d["per_task"]["DCBA"]["first_failure"].get("B") else
                     str(d["per_task"]["DCBA"]["first_failure"]["B"]))),
    q(TABLETOP, "second half of SSP did better than fine-tuning ({} vs {}; both far above the {} they\nstarted from)",
      _e(f"{ANY}/finetune-CBAD/finetuned"),
      fmt=lambda d: (f"{d['per_task']['CBAD']['mean_completed']:.2f}",
                     *(f"{_task(f'{ANY}/finetune-CBAD/{r}', 'CBAD')['mean_completed']:.2f}"
                       for r in ("ssp-500k", "ssp-250k")))),
    q(TABLETOP, "skill (N-SAC-GMM, {}) does as well as or better than the single skill-conditioned SAC\n({} and {})",
      _e(f"{ANY}/n-sac-gmm-s0"), fmt=lambda _: tuple(f"{_mean_tasks(f'{ANY}/{n}'):.2f}"
                                                     for n in ("n-sac-gmm-s0", "sac-n-gmm-s0", "sac-n-gmm-s1"))),
    q(TABLETOP, "(every run here took {} min of the session's 3 hours)",
      *(f"{EVAL}/{ANY}/training/{r}/summary.json#elapsed_s"
        for r in ("sac-n-gmm-any-s0", "sac-n-gmm-any-s1", "n-sac-gmm-any-s0")),
      fmt=lambda *e: _range((x / 60 for x in e), "{:.0f}")),
]

ASSEMBLY = "docs/assembly.md"
ASM = f"{EVAL}/assembly"
EXPERTS = tuple(f"{ASM}/expert_{order}_seeds0-99.json" for order in ("forward", "reverse", "spacers-first"))
ASM_DEMOS = "recordings/demos_assembly"
CQL_LOG = f"{ASM}/learning-cql/log_sac-q-cql1-alpha1-s0.csv"


def _demo_assembled(*results: dict[str, Any]) -> str:
    return str(sum(round(r["assembly_success_rate"] * len(r["episodes"])) for r in results))


def _fired(rows: list[dict[str, str]], reward: str, part: str) -> int:
    """Training episodes of a log.csv in which ``reward`` of ``part`` fired."""
    return sum(float(r[f"return_{reward}_{part}"]) > 0 for r in rows)


def _heads_best(doc: dict[str, Any]) -> str:
    """The most successes any head had in any mode of a held-out file, out of its episodes."""
    n = doc["protocol"]["episodes"]
    best = max(h["successes"] for r in doc["results"] for m in r["modes"].values() for h in m.values())
    return f"{best}/{n}"


def _episodes(run: dict[str, Any]) -> int:
    return int(run["training_rewards"]["assemble"]["episodes"])


def _training(run: dict[str, Any], kind: str) -> list[int]:
    return [v["episodes_fired"] for k, v in run["training_rewards"].items() if k.startswith(f"{kind}_")]


ASSEMBLY_QUOTES = [
    q(ASSEMBLY, "stateless, from the state observation): **{}** on seeds 0-99 in each of three valid", *EXPERTS,
      fmt=lambda *e: f"{min(x['successes'] for x in e)}/{e[0]['episodes']}"),
    q(ASSEMBLY, "orders (shafts a-b-c, c-b-a, all spacers first), {} actions per assembly on average,\nat most {}",
      *EXPERTS, fmt=lambda *e: (_range((x["mean_actions_per_success"] for x in e), "{:.0f}"),
                                str(max(x["max_actions_per_success"] for x in e)))),
    q(ASSEMBLY, "measurement): {} actions/s with random actions and {} with the expert's", "bench/sacq_env.json#median",
      fmt=lambda m: (_n(m["assembly_state_actions_per_s"]), _n(m["assembly_expert_actions_per_s"]))),
    q(ASSEMBLY, "the hand), against {} for the stacking env in the same rounds ({}x, {}x): goal >= {}\nactions/s",
      "bench/sacq_env.json", fmt=lambda b: (_n(b["median"]["stack_state_actions_per_s"]),
                                            f"{b['ratios']['assembly_state_vs_stack_state']:.2f}",
                                            f"{b['ratios']['assembly_expert_vs_stack_state']:.2f}",
                                            f"{b['goals']['assembly_actions_per_s_min']:.0f}")),
    q(ASSEMBLY, "(50 per order, seeds 400000-400099: {} assembled at the end of", 
      f"{ASM_DEMOS}/expert_eps0.1_forward_seed400000/result.json",
      f"{ASM_DEMOS}/expert_eps0.1_reverse_seed400050/result.json", fmt=_demo_assembled),
    q(ASSEMBLY, "300000-300099: {} assembled)", f"{ASM_DEMOS}/expert_eps0.2_forward_seed300000/result.json",
      f"{ASM_DEMOS}/expert_eps0.2_reverse_seed300050/result.json", fmt=_demo_assembled),
    q(ASSEMBLY, "In {} actions\n({} min, sharing the 2 cores with three other runs: ~{} actions/s",
      f"{ASM}/learning/results.json#runs/sac-q/0",
      fmt=lambda r: (_n(r["last_eval_actions"]), f"{r['wall_s'] / 60:.0f}",
                     f"{r['last_eval_actions'] / r['wall_s']:.0f}")),
    q(ASSEMBLY, "(seeds 900000-900019) it assembled {} and placed no part",
      f"{ASM}/learning/heldout_sac-q-s0_900000-900019.json", fmt=_heads_best),
    q(ASSEMBLY, "In the {} online training episodes each part was\nlifted in {} (first lifts within {}K actions)",
      f"{ASM}/learning/results.json#runs/sac-q/0/training_rewards",
      fmt=lambda t: (str(t["lift_spacer_a"]["episodes"]),
                     _range((v["episodes_fired"] for k, v in t.items() if k.startswith("lift_")), "{}"),
                     _range((v["first_fired_at_actions"] / 1000 for k, v in t.items() if k.startswith("lift_")),
                            "{:.0f}"))),
    q(ASSEMBLY, "and one spacer was placed once (at {} actions)",
      f"{ASM}/learning/results.json#runs/sac-q/0/training_rewards",
      fmt=lambda t: " and ".join(_n(v["first_fired_at_actions"]) for k, v in t.items()
                                 if k.startswith("placed_") and v["episodes_fired"])),
    q(ASSEMBLY, "({} episodes compared, `sacu_equals_sacq_prefix.json`)", f"{ASM}/sacu_equals_sacq_prefix.json",
      fmt=lambda d: str(d["episodes_compared"]) if d["identical"] else "(not identical)"),
    q(ASSEMBLY, "**Result: still nothing placed** -- {} (SAC-Q) and {} (main-only) actions in {} min each by "
      "their logs",
      f"{ASM}/learning-clip-mix0.5/results.json#runs",
      fmt=lambda runs: (_n(300 * runs["sac-q"]["0"]["training_rewards"]["assemble"]["episodes"]),
                        _n(300 * runs["main-only"]["0"]["training_rewards"]["assemble"]["episodes"]),
                        _range((r["0"]["wall_s"] / 60 for r in runs.values()), "{:.0f}"))),
    q(ASSEMBLY, "training each part was lifted in {} of ~{} episodes, brought near its shaft in {} and\nnever placed",
      f"{ASM}/learning-clip-mix0.5/results.json#runs",
      fmt=lambda runs: (_range((n for r in runs.values() for n in _training(r["0"], "lift")), "{}"),
                        f"{round(sum(_episodes(r['0']) for r in runs.values()) / len(runs), -1):.0f}",
                        _range((n for r in runs.values() for n in _training(r["0"], "near")), "{}"))
      if max(n for r in runs.values() for n in _training(r["0"], "placed")) == 0 else ("?", "?", "?")),
    q(ASSEMBLY, "**every one of the 19 heads {}, greedy and sampled**",
      f"{ASM}/learning-clip-mix0.5/heldout_every_head_sac-q-s0_at_140100_900000-900002.json", fmt=_heads_best),
    q(ASSEMBLY, "lifting spacer a at **{} where the expert's own return is {}**, and its argmax matches the\n"
      "expert's action **{} %** of the time, chance level; the main head {} against {}.",
      f"{ASM}/learning-cql/critic_check_plain_sac-q-s0_140100.json#intentions",
      fmt=lambda i: (f"{i['lift_spacer_a']['q_taken']:.1f}", f"{i['lift_spacer_a']['behaviour_return']:.1f}",
                     f"{100 * i['lift_spacer_a']['q_agrees']:.0f}", f"{i['assemble']['q_taken']:.1f}",
                     f"{i['assemble']['behaviour_return']:.1f}")),
    q(ASSEMBLY, "0.05 the policies collapsed (entropy {} of 2.08 nats; {} lifts in the first 185 training",
      f"{ASM}/learning-cql/log_sac-q-cql1-alpha0.05-s0.csv",
      fmt=lambda rows: (f"{float(rows[-1]['entropy_assemble']):.2f}",
                        str(sum(_fired(rows[:185], "lift", p) for p in PARTS)))),
    q(ASSEMBLY, "stopped at {}K;", f"{ASM}/learning-cql/log_sac-q-cql1-alpha0.05-s0.csv",
      fmt=lambda rows: f"{int(rows[-1]['env_steps']) / 1000:.0f}"),
    q(ASSEMBLY, "it ran {} actions in {} min", CQL_LOG,
      fmt=lambda rows: (_n(int(rows[-1]["env_steps"])), f"{float(rows[-1]['wall_s']) / 60:.0f}")),
    q(ASSEMBLY, "**in training lifted a part in {} episode-parts, brought one near its shaft {} times and placed "
      "one {} times (spacer a {}, spacer c {})**", CQL_LOG,
      fmt=lambda rows: (*(str(sum(_fired(rows, k, p) for p in PARTS)) for k in ("lift", "near", "placed")),
                        str(_fired(rows, "placed", "spacer_a")), str(_fired(rows, "placed", "spacer_c")))),
    q(ASSEMBLY, "where the plain critic's\n{} actions gave {}, {} and {}.",
      f"{ASM}/learning-clip-mix0.5/results.json#runs/sac-q/0",
      fmt=lambda r: (_n(300 * r["training_rewards"]["assemble"]["episodes"]),
                     *(str(sum(_training(r, k))) for k in ("lift", "near", "placed")))),
    q(ASSEMBLY, "only the greedy {} heads fired, once each in\nthree",
      f"{ASM}/learning-cql/heldout_every_head_sac-q-cql1-alpha1-s0_at_180000_900000-900002.json#results/0/modes",
      fmt=lambda modes: " and ".join(h.replace("_", "-") for h, v in modes["greedy"].items() if v["successes"] == 1)
      if not any(v["successes"] for v in modes["sampled"].values()) else "(sampled heads fired too)"),
    q(ASSEMBLY, "(lift spacer a {} against\n{}) and agrees with the recorded actions {} % for every head alike",
      f"{ASM}/learning-cql/critic_check_sac-q-cql1-alpha1-s0_180000.json#intentions",
      fmt=lambda i: (f"{i['lift_spacer_a']['q_taken']:.1f}", f"{i['lift_spacer_a']['behaviour_return']:.1f}",
                     _range((100 * v["q_agrees"] for v in i.values()), "{:.0f}"))),
    q(ASSEMBLY, "a head that agrees with the expert on {} %\nof held-out expert steps", *LADDER.values(),
      fmt=lambda *s: _range((100 * x["val_accuracy"][-1] for x in s), "{:.0f}")),
    q(ASSEMBLY, "over one order it places the first spacer in {} of 20 episodes",
      f"{ASM}/ladder/bc-main-forward-s0/summary.json#evaluation/modes",
      fmt=lambda m: _range((20 * m[k]["assemble"]["placed_at_end"]["spacer_a"] for k in ("greedy", "sampled")),
                           "{:.0f}")),
    q(ASSEMBLY, "its own states rose only from {} to {} % over four rounds",
      f"{ASM}/ladder/dagger-forward-s0/summary.json#dagger/rounds",
      fmt=lambda r: (f"{100 * r[0]['agreement']:.0f}", f"{100 * r[-1]['agreement']:.0f}")),
]

BENCH = "docs/benchmarks.md"
BENCH_QUOTES = [
    q(BENCH, "medians before {} and after {}: after / before **{}** (the median of the per-round ratios {})",
      "bench/graph_ab_rounds.json", fmt=lambda d: (f"{d['median_ratio']['before']:.3f}",
                                                  f"{d['median_ratio']['after']:.3f}",
                                                  f"{d['after_over_before_medians']:.3f}",
                                                  f"{d['after_over_before_per_round_median']:.3f}")),
    q(BENCH, "8 rounds: after / before {} (the JSON as committed in 07e0d84)",
      "git:07e0d84:bench/graph_ab_rounds.json#after_over_before_medians", fmt=lambda r: f"{r:.3f}"),
    q(BENCH, "the DirectSpinner {} against rclpy's EventsExecutor {} (`SKILLGRAPH_SPINNER=events`): "
             "EventsExecutor / DirectSpinner **{}**", "bench/spinner_ab.json",
      fmt=lambda d: (f"{d['median_ratio']['direct']:.3f}", f"{d['median_ratio']['events']:.3f}",
                     f"{d['events_over_direct']:.3f}")),
    q(BENCH, "machine, {} (the machine's load recorded: {}):", "bench/sim.json",
      fmt=lambda b: (b["timestamp_utc"][:10], "quiet" if b["machine_load"]["quiet"] else "busy")),
    q(BENCH, "control-step rate >= panda-gym's ({}, **{}x**) and >= 20x real time with the gripper image "
      "({} on this run's host: {}x)", "bench/sim.json",
      fmt=lambda b: ("met" if b["goals_met"]["control_steps_at_least_panda_gym_reach"] else "**not met**",
                     f"{b['ratios']['control_steps_vs_panda_gym_reach']:.2f}",
                     "met" if b["goals_met"]["real_time_factor_with_image_at_least_20"] else "**not met**",
                     f"{b['median']['real_time_factor_with_image_every_16']:.1f}")),
    q(BENCH, "met both, at {}x and {}x, on a host that ran panda-gym Reach at {} env steps/s against {} here",
      "git:c2e5321:bench/sim.json", "bench/sim.json",
      fmt=lambda old, new: (f"{old['ratios']['control_steps_vs_panda_gym_reach']:.2f}",
                            f"{old['median']['real_time_factor_with_image_every_16']:.1f}",
                            _n(old["median"]["panda_gym_reach_steps_per_s"]),
                            _n(new["median"]["panda_gym_reach_steps_per_s"]))),
    q(BENCH, "results in `bench/sac.json`; {}, {} interleaved rounds of {} s, load average {}-{} on the 2 cores",
      "bench/sac.json", fmt=lambda b: (b["timestamp_utc"][:10], str(b["params"]["rounds"]),
                                       f"{b['params']['seconds']:g}",
                                       f"{b['machine']['loadavg_1_5_15_start'][0]:.1f}",
                                       f"{b['machine']['loadavg_1_5_15_end'][0]:.1f}")),
    q(BENCH, "input {} (EE pose {} + latent {} + conditioning {}), action {}", "bench/sac.json#params",
      fmt=lambda p: tuple(str(p[k]) for k in ("obs_dim", "ee_pose", "latent_dim", "cond_dim", "act_dim"))),
    q(BENCH, "the same benchmark gave {}x (under heavy load", "git:6cb95c8:bench/sac.json#median/ratio_ours_vs_sb3",
      fmt=lambda r: f"{r:.2f}"),
    q(BENCH, "after them, {}x ({} against {} updates/s, rounds {}; K = 4 skills: input {}, action {};",
      "git:2e8ceab:bench/sac.json",
      fmt=lambda b: (f"{b['median']['ratio_ours_vs_sb3']:.2f}", f"{b['median']['ours_sac_updates_per_s']:.1f}",
                     f"{b['median']['sb3_sac_updates_per_s']:.1f}",
                     _range(r["ratio_ours_vs_sb3"] for r in b["rounds"]), str(b["params"]["obs_dim"]),
                     str(b["params"]["act_dim"]))),
    q(BENCH, "the same bounds were {} min for the paper-size agent, {} min for the shipped recipe, {} min for "
      "collection alone and {} s of physics", "git:2e8ceab:bench/sac.json#projection",
      fmt=lambda p: (f"{p['two_core_bound_hours'] * 60 / 16:.0f}", f"{p['recipe_two_core_bound_hours'] * 60 / 16:.1f}",
                     f"{p['collection_floor_hours'] * 60 / 16:.1f}", f"{p['physics_floor_hours'] * 3600 / 16:.0f}")),
    q(BENCH, "collection alone, with no learning, needed {} min on both cores of the quiet machine",
      "git:2e8ceab:bench/sac.json#projection/collection_floor_hours", fmt=lambda h: f"{h * 60 / 16:.1f}"),
    q(BENCH, "the\nphysics is under a third of it)", "git:2e8ceab:bench/sac.json#projection",
      fmt=lambda p: "" if p["physics_floor_hours"] < p["collection_floor_hours"] / 3 else "(not under a third)"),
    q(BENCH, "the shipped recipe's 2-core bound is **{}x the physics floor**", "bench/sac.json#projection",
      fmt=lambda p: f"{p['ssp_over_physics_floor']:.1f}"),
    q(BENCH, "whose unrefined prefixes add {}K control steps) trained {} decisions in **{} s ({})**",
      f"{EVAL}/{ANY}/training/sac-n-gmm-any-s0/summary.json",
      fmt=lambda d: (f"{d['prefix_control_steps'] / 1000:.0f}", _n(d["decisions"]), _n(d["elapsed_s"]),
                     _min(d["elapsed_s"]))),
    q(BENCH, "`bench/sacq_updates.json`; {}, the training runs on the machine paused",
      "bench/sacq_env.json#timestamp_utc", fmt=lambda t: t[:10]),
    q(BENCH, "`bench/recorder_cameras.json`;\n{}, all {} by `bench/machine_load.py`)", "bench/graph.json",
      "bench/graph_timeline.json", "bench/recorder_cameras.json",
      fmt=lambda *b: (_range((x["timestamp_utc"][:10] for x in b), "{}"),
                      "quiet" if all(x["machine_load"]["quiet"] for x in b) else "(not all quiet)")),
]

SCALING = "docs/scaling.md"
SCALING_QUOTES = [
    q(SCALING, "(`python bench/scale.py`, {}, this 2-core machine with nothing else running: judged {};",
      "bench/scale.json#machine_load", fmt=lambda m: (m["before"]["time"][:10], "quiet" if m["quiet"] else "busy")),
    q(SCALING, "decisions/s, median of {} interleaved rounds", "bench/scale.json#params/rounds"),
    q(SCALING, "frozen SAC-Q policy, {} whole episodes per measurement",
      "bench/scale.json#params/episodes_per_measurement"),
    q(SCALING, "{} in this run.", "bench/scale.json#goals_met",
      fmt=lambda g: "Every goal was met" if all(g.values()) else "Not every goal was met"),
    q(SCALING, "SAC-Q 2 vs 1 actors gave {}x, {}x and {}x, and SSP on Ray {}x (60 decisions per measurement) and {}x.",
      *(f"git:{commit}:bench/scale.json#ratios" for commit in ("7316b29", "f8c1deb", "16d9387")),
      fmt=lambda a, b, c: (*(_f2(r["ray_2_over_ray_1"]) for r in (a, b, c)),
                           *(_f2(r["ssp_ray_2_over_async_vector_2"]) for r in (a, c)))),
    q(SCALING, "costs ~{}x (rounds {})", "bench/scale.json",
      fmt=lambda b: (f"{b['ratios']['ssp_ray_2_over_async_vector_2']:.2f}",
                     ", ".join(f"{r['ssp_ray_2'] / r['ssp_async_vector_2']:.2f}" for r in b["ssp_rounds"]))),
    q(SCALING, "snapshot ({} KB) adds {} ms to a job's round trip ({} against {} ms)", "bench/scale.json#broadcast",
      fmt=lambda b: (f"{b['snapshot_bytes'] / 1000:.0f}", f"{b['broadcast_latency_ms']:.2f}",
                     f"{b['job_with_snapshot_ms']:.1f}", f"{b['job_without_ms']:.1f}")),
    q(SCALING, "The learner waits on its workers for {} % of a short training's time ({} actions, one update per {} "
      "actions", "bench/scale.json#learner",
      fmt=lambda m: (f"{100 * m['learner_idle_fraction']:.0f}", _n(m["steps"]), f"{1 / m['update_to_data']:.0f}")),
]

README = "README.md"


def _readme_transitions() -> list[str]:
    """The shipped agent's and the raw skills' transitions with the entry move, and without (rounded %)."""
    out = []
    for who in ("SAC-N-GMM", "N-GMM"):
        after, before = (_transition_counts(_rates(f[who], who)) for f in (ENTRY_AFTER, ENTRY_BEFORE))
        out += [f"{after[3]}/{after[4]}", f"{100 * before[3] / before[4]:.0f} %"]
    return out


README_QUOTES = [
    q(README, "every transition succeeds (the shipped agent {},\n  {} without the move; the raw skills {}, {} "
              "without)", *(f[who] for who in ("SAC-N-GMM", "N-GMM") for f in (ENTRY_AFTER, ENTRY_BEFORE)),
      fmt=lambda *_: tuple(_readme_transitions())),
    q(README, "the shipped agent completes\n  {} of 4 skills over the paper's eight tasks (the raw skills {}), {} of 7 "
              "on both\n  seven-skill tasks; a second training seed, trained with entry moves, {}.",
      _e("entry/sac-n-gmm-s0"), _e("entry/n-gmm"), _e("entry/sac-n-gmm-entry-s1"),
      fmt=lambda d, *_: (f"{_mean_tasks('entry/sac-n-gmm-s0'):.2f}", f"{_mean_tasks('entry/n-gmm'):.2f}",
                         f"{min(d['per_task'][t]['mean_completed'] for t in SEVEN_SKILL_TASKS):.2f}",
                         f"{_mean_tasks('entry/sac-n-gmm-entry-s1'):.2f}")),
    q(README, "an expert that assembles {} in each of three orders", *EXPERTS,
      fmt=lambda *e: f"{min(x['successes'] for x in e)}/{e[0]['episodes']}"),
    q(README, "SAC-Q assembles: {} and {} of 100 held-out episodes for two training seeds "
              "(sampled; greedy\n  {} and {})",
      f"{RUNG_D[0]}/results.json", f"{RUNG_D[1]}/results.json",
      fmt=lambda a, b: (*(_assembled(d, "sampled") for d in (a, b)), *(_assembled(d, "greedy") for d in (a, b)))),
    q(README, "{} of 10 on the graph with the shipped agent", f"{EVAL}/assembly/rung-d/graph_960000.json",
      fmt=lambda d: str(sum(e["assembled_at_end"] for e in d["result"]["episodes"]))),
    q(README, "over the evaluation's 100 ABCD trials on the reporting seeds the shipped\nagent completes {} of 4",
      _e("entry/sac-n-gmm-s0"), fmt=lambda d: f"{d['per_task']['ABCD']['mean_completed']:.2f}"),
    q(README, "the shipped agent stacks {} held-out episodes",
      f"{DEMOS}/graph_heldout_950000_greedy.json#stack_success_rate", fmt=_of(20)),
    q(README, "no agent learns to stack ({})", f"{SCRATCH_1M}/heldout/sac-q-s0_900000-900099.json",
      f"{SCRATCH_1M}/heldout/sac-q-s1_900000-900099.json",
      fmt=lambda *docs: _of(100)(max(r["modes"][m]["stack"]["success_rate"]
                                     for d in docs for r in d["results"] for m in ("greedy", "sampled")))),
]

GRAPH = "docs/graph.md"
_SAFETY = f"{EVAL}/safety/limits_on_skills.json"
GRAPH_QUOTES = [
    q(GRAPH, "most {} m from the measured position), and the commanded path's **speed** ({} m/s) and "
             "**acceleration** ({} m/s^2)", f"{_SAFETY}#limits/max_lead_m", f"{_SAFETY}#limits/max_speed_m_s",
      f"{_SAFETY}#limits/max_accel_m_s2", fmt=lambda a, b, c: (f"{a:.2f}", f"{b:.1f}", f"{c:.0f}")),
    q(GRAPH, "the eight four-skill tasks from tuning seeds {}-{}, in process", f"{_SAFETY}#seeds",
      fmt=lambda s: (str(s[0]), str(s[1]))),
]
KITCHEN_PAGE = "docs/kitchen.md"
_D4RL = "microwave kettle bottom_burner light_switch"


def _kitchen_d4rl(d: Any) -> tuple[str, int]:
    """The D4RL task's mean skills completed in order over both seed sets, and the runs."""
    rows = [r for r in d["rows"] if r["task"] == _D4RL]
    return f"{sum(r['mean_completed_in_order'] for r in rows) / len(rows):.2f}", sum(r["trials"] for r in rows)


def _kitchen_sac_ranges(d: Any) -> tuple[str, ...]:
    """SAC-N-GMM's lowest and highest mean in order: the other orders but microwave -> bottom_burner, then that one."""
    other = [r["mean_completed_in_order"] for r in d["rows"] if r["task"] != _D4RL
             and not r["task"].startswith("microwave bottom_burner")]
    weak = [r["mean_completed_in_order"] for r in d["rows"] if r["task"].startswith("microwave bottom_burner")]
    return tuple(f"{v:.2f}" for v in (min(other), max(other), min(weak), max(weak)))


KITCHEN_QUOTES = [
    q(KITCHEN_PAGE, "the kitchen graph runs at {}x", "bench/kitchen_graph.json#median_ratio_graph_env",
      fmt=lambda r: f"{r:.3f}"),
    q(KITCHEN_PAGE, "measured a largest lead of {} m and a largest\npath speed of {} m/s",
      f"{KITCHEN}/limits_on_skills.json", fmt=lambda d: (f"{d['largest_lead_m']:.2f}",
                                                          f"{d['largest_path_speed_m_s']:.1f}")),
    q(KITCHEN_PAGE, "On the D4RL task N-GMM completes {} of 4 subtasks in order over {} held-out runs",
      f"{KITCHEN}/tasks.json", fmt=lambda d: (_kitchen_d4rl(d)[0], str(_kitchen_d4rl(d)[1]))),
    q(README, "complete each of the seven subtasks in {} held-out runs from randomised starts",
      f"{KITCHEN}/experts.json",
      fmt=lambda d: f"{min(r['successes'] for r in d['rows'])} of {d['rows'][0]['episodes']}"),
    q(README, "N-GMM completes {} of 4 subtasks of the\n  D4RL task in order", f"{KITCHEN}/tasks.json",
      fmt=lambda d: _kitchen_d4rl(d)[0]),
    q(README, "the other four orders {} to {}", f"{KITCHEN}/tasks.json",
      fmt=lambda d: tuple(f"{f(r['mean_completed_in_order'] for r in d['rows'] if r['task'] != _D4RL):.2f}"
                          for f in (min, max))),
    q(README, "the kitchen graph runs at {}x the\n  env's step rate", "bench/kitchen_graph.json#median_ratio_graph_env",
      fmt=lambda r: f"{r:.2f}"),
    q(KITCHEN_PAGE, "On the D4RL task SAC-N-GMM completes {} of 4 subtasks in order over {} held-out runs",
      f"{KITCHEN}/tasks_sac_n_gmm.json", fmt=lambda d: (_kitchen_d4rl(d)[0], str(_kitchen_d4rl(d)[1]))),
    q(KITCHEN_PAGE, "learned nothing: in {} task episodes", f"{KITCHEN}/finetune/summary.json#episodes_finished",
      fmt=str),
    q(README, "trained by SSP at 500K interactions, completes {} on the D4RL task",
      f"{KITCHEN}/tasks_sac_n_gmm.json", fmt=lambda d: _kitchen_d4rl(d)[0]),
    q(README, "{} to {} on three other orders, but {} to {} on microwave -> bottom_burner",
      f"{KITCHEN}/tasks_sac_n_gmm.json", fmt=_kitchen_sac_ranges),
]

QUOTES: list[Quote] = [*TABLETOP_QUOTES, *STACKING_QUOTES, *ASSEMBLY_QUOTES, *BENCH_QUOTES, *SCALING_QUOTES,
                       *GRAPH_QUOTES, *README_QUOTES, *KITCHEN_QUOTES]


# --- the check --------------------------------------------------------------------------------

def render(page: str) -> str:
    """``page`` with every marked table rebuilt from its JSON."""
    def fill(m: re.Match[str]) -> str:
        name = m["name"]
        if name not in TABLES:
            raise SystemExit(f"docs/tables.py: no table named {name!r} (known: {', '.join(TABLES)})")
        return f"<!-- table: {name} -->\n" + "\n".join(TABLES[name]()) + "\n<!-- end table -->"
    return MARKER.sub(fill, page)


def stale_tables(page: str) -> list[str]:
    """The names of the marked tables in ``page`` that differ from what their function builds."""
    return [m["name"] for m in MARKER.finditer(page) if render(m[0]) != m[0]]


def _squash(text: str) -> str:
    """Every run of whitespace as one space: a quote holds wherever the page's lines break."""
    return re.sub(r"\s+", " ", text)


def _context(page: str, quote: Quote) -> str:
    """What the page holds where the quote's text before its first number stands, for the message."""
    prefix = _squash(quote.text.split("{}")[0])
    at = page.find(prefix) if prefix.strip() else -1
    return f"; the page has {page[at:at + len(_squash(quote.expected())) + 10]!r}" if at >= 0 else ""


def table_problems(root: Path = REPO) -> list[str]:
    """Every marked table of the pages under ``root`` that differs from what its function builds."""
    return [f"{rel}: table {name} differs from its JSON (python docs/tables.py --write)"
            for rel in RESULTS_PAGES for name in stale_tables((root / rel).read_text())]


def _from_history(quote: Quote) -> bool:
    return any(s.startswith("git:") for s in quote.sources)


def quote_problems(root: Path = REPO, history: bool | None = None) -> list[str]:
    """Every quote of the pages under ``root`` whose text with its JSON value is not in its page.

    ``history``: None checks every quote (those from the git history where it is there), False
    only those from the tree, True only those from the git history."""
    found = []
    for quote in QUOTES:
        if history is not None and _from_history(quote) != history:
            continue
        page = _squash((root / quote.page).read_text())
        try:
            expected = _squash(quote.expected())
        except HistoryMissing:
            continue
        except (KeyError, IndexError, TypeError, ValueError, OSError) as e:
            found.append(f"{quote.page}: the quote {quote.text!r} cannot be read from "
                         f"{', '.join(quote.sources)}: {e!r}")
            continue
        if expected not in page:
            found.append(f"{quote.page}: expected {expected!r} (from {', '.join(quote.sources)})"
                         f"{_context(page, quote)}")
    return found


def problems(root: Path = REPO) -> list[str]:
    """Every table and quote of the pages under ``root`` (README.md, docs/) that differs from its JSON."""
    return table_problems(root) + quote_problems(root)


def history_available() -> bool:
    """Whether this clone has the commits the ``git:`` sources name."""
    try:
        for quote in QUOTES:
            for source in quote.sources:
                if source.startswith("git:"):
                    value(source)
    except HistoryMissing:
        return False
    return True


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--write", action="store_true", help="rewrite every table between its markers")
    ap.add_argument("--check", action="store_true", help="only check (the default)")
    args = ap.parse_args(argv)
    if args.write:
        for rel in RESULTS_PAGES:
            path = REPO / rel
            text = path.read_text()
            new = render(text)
            if new != text:
                path.write_text(new)
                print(f"rewritten: {rel}")
    found = problems()
    for p in found:
        print(p)
    return 1 if found else 0


if __name__ == "__main__":
    sys.exit(main())
