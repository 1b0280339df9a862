"""Where along the task a SAC-Q head fails: its rewards from starts along the scripted expert's path.

    python -m skillgraph_cli.sacq_phases recordings/train/ladder/c-shaft_a-sacq-bc1-w256-xi150-s0/agent \\
        --expert-steps 0 30 40 45 --episodes 20 --first-seed 800000 --out recordings/eval/assembly/phases/xi150

For each ``--expert-steps`` k, ``--episodes`` episodes from reset seeds ``--first-seed ...``: the
scene's scripted expert acts k times (``reset(options={"expert_steps": k})``), then the agent's
main head (``--head``: another) acts for the rest of the episode (the horizon minus k), greedily
and sampling. Reported per start: the fraction of episodes in which each intention's reward
fired, and where the expert's k actions left it (which rewards held at the start). A head that
succeeds from late starts and fails from early ones fails in the phase between them.
Writes ``phases.json`` (with the seeds, the agent's provenance and the versions) and
``phases.png`` (start x intention, greedy).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from skillgraph.atomic_write import write_text_atomic
from skillgraph.errors import SkillgraphError
from skillgraph.seeding import check_seed, make_rng, versions


def phase_rates(agent: Any, env: Any, head: int, starts: list[int], seeds: list[int], greedy: bool,
                rng: np.random.Generator) -> list[dict[str, Any]]:
    """Per expert start k: the rewards holding at the start and those the head fired after it
    (fractions of the episodes, in the env's intention order)."""
    names, horizon = tuple(env.intentions), int(env.max_steps)
    rows = []
    for k in starts:
        at_start, fired = np.zeros(len(names)), np.zeros(len(names))
        for seed in seeds:
            obs, info = env.reset(seed=seed, options={"expert_steps": k} if k else None)
            at_start += np.asarray(info["rewards"]) > 0
            hit = np.zeros(len(names), bool)
            for _ in range(horizon - k):
                action, _ = agent.act(obs, head, rng, greedy=greedy)
                obs, _, _, _, info = env.step(action)
                hit |= np.asarray(info["rewards"]) > 0
            fired += hit
        def rates(counts: np.ndarray) -> dict[str, float]:
            return dict(zip(names, (counts / len(seeds)).round(3).tolist(), strict=True))

        rows.append({"expert_steps": k, "held_at_start": rates(at_start), "fired": rates(fired)})
    return rows


def _plot(rows: list[dict[str, Any]], names: tuple[str, ...], path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")  # headless
    import matplotlib.pyplot as plt

    grid = np.array([[r["fired"][n] for n in names] for r in rows])
    fig, ax = plt.subplots(figsize=(1.0 + 0.55 * len(names), 1.2 + 0.4 * len(rows)))
    ax.imshow(grid, vmin=0, vmax=1, cmap="viridis", aspect="auto")
    ax.set_xticks(range(len(names)), names, rotation=60, ha="right", fontsize=8)
    ax.set_yticks(range(len(rows)), [str(r["expert_steps"]) for r in rows])
    ax.set_ylabel("expert actions first")
    for (i, j), v in np.ndenumerate(grid):
        ax.text(j, i, f"{v:.2f}", ha="center", va="center", fontsize=7, color="w" if v < 0.6 else "k")
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m skillgraph_cli.sacq_phases", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("agent", type=Path, help="agent folder (a training run's agent/)")
    ap.add_argument("--expert-steps", type=int, nargs="+", required=True, metavar="K",
                    help="starts: expert actions before the head takes over (0: the plain start)")
    ap.add_argument("--episodes", type=int, default=20, help="episodes per start and mode (default 20)")
    ap.add_argument("--first-seed", type=int, default=800_000, help="first reset seed (default 800000, tuning)")
    ap.add_argument("--head", default=None, help="intention whose head acts (default: the main one)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the sampled actions (default 0)")
    ap.add_argument("--out", type=Path, default=None, help="folder for phases.json and phases.png")
    return ap


def run(args: argparse.Namespace) -> dict[str, Any]:
    from skillgraph_cli.sacq_eval import agent_and_env

    if args.episodes < 1 or any(k < 0 for k in args.expert_steps):
        raise SkillgraphError("--episodes must be >= 1 and every --expert-steps >= 0")
    seed = check_seed(args.seed, "--seed")
    agent, env, env_id = agent_and_env(args.agent)
    cfg = agent.cfg
    if args.head is not None and args.head not in cfg.intentions:
        env.close()
        raise SkillgraphError(f"--head {args.head!r} is not an intention of the agent ({', '.join(cfg.intentions)})")
    head = cfg.main_index if args.head is None else cfg.intentions.index(args.head)
    too_long = [k for k in args.expert_steps if k >= env.max_steps]
    if too_long:
        env.close()
        raise SkillgraphError(f"--expert-steps {too_long} leave no action of the {env.max_steps}-action horizon")
    seeds = list(range(args.first_seed, args.first_seed + args.episodes))
    t0 = time.perf_counter()
    try:
        modes = {mode: phase_rates(agent, env, head, args.expert_steps, seeds, mode == "greedy",
                                   make_rng(seed, "--seed")) for mode in ("greedy", "sampled")}
    finally:
        env.close()
    command = " ".join(["python -m skillgraph_cli.sacq_phases", *sys.argv[1:]])
    return {"command": command, "agent": str(args.agent), "env": env_id, "head": cfg.intentions[head],
            "seeds": f"{seeds[0]}..{seeds[-1]}", "action_seed": seed, "horizon": cfg.horizon,
            "provenance": cfg.extra, "modes": modes, "wall_s": round(time.perf_counter() - t0, 1),
            "versions": versions()}


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        result = run(args)
    except (SkillgraphError, OSError) as exc:
        print(f"sacq_phases: {exc}", file=sys.stderr)
        return 2
    names = tuple(result["modes"]["greedy"][0]["fired"])
    for mode, rows in result["modes"].items():
        print(f"{mode}: fraction of episodes in which each reward fired after k expert actions")
        print("  k    " + " ".join(f"{n[:12]:>12}" for n in names))
        for r in rows:
            print(f"  {r['expert_steps']:<4} " + " ".join(f"{r['fired'][n]:>12.2f}" for n in names))
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        write_text_atomic(args.out / "phases.json", json.dumps(result, indent=1) + "\n")
        _plot(result["modes"]["greedy"], names, args.out / "phases.png",
              f"{result['head']} head (greedy) after k expert actions, seeds {result['seeds']}")
        print(f"written to {args.out}/ (phases.json, phases.png)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
