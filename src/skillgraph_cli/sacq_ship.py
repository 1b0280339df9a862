"""Ship a trained SAC-Q agent: the actor, its observation normaliser and its scheduler, for acting.

    python -m skillgraph_cli.sacq_ship recordings/train/ladder/d-assembly-cues-sacq-bc1-w256-s0 \\
        --out policies/sac_q_assembly

Reads the training run's ``agent/`` (or an agent folder itself) and writes ``OUT/agent/``
without the critics and the optimisers' state, the part a robot never runs (for the gear
assembly's 19 heads 26 MB of 28), plus ``OUT/training_summary.json``, the run's
``summary.json`` (less the scheduler's table, which is ``agent/scheduler.json``), when the
run has one. The shipped agent acts, and ``sacq_eval``, the graph's
actor and ``skillgraph run`` take it; training from it is refused (train from the run itself).
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

from skillgraph.errors import SkillgraphError
from skillgraph.jsonfile import read_json


def ship(source: Path, out: Path) -> Path:
    """Write the acting-only copy of ``source`` (a run folder or its agent/) to ``out/agent``; returns it."""
    from skillgraph.sacq.agent import SACQAgent
    from skillgraph.sacq.train import load_checkpoint

    agent_dir = source / "agent" if (source / "agent" / "config.json").is_file() else source
    if not (agent_dir / "config.json").is_file():
        raise SkillgraphError(f"{source} is neither a SAC-Q training run nor its agent/ (no config.json)")
    agent, scheduler = load_checkpoint(agent_dir)
    if agent.acting_only:
        raise SkillgraphError(f"{agent_dir} is already an acting-only agent")
    _, meta = SACQAgent.read_config(agent_dir)
    target = out / "agent"
    if target.exists():
        shutil.rmtree(target)
    agent.save(target, extra=meta.get("extra", {}), acting_only=True)
    if scheduler is not None:
        shutil.copy2(agent_dir / "scheduler.json", target / "scheduler.json")
    if (source / "summary.json").is_file():
        summary = read_json(source / "summary.json", "training summary")
        summary.pop("scheduler", None)  # its table is agent/scheduler.json, whole
        (out / "training_summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    return target


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m skillgraph_cli.sacq_ship", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("source", type=Path, help="a skillgraph-train sac-q output folder, or its agent/")
    ap.add_argument("--out", type=Path, required=True, help="folder to write agent/ (and training_summary.json) in")
    args = ap.parse_args(argv)
    try:
        target = ship(args.source, args.out)
    except SkillgraphError as exc:
        print(f"sacq_ship: error: {exc}", file=sys.stderr)
        return 2
    size = sum(f.stat().st_size for f in target.iterdir()) / 1e6
    print(f"shipped {target} ({size:.1f} MB, acting only)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
