"""A whole SAC-Q training (collection + updates), actions/s: the 1M-action runs' recipe against
collection on worker processes ahead of the updates, at the same update-to-data ratio.

    .venv/bin/python bench/sacq_training.py --rounds 3 --steps 12000

Both sides run ``train_sacq`` on the stacking scene (``skillgraph/Stack-v0``, 5 heads, the
default networks), from scratch, with one update per ``--update-every`` actions (8: the
1M-action runs of 2026-12-17) after ``--learning-starts`` random ones, no evaluation:

* baseline: that recipe as it ran -- every action collected in the learner itself;
* ahead: ``--workers 2 --collect-ahead --fast-update`` -- two worker processes collect
  rounds of whole episodes, the next round out before this round's updates run, and the
  learner runs the faster update (``SACQConfig.fast_update``, the same losses).

``--rounds`` rounds alternate the two (who goes first alternates); each side's rate is its
``summary.json`` ``actions_per_s`` (actions over the training's wall time, pool start-up
included for the ahead side); the ratio is taken per round, then the median. Results go to
``bench/sacq_training.json``. The goal (issue 28): ahead >= 2x the baseline on these 2 cores.
"""

from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

import benchlib  # bench/benchlib.py, first: it puts this checkout on sys.path


def _env():
    import gymnasium

    import sim_bridge.envs  # noqa: F401 - registers the ids

    return gymnasium.make("skillgraph/Stack-v0")


def run_side(ahead: bool, steps: int, update_every: int, learning_starts: int, seed: int, out: Path) -> dict:
    """One training of ``steps`` actions; its summary's rate and counts."""
    from skillgraph.sacq.agent import SACQConfig
    from skillgraph.sacq.collect import init_worker
    from skillgraph.sacq.train import train_sacq
    from skillgraph.scale.engines import job_pool

    probe = _env()
    scene = probe.unwrapped
    cfg = SACQConfig(obs_dim=int(probe.observation_space.shape[0]), intentions=tuple(scene.intentions),
                     main_intention=scene.main_intention, horizon=int(scene.max_steps), seed=seed,
                     update_every=update_every, learning_starts=learning_starts, fast_update=ahead)
    probe.close()
    kw = dict(eval_every=10 * steps, eval_episodes=0, progress=False, env_name="skillgraph/Stack-v0")
    if not ahead:
        summary = train_sacq(cfg, _env, steps, out, **kw)
    else:
        with job_pool("local", 2, init_worker, (_env, cfg)) as pool:
            summary = train_sacq(cfg, _env, steps, out, pool=pool, workers=2, collect_ahead=True, **kw)
    return {"actions_per_s": summary["actions_per_s"], "env_steps": summary["env_steps"],
            "updates": summary["updates"], "wall_s": summary["wall_s"],
            "learner_idle_fraction": summary["learner_idle_fraction"]}


def main(argv: list[str] | None = None) -> int:
    p = benchlib.parser(__doc__, __file__)
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--steps", type=int, default=12000, help="actions per training")
    p.add_argument("--update-every", type=int, default=8, help="actions per update (default 8: the 1M recipe)")
    p.add_argument("--learning-starts", type=int, default=2000, help="random actions before the first update")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    watch = benchlib.start()
    rows: dict[str, list[dict]] = {"baseline": [], "ahead": []}
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.rounds):
            for side in benchlib.in_turn(r, ["baseline", "ahead"]):
                got = run_side(side == "ahead", args.steps, args.update_every, args.learning_starts, args.seed,
                               Path(tmp) / f"{side}-{r}")
                rows[side].append(got)
                print(f"round {r + 1} {side}: {got['actions_per_s']:.0f} actions/s, {got['updates']} updates",
                      file=sys.stderr)
    ratios = [a["actions_per_s"] / b["actions_per_s"] for a, b in zip(rows["ahead"], rows["baseline"], strict=True)]
    result = benchlib.header(__file__) | {
        "params": benchlib.params(args),
        "baseline": {"recipe": "in-learner collection, update every 8 (the 1M-action runs)", "rounds": rows["baseline"],
                     "median_actions_per_s": benchlib.median(r["actions_per_s"] for r in rows["baseline"])},
        "ahead": {"recipe": "--workers 2 --collect-ahead --fast-update, the same update-to-data ratio",
                  "rounds": rows["ahead"],
                  "median_actions_per_s": benchlib.median(r["actions_per_s"] for r in rows["ahead"])},
        "ratios_per_round": ratios,
        "ratio_ahead_over_baseline": benchlib.median(ratios),
        "goal": "ratio >= 2 (issue 28)",
        "goal_met": bool(benchlib.median(ratios) >= 2.0),
    }
    benchlib.save(result, args.out, watch)
    print(json.dumps({k: result[k] for k in ("ratio_ahead_over_baseline", "ratios_per_round")}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
