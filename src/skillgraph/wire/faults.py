"""What the graph's nodes count when input is bad, and when a run's result cannot be trusted.

Any process on the ROS domain may publish anything on any topic. The nodes never let a
malformed, stale, duplicate or foreign message take a step (see each node's docstring);
they count it under one of the names below and go on with their last good state. At the
end each node writes its counters as a *fault report* (``write_report``: one JSON file per
node in the folder named by ``$SKILLGRAPH_REPORT_DIR``, which the launcher sets), and the
launcher sums them (``summarize``): a run with any of the :data:`FAULTS` counted, or a node
that left no report, is one whose result cannot be trusted, and the launcher says so and
exits non-zero.

Counters outside :data:`FAULTS` (steps, deltas published, states repeated for a late
joiner...) are bookkeeping, reported but harmless.
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from skillgraph.atomic_write import write_text_atomic

__all__ = [
    "FAULTS",
    "FUTURE_MARGIN_NS",
    "REPORT_DIR_ENV",
    "FaultSummary",
    "RejectLog",
    "read_failure",
    "read_reports",
    "summarize",
    "write_failure",
    "write_report",
]

REPORT_DIR_ENV = "SKILLGRAPH_REPORT_DIR"
# A message stamped further ahead of the run's own time than this is not from this run
# (the executor, refiner and sequencer drop and count it as ``future_stamps``).
FUTURE_MARGIN_NS = 10 * 10**9

# Counter name -> what it means for the run. Any of these above zero: the result is not trusted.
FAULTS: dict[str, str] = {
    "malformed_targets": "malformed pose targets or gripper commands (NaN/inf, zero quaternion, wrong frame)",
    "duplicate_targets": "a second pose target for a step already taken (a second publisher?)",
    "timeouts": "the sim stepped without a command for the step (the result depends on timing)",
    "wait_timeouts": "the executor went on without the step's progress or delta (the result depends on timing)",
    "deltas_rejected": "parameter deltas rejected (malformed, out of bounds, for another skill)",
    "duplicate_deltas": "a second delta for a decision that already had one (a second publisher?)",
    "stale_deltas": "deltas for steps already executed",
    "unknown_skills": "activations of a skill id the executor does not know",
    "decisions_skipped": "refiner decisions skipped (observation gone, unknown skill)",
    "repaired": "refiner decisions where the policy raised or returned NaN/inf (the zero delta was used)",
    "malformed_inputs": "malformed observations, progress or scene states",
    "future_stamps": "messages stamped far ahead of the run's time",
    "foreign_publishers": "publishers on a loop topic besides the node the graph expects",
    "malformed": "malformed messages (SAC-Q nodes)",
    "policy_errors": "SAC-Q actor decisions where the policy failed",
    "unexpected_actions": "SAC-Q actions for a step already taken or not yet observed (a second publisher?)",
    "duplicate_intentions": "a second, different SAC-Q intention for a segment (a second publisher?)",
    "duplicate_progress": "a second, different sequencer progress for a step (a second publisher?)",
    "safety_estop_holds": "control steps held by the e-stop (the task did not run as the policy would)",
    "safety_lead": "pose targets too far from the measured pose, shortened by the safety layer",
    "safety_speed": "pose target steps over the safety speed limit, shortened",
    "safety_accel": "pose target steps over the safety acceleration limit, shortened",
}


@dataclass
class FaultSummary:
    """The fault reports of one run: per-node counters, their sums, and why it is not trusted."""

    per_node: dict[str, dict[str, int]] = field(default_factory=dict)
    totals: dict[str, int] = field(default_factory=dict)
    untrusted: list[str] = field(default_factory=list)  # one line per reason; empty: trusted

    @property
    def trusted(self) -> bool:
        return not self.untrusted

    def table(self) -> str:
        """What the launcher prints: the faults summed over all nodes, then any reason."""
        faults = {k: v for k, v in self.totals.items() if k in FAULTS and v}
        lines = ["faults (all nodes): " + (", ".join(f"{k}={v}" for k, v in sorted(faults.items())) or "none")]
        lines += [f"  NOT TRUSTED: {why}" for why in self.untrusted]
        return "\n".join(lines)


def write_report(node_name: str, counters: Mapping[str, int], exit_code: int,
                 directory: str | os.PathLike[str] | None = None) -> Path | None:
    """Write ``<dir>/<node_name>.json`` (dir: ``directory`` or ``$SKILLGRAPH_REPORT_DIR``).

    Returns the path, or None when no folder is set (a node started by hand). The file is
    written whole or not at all (``skillgraph.atomic_write``); OSError names it when it cannot be.
    """
    folder = directory or os.environ.get(REPORT_DIR_ENV)
    if not folder:
        return None
    path = Path(folder) / f"{node_name}.json"
    write_text_atomic(path, json.dumps({"node": node_name, "exit_code": int(exit_code),
                                        "counters": {k: int(v) for k, v in counters.items()}}, sort_keys=True) + "\n")
    return path


def _failure_path(folder: str | os.PathLike[str], node_name: str, transition: str) -> Path:
    # Not *.json: read_reports takes every .json in the folder for a node's fault report.
    return Path(folder) / f"{node_name}.{transition}-failed.txt"


def write_failure(node_name: str, transition: str, reason: str,
                  directory: str | os.PathLike[str] | None = None) -> Path | None:
    """Leave why a lifecycle ``transition`` (configure, activate) of ``node_name`` failed, for the
    launcher's lifecycle manager: ChangeState answers only success or not. Where and when as
    :func:`write_report` (None: no folder set)."""
    folder = directory or os.environ.get(REPORT_DIR_ENV)
    if not folder:
        return None
    path = _failure_path(folder, node_name, transition)
    write_text_atomic(path, reason.strip() + "\n")
    return path


def read_failure(directory: str | os.PathLike[str], node_name: str, transition: str) -> str | None:
    """The reason :func:`write_failure` left, or None when there is none (or it cannot be read)."""
    try:
        return _failure_path(directory, node_name, transition).read_text(encoding="utf-8", errors="replace").strip()
    except OSError:
        return None


def read_reports(directory: str | os.PathLike[str]) -> dict[str, dict[str, Any]]:
    """Every ``<node>.json`` report in ``directory``: node -> {"exit_code", "counters"}.

    A report that cannot be read is returned as ``{"error": ...}`` (named by file), never
    skipped: a missing or unreadable report is itself a reason not to trust the run.
    """
    out: dict[str, dict[str, Any]] = {}
    folder = Path(directory)
    if not folder.is_dir():
        return out
    for path in sorted(folder.glob("*.json")):
        try:
            data = json.loads(path.read_text())
            counters = data["counters"]
            if not isinstance(counters, dict) or not all(isinstance(v, int) for v in counters.values()):
                raise ValueError("counters must map names to integers")
            out[path.stem] = {"exit_code": int(data["exit_code"]), "counters": counters}
        except (OSError, ValueError, KeyError, TypeError) as exc:
            out[path.stem] = {"error": f"{path.name}: {exc}"}
    return out


def summarize(reports: Mapping[str, Mapping[str, Any]], expected: Mapping[str, int | None]) -> FaultSummary:
    """Sum ``reports`` (from :func:`read_reports`) over the nodes; ``expected``: node -> exit code
    the launcher saw (None: still running or never started). Untrusted when any fault counter
    is above zero, a node left no (readable) report, or a node's exit code is not 0."""
    s = FaultSummary()
    for name, report in reports.items():
        if "error" in report:
            s.untrusted.append(f"{name}: unreadable fault report ({report['error']})")
            continue
        s.per_node[name] = dict(report["counters"])
        for k, v in report["counters"].items():
            s.totals[k] = s.totals.get(k, 0) + v
            if k in FAULTS and v:
                s.untrusted.append(f"{name}: {k}={v} -- {FAULTS[k]}")
    for name, code in expected.items():
        if name not in reports:
            s.untrusted.append(f"{name}: no fault report (killed, or it crashed before its shutdown; "
                               f"exit code {code})")
        elif code not in (0, None):
            s.untrusted.append(f"{name}: exit code {code}")
    return s


