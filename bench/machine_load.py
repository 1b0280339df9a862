"""How busy the machine was while a benchmark ran, and whether its goals may be judged.

Every benchmark in ``bench/`` compares against a peer in the same run, but a ratio taken
while other jobs load the machine can still flatter one side (a training job on the 2
cores slowed the in-process loop more than the graph: 0.63x busy, 0.35x quiet). So each
benchmark records, next to its results:

* the 1-minute load average and the CPU pressure (``/proc/pressure/cpu``, "some" avg10)
  **before** it starts and **after** it ends (after includes the benchmark's own load);
* **other processes' CPU** during the run: every second the CPU time of each process that
  is neither this one nor one of its descendants is sampled, and the sum of their
  increases over the wall time is "foreign cores" -- the load average cannot tell the
  benchmark's own processes from someone else's, this can.

The machine counts as quiet when the load before was at most ``QUIET_LOAD_PER_CPU`` per
CPU (1.5 on 2 cores, the rule of issue 18) and other processes used at most
``QUIET_FOREIGN_CPU`` cores on average. On a busy machine :func:`judge` does not claim
any goal: each is reported as not judged, with the reason, next to what it would be.

    with LoadWatch() as load:
        ... measure ...
    result["machine_load"] = load.report()
    result["goals_met"] = judge(goals, load.report())
"""

from __future__ import annotations

import os
import threading
import time
from typing import Any

__all__ = ["QUIET_FOREIGN_CPU", "QUIET_LOAD_PER_CPU", "LoadWatch", "finish", "judge", "snapshot", "start"]

QUIET_LOAD_PER_CPU = 0.75  # 1.5 on the 2-core machine
QUIET_FOREIGN_CPU = 0.5  # cores used by other processes, on average over the run
_TICKS = os.sysconf("SC_CLK_TCK")


def _read(path: str) -> str | None:
    try:
        with open(path) as f:
            return f.read()
    except OSError:
        return None


def snapshot() -> dict[str, Any]:
    """Load averages and CPU pressure now."""
    out: dict[str, Any] = {"time": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "cpus": os.cpu_count()}
    load = _read("/proc/loadavg")
    if load:
        one, five, fifteen = (float(x) for x in load.split()[:3])
        out.update(loadavg_1m=one, loadavg_5m=five, loadavg_15m=fifteen)
    pressure = _read("/proc/pressure/cpu")
    if pressure:
        for line in pressure.splitlines():
            kind, *fields = line.split()
            values = dict(f.split("=") for f in fields)
            out[f"cpu_pressure_{kind}_avg10"] = float(values["avg10"])
            out[f"cpu_pressure_{kind}_avg60"] = float(values["avg60"])
    return out


def _processes() -> dict[int, tuple[int, int]]:
    """pid -> (parent pid, CPU ticks used: user + system) of every readable process."""
    out = {}
    for name in os.listdir("/proc"):
        if not name.isdigit():
            continue
        stat = _read(f"/proc/{name}/stat")
        if not stat:
            continue
        fields = stat.rsplit(")", 1)[1].split()  # after the command name, which may hold spaces
        out[int(name)] = (int(fields[1]), int(fields[11]) + int(fields[12]))
    return out


def _ours(procs: dict[int, tuple[int, int]], root: int) -> set[int]:
    children: dict[int, list[int]] = {}
    for pid, (ppid, _) in procs.items():
        children.setdefault(ppid, []).append(pid)
    ours, todo = set(), [root]
    while todo:
        pid = todo.pop()
        if pid not in ours:
            ours.add(pid)
            todo += children.get(pid, [])
    return ours


class LoadWatch:
    """Context manager: the machine's load before and after, and other processes' CPU during."""

    def __init__(self, period_s: float = 1.0) -> None:
        self._period_s = period_s
        self._stop = threading.Event()
        self._foreign_ticks = 0
        self._last: dict[int, int] = {}
        self.before: dict[str, Any] = {}
        self.after: dict[str, Any] = {}
        self._t0 = self._t1 = 0.0

    def _sample(self) -> None:
        procs = _processes()
        ours = _ours(procs, os.getpid())
        last, self._last = self._last, {}
        for pid, (_, ticks) in procs.items():
            if pid in ours:
                continue
            self._last[pid] = ticks
            # A process seen before: its increase; a new one: counted from the next sample on
            # (its CPU before we saw it may predate the run).
            if pid in last:
                self._foreign_ticks += max(0, ticks - last[pid])

    def _run(self) -> None:
        while not self._stop.wait(self._period_s):
            self._sample()

    def __enter__(self) -> LoadWatch:
        self.before = snapshot()
        self._t0 = time.monotonic()
        self._sample()
        self._thread = threading.Thread(target=self._run, name="load-watch", daemon=True)
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()
        self._sample()
        self._t1 = time.monotonic()
        self.after = snapshot()

    def report(self) -> dict[str, Any]:
        """What to store in the benchmark's JSON (``quiet`` and why)."""
        wall = max(self._t1 - self._t0, 1e-9)
        foreign = self._foreign_ticks / _TICKS / wall
        cpus = self.before.get("cpus") or 1
        limit = QUIET_LOAD_PER_CPU * cpus
        load = self.before.get("loadavg_1m", 0.0)
        reasons = []
        if load > limit:
            reasons.append(f"1-minute load {load:.2f} before the run > {limit:g} ({QUIET_LOAD_PER_CPU} per CPU)")
        if foreign > QUIET_FOREIGN_CPU:
            reasons.append(f"other processes used {foreign:.2f} cores during the run > {QUIET_FOREIGN_CPU}")
        return {"before": self.before, "after": self.after, "wall_s": round(wall, 1),
                "foreign_cpu_cores": round(foreign, 3), "quiet": not reasons, "busy_because": reasons,
                "rule": f"quiet: load before <= {limit:g} and other processes <= {QUIET_FOREIGN_CPU} cores"}


def judge(goals: dict[str, Any], load: dict[str, Any]) -> dict[str, Any]:
    """``goals`` as measured on a quiet machine; on a busy one, none is claimed."""
    if load["quiet"]:
        return dict(goals)
    why = "; ".join(load["busy_because"])
    return {name: f"not judged (busy machine: {why}); would be {value}" for name, value in goals.items()}


def start() -> LoadWatch:
    """A started :class:`LoadWatch` (for a ``main`` that cannot wrap its body in ``with``)."""
    return LoadWatch().__enter__()


def finish(watch: LoadWatch, result: dict[str, Any]) -> dict[str, Any]:
    """Stop ``watch``; put its report into ``result["machine_load"]`` and judge ``result["goals_met"]``."""
    watch.__exit__(None, None, None)
    load = watch.report()
    result["machine_load"] = load
    if "goals_met" in result:
        result["goals_met"] = judge(result["goals_met"], load)
    if not load["quiet"]:
        print(f"busy machine ({'; '.join(load['busy_because'])}): no goal is claimed from this run", flush=True)
    return result
