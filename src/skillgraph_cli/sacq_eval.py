"""Held-out evaluation of SAC-Q agents (stacking or gear assembly): success of each intention's own head.

    python -m skillgraph_cli.sacq_eval recordings/train/sacq_demos/d100/sac-q-s0/agent \\
        --episodes 100 --first-seed 910000 --out recordings/eval/sac-q-demos

For every agent folder (``skillgraph-train sac-q`` output's ``agent/``), ``--episodes``
episodes from reset seeds ``--first-seed ...`` -- seeds no training run uses: training
resets are drawn from the run's own generator, its evaluations use
``skillgraph.sacq.train.EVAL_SEED_OFFSET`` + 10000 x seed + i, expert demonstrations the
seeds their ``skillgraph run --seed`` gave -- once acting greedily (argmax) and once
sampling, each with the head of the main intention (stack) and, with ``--all-intentions``,
every other head too. The env is the one the agent was trained on (its config's ``env_id``).
Success = the intention's reward fired at least once in the episode; success at the end
(stacked / assembled when the episode ends) is reported too, and for the assembly each
part's rate of being placed at the end. Writes
``results.json`` (per agent, mode and intention, with the seeds, the agent's provenance
and the versions) and prints a table.

``--schedule NAME:STEPS ...`` runs a fixed chain of heads instead, e.g.
``place_over_red:40 hover:20 stack:60``: each episode lets each head act for its steps in
turn (the horizon is their sum) and reports how often every intention's reward fired --
whether the heads connect, one's end state inside the next one's basin.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from skillgraph.errors import SkillgraphError
from skillgraph.seeding import check_seed, make_rng, versions

if TYPE_CHECKING:
    from sim_bridge.assembly.env import AssemblyEnv
    from sim_bridge.stacking.env import StackEnv


def agent_and_env(agent_dir: Path, max_steps: int | None = None) -> tuple[Any, StackEnv | AssemblyEnv, str]:
    """(the agent of ``agent_dir``, the unwrapped env it was trained on, that env's id), with one
    torch thread; SkillgraphError when the env's intentions are not the agent's."""
    import gymnasium
    import torch

    import sim_bridge.envs  # noqa: F401 - registers the skillgraph/* ids
    from skillgraph.sacq.agent import SACQAgent

    torch.set_num_threads(1)  # small nets, one observation at a time, 2 shared cores
    agent = SACQAgent.load(agent_dir)
    env_id = agent.cfg.extra.get("env_id", "skillgraph/Stack-v0")
    # The skillgraph/* ids: a StackEnv or an AssemblyEnv under the wrappers.
    env = cast("StackEnv | AssemblyEnv", gymnasium.make(env_id, max_steps=max_steps or agent.cfg.horizon).unwrapped)
    if tuple(env.intentions) != tuple(agent.cfg.intentions):
        env.close()
        raise SkillgraphError(f"{agent_dir}: the agent's intentions differ from {env_id}'s")
    return agent, env, env_id


def play_episode(agent: Any, env: StackEnv | AssemblyEnv, seed: int, heads: list[tuple[int, int]],
                 rng: np.random.Generator, greedy: bool) -> tuple[np.ndarray, dict[str, Any]]:
    """One episode from reset ``seed`` with the heads of ``heads`` ([(intention index, steps)])
    acting in turn, until the env ends it: (whether each intention's reward fired, the last info)."""
    obs, info = env.reset(seed=seed)
    fired = np.zeros(len(agent.cfg.intentions), bool)
    for k, steps in heads:
        for _ in range(steps):
            # made in obs_mode "state" (the default): obs is the flat vector
            a, _ = agent.act(cast(np.ndarray, obs), k, rng, greedy=greedy)
            obs, _, terminated, truncated, info = env.step(a)
            fired |= np.asarray(info["rewards"]) > 0
            if terminated or truncated:
                return fired, info
    return fired, info


def evaluate_agent(agent_dir: Path, episodes: int, first_seed: int, all_intentions: bool, max_steps: int | None,
                   seed: int = 0) -> dict:
    """Greedy and sampled success rates of one agent on seeds ``first_seed .. first_seed + episodes - 1``
    (``max_steps`` None: the horizon the agent was trained with)."""
    from skillgraph.sacq.train import placed_rates

    agent, env, env_id = agent_and_env(agent_dir, max_steps)
    cfg = agent.cfg
    intentions = tuple(cfg.intentions)
    names = intentions if all_intentions else (cfg.main_intention,)
    out: dict = {"agent": str(agent_dir), "method": cfg.method, "updates": agent.updates, "env": env_id,
                 "max_steps": env.max_steps, "provenance": cfg.extra, "modes": {}}
    t0 = time.perf_counter()
    try:
        for mode in ("greedy", "sampled"):
            rng = make_rng(seed, "--seed")
            res: dict[str, dict[str, Any]] = {}
            for name in names:
                k = intentions.index(name)
                fired, at_end, placed = [], [], []
                for ep in range(episodes):
                    hit, info = play_episode(agent, env, first_seed + ep, [(k, env.max_steps)], rng, mode == "greedy")
                    fired.append(bool(hit[k]))
                    at_end.append(bool(info.get("success", False)))
                    if "placed" in info:
                        placed.append(set(info["placed"]))
                res[name] = {"success_rate": float(np.mean(fired)), "successes": int(np.sum(fired)),
                             "success_at_end_rate": float(np.mean(at_end))}
                if env_id == "skillgraph/Stack-v0":
                    res[name]["stacked_at_end_rate"] = res[name]["success_at_end_rate"]
                if placed:
                    res[name]["placed_at_end"] = placed_rates(placed, env)
            out["modes"][mode] = res
    finally:
        env.close()
    out["wall_s"] = round(time.perf_counter() - t0, 1)
    return out


def parse_schedule(items: list[str], intentions: tuple[str, ...]) -> list[tuple[int, int]]:
    """``["hover:20", "stack:60"]`` -> [(intention index, steps), ...]; SkillgraphError naming the bad item."""
    out = []
    for item in items:
        name, _, steps = item.rpartition(":")
        if name not in intentions:
            raise SkillgraphError(f"--schedule {item!r}: {name!r} is not an intention of this agent "
                                  f"({', '.join(intentions)})")
        if not steps.isdigit() or int(steps) < 1:
            raise SkillgraphError(f"--schedule {item!r}: steps must be an integer >= 1 after the colon")
        out.append((intentions.index(name), int(steps)))
    return out


def evaluate_schedule(agent_dir: Path, schedule: list[str], episodes: int, first_seed: int, seed: int = 0) -> dict:
    """How often each intention's reward fired when the heads of ``schedule`` act in turn, greedy and sampled."""
    from skillgraph.sacq.agent import SACQAgent

    intentions = tuple(SACQAgent.read_config(agent_dir)[0].intentions)
    chain = parse_schedule(schedule, intentions)  # before loading: a bad schedule costs nothing
    agent, env, env_id = agent_and_env(agent_dir, max_steps=sum(n for _, n in chain))
    out: dict = {"agent": str(agent_dir), "method": agent.cfg.method, "updates": agent.updates, "env": env_id,
                 "schedule": schedule, "provenance": agent.cfg.extra, "modes": {}}
    t0 = time.perf_counter()
    try:
        for mode in ("greedy", "sampled"):
            rng = make_rng(seed, "--seed")
            runs = [play_episode(agent, env, first_seed + ep, chain, rng, mode == "greedy") for ep in range(episodes)]
            fired = np.array([f for f, _ in runs])
            out["modes"][mode] = {"fired": dict(zip(intentions, fired.mean(0).round(4).tolist(), strict=True)),
                                  "success_at_end_rate": float(np.mean([bool(i.get("success", False))
                                                                        for _, i in runs]))}
    finally:
        env.close()
    out["wall_s"] = round(time.perf_counter() - t0, 1)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m skillgraph_cli.sacq_eval", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("agents", type=Path, nargs="+", help="agent folders (a training run's agent/)")
    ap.add_argument("--episodes", type=int, default=100, help="episodes per agent, mode and intention (default 100)")
    ap.add_argument("--first-seed", type=int, default=910_000,
                    help="first reset seed; held out from every training run (default 910000, the reporting "
                         "seeds: 800000+ and 900000-900002 serve tuning and choices)")
    ap.add_argument("--max-steps", type=int, default=None,
                    help="episode horizon in actions (default: the agent's training horizon)")
    ap.add_argument("--all-intentions", action="store_true", help="also evaluate every auxiliary head")
    ap.add_argument("--schedule", nargs="+", metavar="NAME:STEPS", default=None,
                    help="a fixed chain of heads to run instead of each head alone, e.g. place_over_red:40 "
                         "stack:80 (the episode's horizon is the sum of the steps)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the sampled actions (default 0)")
    ap.add_argument("--out", type=Path, default=None, help="folder for results.json (default: print only)")
    args = ap.parse_args(argv)
    try:
        check_seed(args.first_seed, "--first-seed")
        check_seed(args.seed, "--seed")
        if args.episodes < 1 or (args.max_steps is not None and args.max_steps < 1):
            raise SkillgraphError("--episodes and --max-steps must be >= 1")
        for a in args.agents:
            if not (a / "config.json").is_file():
                raise SkillgraphError(f"{a} is not a SAC-Q agent folder (no config.json): give a training run's agent/")
        results = []
        for a in args.agents:
            if args.schedule:
                r = evaluate_schedule(a, args.schedule, args.episodes, args.first_seed, args.seed)
                line = "  ".join(f"{mode} {name} {v:.2f}" for mode, per in r["modes"].items()
                                 for name, v in per["fired"].items())
            else:
                r = evaluate_agent(a, args.episodes, args.first_seed, args.all_intentions, args.max_steps, args.seed)
                line = "  ".join(f"{mode} {name} {v['success_rate']:.2f}" for mode, per in r["modes"].items()
                                 for name, v in per.items())
            results.append(r)
            print(f"{a}: {line}  ({r['wall_s']} s)", flush=True)
    except SkillgraphError as exc:
        print(f"sacq_eval: error: {exc}", file=sys.stderr)
        return 2
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        doc = {"protocol": {"episodes": args.episodes,
                            "seeds": f"{args.first_seed}..{args.first_seed + args.episodes - 1}",
                            "max_steps": args.max_steps, "action_seed": args.seed, "schedule": args.schedule,
                            "success": "the intention's reward fired at least once in the episode"},
               "results": results, "versions": versions()}
        (args.out / "results.json").write_text(json.dumps(doc, indent=1) + "\n")
        print(f"written to {args.out}/results.json")
    return 0


if __name__ == "__main__":
    sys.exit(main())