class RejectLog:
    """Rate-limited warnings for rejected input: the first ``burst`` of each kind in full,
    then one line per ``every_s`` saying how many more came. A flood of bad messages costs
    a counter increment each, not a log line each (6 MB of log for one flood, before).

    ``log`` is the node's ``logger.warning``; ``clock`` is injectable for tests.
    """

    def __init__(self, log: Callable[[str], object], burst: int = 5, every_s: float = 5.0,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self._log = log
        self._burst = burst
        self._every_s = every_s
        self._clock = clock
        self._seen: dict[str, int] = {}
        self._suppressed: dict[str, int] = {}
        self._last_summary: dict[str, float] = {}
        self.lines = 0  # log lines written (what the flood test checks)

    def count(self, counters: dict[str, int], counter: str, kind: str, message: str) -> None:
        """One rejected input: ``counters[counter]`` goes up by one and ``message`` is logged as ``kind``."""
        counters[counter] = counters.get(counter, 0) + 1
        self.warn(kind, message)

    def warn(self, kind: str, message: str) -> None:
        n = self._seen.get(kind, 0) + 1
        self._seen[kind] = n
        if n <= self._burst:
            self._emit(message + (f" (further '{kind}' rejects are summarised every {self._every_s:g} s)"
                                  if n == self._burst else ""))
            self._last_summary[kind] = self._clock()
            return
        self._suppressed[kind] = self._suppressed.get(kind, 0) + 1
        now = self._clock()
        if now - self._last_summary.get(kind, -math.inf) >= self._every_s:
            self.flush(kind, now)

    def flush(self, kind: str | None = None, now: float | None = None) -> None:
        """Say how many rejects of ``kind`` (default: every kind) went unlogged, and reset."""
        now = self._clock() if now is None else now
        for k in [kind] if kind is not None else list(self._suppressed):
            count = self._suppressed.pop(k, 0)
            if count:
                self._emit(f"{count} more '{k}' rejects ({self._seen[k]} in all)")
            self._last_summary[k] = now

    def _emit(self, message: str) -> None:
        self.lines += 1
        self._log(message)
