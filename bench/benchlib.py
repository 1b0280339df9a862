"""What the benchmarks in ``bench/`` share: the checkout on ``sys.path``, rates, medians, the result file.

    import benchlib  # before the project's imports; ``python bench/x.py`` has bench/ on sys.path[0]

* ``REPO``, the checkout this file is in. Importing this module puts ``REPO`` and ``REPO/src``
  first on ``sys.path`` -- the one place in ``bench/`` that edits it. With ``.venv``'s editable
  install and this checkout it changes nothing; it matters for an interpreter without the
  install, and for a second checkout (a git worktree for an A/B run, ``bench/graph_ab.py``)
  run with ``.venv``'s interpreter: the editable finder comes after ``sys.path``, so without
  this the script would time the installed checkout's code instead of its own (the graph's node
  processes get the same two paths through ``PYTHONPATH``: ``graph.prepare_environment``).
* :func:`rate`, :func:`in_turn`, :func:`median`, :func:`median_over`, :func:`medians`: calls per
  second, the order of the sides in round ``r`` (interleaved: who goes first alternates), and
  medians over rounds (ratios are taken per round, then the median).
* :func:`parser`, :func:`header`, :func:`params`, :func:`save`: the command line with ``--out``
  (default: the JSON next to the script), the fields every result starts with (the script,
  the time, the machine, the versions), and writing it after ``bench/machine_load.py``'s
  report and judgement (:func:`start` begins the watch). Paths are recorded relative to the
  checkout, never as this machine's absolute path.

Importing this module imports only the standard library (``sac.py``'s peer worker runs in
another interpreter); :func:`header` imports ``skillgraph.seeding`` when called.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any, TypeVar

from machine_load import LoadWatch, finish, start

__all__ = ["REPO", "LoadWatch", "graph_ab", "header", "in_turn", "median", "median_over", "medians", "params", "parser",
           "rate", "rel", "save", "start"]

REPO = Path(__file__).resolve().parents[1]
for _path in (REPO / "src", REPO):  # REPO ends up first, then REPO/src
    if str(_path) in sys.path:
        sys.path.remove(str(_path))
    sys.path.insert(0, str(_path))

T = TypeVar("T")


# --------------------------------------------------------------------------- graph A/B rounds


def graph_ab(checkout: Path, label: str, *node_env: str, env: dict[str, str] | None = None) -> dict[str, Any]:
    """One ``bench/graph_ab.py`` call of ``checkout`` (``node_env``: its ``KEY=VALUE`` arguments, set for
    the nodes): its lockstep ratio and the two rates, or ``{"failed": <the end of its output>}``."""
    import subprocess

    out = subprocess.run([sys.executable, str(checkout / "bench" / "graph_ab.py"), label, *node_env],
                         capture_output=True, text=True, timeout=300, check=False, cwd=checkout,
                         env={**os.environ, **(env or {})})
    line = next((x for x in out.stdout.splitlines() if x.startswith("RESULT ")), None)
    if line is None:
        return {"failed": (out.stdout + out.stderr)[-800:]}
    _, _, ratio, graph, peer = line.split()
    return {"ratio": float(ratio), "graph_steps_s": float(graph), "peer_steps_s": float(peer)}


# --------------------------------------------------------------------------- timing


def rate(fn: Callable[[], Any], seconds: float, *, min_calls: int = 1, warmup: int = 0) -> float:
    """Calls of ``fn`` per second over at least ``seconds`` and ``min_calls`` calls, after
    ``warmup`` untimed calls."""
    for _ in range(warmup):
        fn()
    n, t0 = 0, time.perf_counter()
    while True:
        fn()
        n += 1
        dt = time.perf_counter() - t0
        if dt >= seconds and n >= min_calls:
            return n / dt


def in_turn(round_: int, sides: Iterable[T]) -> list[T]:
    """``sides`` in their order on even rounds, reversed on odd ones: machine drift hits each alike."""
    order = list(sides)
    return order if round_ % 2 == 0 else order[::-1]


def alternating_rounds(rounds: int, sides: Iterable[str], run: Callable[[str], dict]) -> list[dict[str, dict]]:
    """``rounds`` rounds of ``run(side)`` for every side, in turn (:func:`in_turn`); each round printed
    as it ends (a side's ``ratio``, or "failed" when its run gave none)."""
    order, out = list(sides), []
    for r in range(rounds):
        row = {side: run(side) for side in in_turn(r, order)}
        out.append(row)
        print(f"round {r + 1}: " + "  ".join(f"{s} {v['ratio']:.3f}" if "ratio" in v else f"{s} failed"
                                             for s, v in row.items()), flush=True)
    return out


def median(values: Iterable[float | None]) -> float | None:
    """Median of the values that are not None; None when there is none."""
    got = [v for v in values if v is not None]
    return statistics.median(got) if got else None


def median_over(rows: Iterable[T], f: Callable[[T], float]) -> float:
    """Median of ``f(row)`` over the rounds (a ratio per round, then the median)."""
    return statistics.median(f(row) for row in rows)


def medians(rows: Sequence[dict[str, Any]], keys: Iterable[str] | None = None) -> dict[str, Any]:
    """``{key: median of row[key] over the rounds}``; keys default to the first round's."""
    return {k: statistics.median(row[k] for row in rows) for k in (rows[0] if keys is None else keys)}


# --------------------------------------------------------------------------- the result file


def parser(doc: str | None, script: str) -> argparse.ArgumentParser:
    """The script's command line, its docstring as help, with ``--out`` (default: ``NAME.json``
    next to ``script``)."""
    ap = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    out = Path(script).resolve().with_suffix(".json")
    ap.add_argument("--out", type=Path, default=out, help=f"result file (default: {rel(out)})")
    return ap


def rel(path: str | Path) -> str:
    """``path`` relative to the checkout when inside it, else its name: no machine paths in results."""
    p = Path(path).resolve()
    return p.relative_to(REPO).as_posix() if p.is_relative_to(REPO) else p.name


def params(args: argparse.Namespace) -> dict[str, Any]:
    """The parsed arguments, paths relative to the checkout."""
    return {k: rel(v) if isinstance(v, Path) else v for k, v in vars(args).items()}


def header(script: str, versions: dict[str, str] | None = None, **machine: Any) -> dict[str, Any]:
    """The fields every result starts with: ``benchmark`` (the script, relative to the checkout),
    ``timestamp_utc``, ``machine`` (platform, processor, CPUs, and ``machine``'s extras) and
    ``versions`` (``skillgraph.seeding.versions()`` and ``versions``'s extras)."""
    from skillgraph.seeding import versions as project_versions

    return {"benchmark": rel(script),
            "timestamp_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "machine": {"platform": platform.platform(), "processor": platform.processor(),
                        "cpus": os.cpu_count()} | machine,
            "versions": project_versions() | (versions or {})}


def save(result: dict[str, Any], out: Path, watch: LoadWatch) -> dict[str, Any]:
    """Stop ``watch``: its load report into ``result["machine_load"]``, ``goals_met`` judged by it
    (``machine_load.finish``); then write ``result`` to ``out`` as JSON and say where."""
    finish(watch, result)
    out.write_text(json.dumps(result, indent=2, default=str) + "\n")
    print(f"saved {rel(out) if out.resolve().is_relative_to(REPO) else out}", flush=True)
    return result
