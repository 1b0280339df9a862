"""What the Foxglove live view costs a lockstep run: the same run with and without it.

    python bench/foxglove.py          # ~3 minutes, writes bench/foxglove.json

Task ABCD on the node graph (lockstep, the shipped skills, ``--policy n-gmm``, the static
camera every 2 control steps), ``--rounds`` rounds, each running, in turn: without the live
view; with ``--foxglove`` and nobody connected; with ``--foxglove`` and a WebSocket client
(in this process, on a thread) subscribed to every channel it advertises. Measured: the
run's wall time from the launcher's start to its exit (``skillgraph run`` as a subprocess),
medians; the ratios to the run without the view; the messages the client received.

Goal (issue 17): the live server adds <= 10 % to a lockstep run's wall time.
"""

from __future__ import annotations

import asyncio
import json
import os
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import benchlib  # bench/benchlib.py, first: it puts this checkout on sys.path


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _client(port: int, stop: threading.Event, counts: dict) -> None:
    """Subscribe to everything the server advertises; count the messages until ``stop``."""
    from ros_nodes.foxglove_client import watch

    try:
        _, got = asyncio.run(watch(port, time.monotonic() + 300, alive=lambda: not stop.is_set()))
    except ConnectionError:
        return
    counts["messages"] = sum(len(v) for v in got.values())
    counts["bytes"] = sum(len(m) for v in got.values() for m in v)


def _run(out: Path, foxglove: bool, client: bool) -> tuple[float, dict]:
    port = _free_port()
    cmd = [sys.executable, "-m", "ros_nodes.launch.launcher", "run", "--task", "ABCD", "--policy", "n-gmm",
           "--camera-every", "2", "--out", str(out)] + (["--foxglove", str(port)] if foxglove else [])
    counts = {"messages": 0, "bytes": 0}
    stop = threading.Event()
    thread = threading.Thread(target=_client, args=(port, stop, counts), daemon=True) if client else None
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env={**os.environ, "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"})
    if thread:
        thread.start()
    text = proc.communicate(timeout=300)[0]
    wall = time.perf_counter() - t0
    stop.set()
    if thread:
        thread.join(timeout=5)
    if proc.returncode != 0 or "4/4 skills completed" not in text:
        raise SystemExit(f"run failed (exit {proc.returncode}):\n{text[-2000:]}")
    return wall, counts


def main() -> int:
    ap = benchlib.parser(__doc__, __file__)
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    load_watch = benchlib.start()
    rounds = []
    with tempfile.TemporaryDirectory() as d:
        for r in range(args.rounds):
            row = {}
            for name, fox, cli in (("plain", False, False), ("foxglove_idle", True, False),
                                   ("foxglove_client", True, True)):
                wall, counts = _run(Path(d) / f"{name}{r}", fox, cli)
                row[name] = round(wall, 3)
                if cli:
                    row["client_messages"] = counts["messages"]
                    row["client_bytes"] = counts["bytes"]
            rounds.append(row)
            print(f"round {r}: {row}", flush=True)
    med = benchlib.medians(rounds, ("plain", "foxglove_idle", "foxglove_client"))
    ratios = {"foxglove_idle_over_plain": round(med["foxglove_idle"] / med["plain"], 3),
              "foxglove_client_over_plain": round(med["foxglove_client"] / med["plain"], 3)}
    result = benchlib.header(__file__) | {
        "params": {"task": "ABCD", "policy": "n-gmm", "mode": "lockstep", "camera_every": 2,
                   "rounds": args.rounds, "wall": "launcher start to exit (subprocess)"},
        "wall_s_median": med, "ratios": ratios,
        "goals_met": {"live server adds <= 10 % (client subscribed to everything)":
                      ratios["foxglove_client_over_plain"] <= 1.10},
        "rounds": rounds}
    benchlib.save(result, args.out, load_watch)
    print(json.dumps({k: result[k] for k in ("wall_s_median", "ratios", "goals_met")}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
