"""What a real robot's timing costs: the shipped agent on the free-running graph with a latency
injected on every pose target (the executor's ``target_latency_ms``: 0, 5, 20, 50 ms).

    python recordings/eval/latency/latency_table.py            # -> runs.jsonl (resumable), latency_table.json

The sim steps at 30 Hz real time with the newest target it has (free mode), as a robot's
controller would; the executor publishes each target the latency later. The paper's eight
four-skill tasks from seed 61000 (not used to tune or train anything), the shipped
SAC-N-GMM agent, entry moves on. Each run's skills completed in order and whether the run was
trusted (no fault); one JSON line per run in runs.jsonl, skipped when already there.
"""

from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

import numpy as np

from ros_nodes.launch.launcher import run_task
from skillgraph.seeding import versions
from skillgraph.skill_ids import EVAL_TASKS

HERE = Path(__file__).resolve().parent
LATENCIES_MS = (0, 5, 20, 50)
SEEDS = (61000,)


def main() -> int:
    runs_file = HERE / "runs.jsonl"
    done = {(r["latency_ms"], r["task"], r["seed"]): r for r in map(json.loads, runs_file.read_text().splitlines())} \
        if runs_file.exists() else {}
    with tempfile.TemporaryDirectory() as out:
        for latency in LATENCIES_MS:
            for task in EVAL_TASKS:
                for seed in SEEDS:
                    if (latency, task, seed) in done:
                        continue
                    res = run_task(task, seed, policy="sac-n-gmm", mode="free", latency_ms=latency, out=out,
                                   log=lambda *_: None)
                    row = {"latency_ms": latency, "task": task, "seed": seed,
                           "completed": (res.result or {}).get("completed"), "trusted": res.faults.trusted,
                           "died": res.died}
                    done[(latency, task, seed)] = row
                    with runs_file.open("a") as f:
                        f.write(json.dumps(row) + "\n")
                    print(row, file=sys.stderr, flush=True)
    table = {}
    for latency in LATENCIES_MS:
        rows = [done[(latency, t, s)] for t in EVAL_TASKS for s in SEEDS]
        table[str(latency)] = {"per_task": {t: float(np.mean([done[(latency, t, s)]["completed"] or 0 for s in SEEDS]))
                                            for t in EVAL_TASKS},
                               "mean_completed": float(np.mean([r["completed"] or 0 for r in rows])),
                               "runs": len(rows), "untrusted": sum(not r["trusted"] for r in rows)}
    (HERE / "latency_table.json").write_text(json.dumps(
        {"policy": "sac-n-gmm (policies/sac_n_gmm/agent)", "mode": "free (30 Hz real time)", "seeds": list(SEEDS),
         "latencies_ms": list(LATENCIES_MS), "versions": versions(), "table": table}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
