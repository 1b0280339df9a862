"""bench/machine_load.py: a benchmark on a busy machine claims no goal (issue 18); bench/benchlib.py is the one
place that edits sys.path (issue 27)."""

from __future__ import annotations

import ast
import importlib.util
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def machine_load():
    spec = importlib.util.spec_from_file_location("machine_load", REPO / "bench" / "machine_load.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_goals_are_claimed_only_on_a_quiet_machine(machine_load):
    quiet = {"quiet": True, "busy_because": []}
    busy = {"quiet": False, "busy_because": ["1-minute load 3.10 before the run > 1.5 (0.75 per CPU)"]}
    goals = {"graph_at_least_0.5x": True, "recorder_at_least_0.8x": False}
    assert machine_load.judge(goals, quiet) == goals
    judged = machine_load.judge(goals, busy)
    assert judged["graph_at_least_0.5x"] == ("not judged (busy machine: 1-minute load 3.10 before the run > 1.5 "
                                            "(0.75 per CPU)); would be True")
    assert judged["recorder_at_least_0.8x"].endswith("would be False")


def test_a_detached_busy_process_counts_as_foreign_and_our_own_children_do_not(machine_load):
    # Our own child's CPU is the benchmark's; a process outside our tree is someone else's.
    ours = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    # Double fork: the loop's parent exits at once, so it is no descendant of this process.
    out = subprocess.run(["sh", "-c", f"{sys.executable} -c 'while True: pass' >/dev/null 2>&1 & echo $!"],
                         capture_output=True, text=True, timeout=10)
    foreign = int(out.stdout.strip())
    try:
        procs = machine_load._processes()
        tree = machine_load._ours(procs, os.getpid())
        assert ours.pid in tree and foreign not in tree
        with machine_load.LoadWatch(period_s=0.2) as watch:
            time.sleep(2.0)
        report = watch.report()
    finally:
        ours.kill()
        ours.wait(timeout=10)
        os.kill(foreign, signal.SIGKILL)
    # One busy loop of its own: most of a core on 2 cores, whatever else runs.
    assert report["foreign_cpu_cores"] >= 0.3, report
    assert not report["quiet"] and any("other processes used" in r for r in report["busy_because"]), report
    keys = ["loadavg_1m"] + ["cpu_pressure_some_avg10"] * Path("/proc/pressure/cpu").is_file()
    for key in keys:
        assert key in report["before"] and key in report["after"], report


def _edits_sys_path(tree: ast.AST) -> list[str]:
    """``sys.path.insert(...)`` and any other call on, or assignment to, ``sys.path``."""
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and \
                ast.unparse(node.func.value) == "sys.path":
            found.append(f"{node.lineno}: {ast.unparse(node)}")
        elif isinstance(node, ast.Assign | ast.AugAssign):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            found += [f"{node.lineno}: {ast.unparse(t)} = ..." for t in targets
                      if ast.unparse(t).startswith(("sys.path[", "sys.path ")) or ast.unparse(t) == "sys.path"]
    return found


def test_only_the_common_module_edits_sys_path():
    # Every bench script gets the checkout on sys.path by importing bench/benchlib.py (directly or
    # through bench/graph.py), never by editing it itself.
    scripts = sorted(p for p in (REPO / "bench").glob("*.py") if p.name not in ("benchlib.py", "machine_load.py"))
    assert len(scripts) >= 12, scripts
    edits, missing = {}, []
    for path in scripts:
        tree = ast.parse(path.read_text(), str(path))
        if found := _edits_sys_path(tree):
            edits[path.name] = found
        imported = {alias.name for node in ast.walk(tree) if isinstance(node, ast.Import) for alias in node.names}
        if not imported & {"benchlib", "graph"}:
            missing.append(path.name)
    assert not edits, f"sys.path edited outside bench/benchlib.py: {edits}"
    assert not missing, f"bench scripts that import neither benchlib nor graph: {missing}"
    assert _edits_sys_path(ast.parse((REPO / "bench" / "benchlib.py").read_text()))
