"""Behaviour cloning of a SAC-Q scene's main head from expert bags: the ceiling the data allow.

    python -m skillgraph_cli.sacq_bc recordings/demos_assembly --out recordings/train/bc-assembly-s0 \\
        --eval-episodes 20 --eval-first-seed 800000

The first rung of the SAC-Q diagnosis (``skillgraph.sacq.behaviour_cloning``): the main
intention's policy head (and the shared torso) is fitted by cross-entropy to the actions
the epsilon-soft expert chose in the recorded episodes; a share of the episodes is held out
for validation accuracy. The agent is saved in the trainer's format (``<out>/agent``), so
``python -m skillgraph_cli.sacq_eval`` evaluates it like any SAC-Q agent; with
``--eval-episodes`` it is evaluated here too, greedy and sampled, on reset seeds from
``--eval-first-seed`` (give seeds no training run and no demonstration used). Writes
``<out>/summary.json`` with the accuracy per epoch, the seeds, the bags and the versions.

``--dagger-rounds R`` (default 0: plain cloning) then runs DAgger: each round the clone runs
greedily for ``--dagger-episodes`` episodes on reset seeds from ``--dagger-first-seed`` (new
seeds every round), the scripted expert (``--order``) labels every state it visited, and a
fresh head is cloned on the recorded and all relabelled steps. The summary records each
round's agreement with the expert and its success on its own roll-outs.

    python -m skillgraph_cli.sacq_bc recordings/demos_assembly/expert_eps0.1_forward_seed400000 \
        --out recordings/eval/assembly/ladder/dagger-forward-s0 --order forward --dagger-rounds 4 \
        --eval-episodes 20 --eval-first-seed 800000
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace
from pathlib import Path

from sim_bridge.sacq_scenes import SCENES
from skillgraph.errors import SkillgraphError
from skillgraph.seeding import check_seed, make_rng, versions

# --cues KIND: the env's options and its id.
CUE_ENVS: dict[str, tuple[dict[str, bool], str]] = {
    "parts": ({"predicates": True}, "skillgraph/AssemblyCues-v0"),
    "seats": ({"predicates": True, "seat_cues": True}, "skillgraph/AssemblySeatCues-v0"),
}


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m skillgraph_cli.sacq_bc", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("bags", type=Path, nargs="+", help="expert bags, or folders of them")
    ap.add_argument("--scene", choices=sorted(SCENES), default="assembly", help="the scene (default assembly)")
    ap.add_argument("--out", type=Path, required=True, help="output folder (agent/ and summary.json)")
    ap.add_argument("--hidden", type=int, nargs="+", default=[128, 128], help="torso widths (default 128 128)")
    ap.add_argument("--head-hidden", type=int, default=32, help="hidden units per head (default 32)")
    ap.add_argument("--epochs", type=int, default=30, help="passes over the expert steps (default 30)")
    ap.add_argument("--batch", type=int, default=256, help="steps per gradient step (default 256)")
    ap.add_argument("--lr", type=float, default=1e-3, help="Adam step size (default 1e-3)")
    ap.add_argument("--val-fraction", type=float, default=0.1, help="episodes held out for validation (default 0.1)")
    ap.add_argument("--seed", type=int, default=0, help="network init, episode split and batches (default 0)")
    ap.add_argument("--eval-episodes", type=int, default=0, help="episodes to evaluate on (default 0: none)")
    ap.add_argument("--eval-first-seed", type=int, default=800000, help="first reset seed of the evaluation")
    ap.add_argument("--dagger-rounds", type=int, default=0, help="DAgger rounds after cloning (default 0: none)")
    ap.add_argument("--dagger-episodes", type=int, default=20, help="learner episodes per DAgger round (default 20)")
    ap.add_argument("--dagger-first-seed", type=int, default=810000,
                    help="first reset seed of the DAgger roll-outs (default 810000; keep apart from the evaluation)")
    ap.add_argument("--order", default="", help="assembly: the relabelling expert's order (default forward)")
    ap.add_argument("--cues", nargs="?", const="parts", default=None, choices=sorted(CUE_ENVS),
                    help="assembly: clone on the state with its 0/1 cues appended, computed from the recorded "
                         "observations: 'parts' (the flag alone; skillgraph/AssemblyCues-v0: over each part, held, "
                         "seated) or 'seats' (skillgraph/AssemblySeatCues-v0: also each part over its own seat)")
    return ap


def run(args: argparse.Namespace) -> dict:
    import torch

    from sim_bridge.sacq_scenes import scene as sacq_scene
    from skillgraph.sacngmm.rollout_bag import find_bags
    from skillgraph.sacq.agent import SACQConfig
    from skillgraph.sacq.bag import read_many
    from skillgraph.sacq.behaviour_cloning import expert_steps, split_episodes
    from skillgraph_cli.sacq_eval import evaluate_agent

    seed = check_seed(args.seed, "--seed")
    torch.set_num_threads(1)  # small nets on 2 shared cores: one intra-op thread is far faster
    torch.manual_seed(seed)
    rng = make_rng(seed, "--seed")
    sc = sacq_scene(args.scene)
    if args.cues and args.scene != "assembly":
        raise SkillgraphError(f"--cues is the assembly's (its 0/1 cues), not the {args.scene} scene's")
    env_kw, env_id = CUE_ENVS[args.cues] if args.cues else ({}, sc.env_id)
    env = sc.make_env(**env_kw)
    main, horizon, obs_dim = env.main_intention, int(env.max_steps), int(env.observation_space.shape[0])
    env.close()
    bags = find_bags(args.bags)
    episodes, dropped = read_many(bags, sc.intentions())
    if args.cues:  # the cues of every recorded state, as the live env computes them
        episodes = [replace(t, obs=env.observation_of_recorded(t.obs)) for t in episodes]
    train_eps, val_eps = split_episodes(episodes, args.val_fraction, rng)
    cfg = SACQConfig(obs_dim=obs_dim, intentions=sc.intentions(), main_intention=main,
                     hidden=tuple(args.hidden), head_hidden=args.head_hidden, seed=seed, method="main-only",
                     horizon=horizon, extra={"env_id": env_id, "trainer": "behaviour cloning",
                                             "bags": [str(b) for b in bags]})
    t0 = time.perf_counter()
    train, val = expert_steps(train_eps), (expert_steps(val_eps) if val_eps else None)
    agent, fit = _clone(cfg, train, val, args, rng)
    rounds: list[dict] = []
    if args.dagger_rounds:
        agent, fit, rounds = _dagger(sc, cfg, agent, train, val, args, rng, env_kw)
    agent.save(args.out / "agent", extra=cfg.extra)
    # The command as a user types it, with no path of this machine in it.
    command = " ".join(["python -m skillgraph_cli.sacq_bc", *sys.argv[1:]])
    summary: dict = {"command": command, "scene": args.scene, "seed": seed, "bags": [str(b) for b in bags],
                     "episodes": {"train": len(train_eps), "validation": len(val_eps), "dropped_partial": dropped},
                     "expert_steps": {"train": fit.train_steps, "validation": fit.val_steps},
                     "train_loss": fit.train_loss, "train_accuracy": fit.train_accuracy,
                     "val_accuracy": fit.val_accuracy, "fit_s": round(time.perf_counter() - t0, 1),
                     "config": cfg.to_json(), "versions": versions()}
    if val is not None:
        from skillgraph.sacq.behaviour_cloning import confusions
        from skillgraph.wire.intentions import ACTIONS

        summary["val_confusions"] = confusions(agent, cfg.main_index, val, ACTIONS)
    if rounds:
        summary["dagger"] = {"order": args.order or "forward", "episodes_per_round": args.dagger_episodes,
                             "first_seed": args.dagger_first_seed, "rounds": rounds}
    if args.eval_episodes:
        summary["evaluation"] = evaluate_agent(args.out / "agent", args.eval_episodes, args.eval_first_seed,
                                               all_intentions=False, max_steps=None, seed=seed)
    (args.out / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    return summary


def _clone(cfg, train, val, args: argparse.Namespace, rng) -> tuple:
    """A fresh agent whose main head is cloned on ``train``; (agent, CloneResult)."""
    from skillgraph.sacq.agent import SACQAgent
    from skillgraph.sacq.behaviour_cloning import clone_head

    agent = SACQAgent(cfg)
    return agent, clone_head(agent, cfg.main_index, train, val, args.epochs, args.batch, args.lr, rng)


def _dagger(sc, cfg, agent, train, val, args: argparse.Namespace, rng, env_kw: dict) -> tuple:
    """DAgger rounds: the clone's greedy roll-outs relabelled by the expert, then a fresh clone
    on everything so far. (last agent, its CloneResult, one summary dict per round)."""
    import numpy as np

    from sim_bridge.expert_relabel import relabel_visits

    expert = sc.make_expert(args.order)
    env = sc.make_env(**env_kw)
    obs, acts = train
    rounds, fit = [], None
    try:
        for r in range(args.dagger_rounds):
            first = args.dagger_first_seed + r * args.dagger_episodes
            def learner(o, clone=agent):
                return clone.act(o, cfg.main_index, rng, greedy=True)[0]

            visits = relabel_visits(env, learner, expert.act, range(first, first + args.dagger_episodes))
            new_obs, new_acts = visits.arrays()
            obs, acts = np.concatenate([obs, new_obs]), np.concatenate([acts, new_acts])
            agent, fit = _clone(cfg, (obs, acts), val, args, rng)
            rounds.append({"round": r + 1, "seeds": [first, first + args.dagger_episodes - 1],
                           "visited": len(new_acts), "agreement": round(visits.agreed / max(1, len(new_acts)), 4),
                           "learner_successes": visits.successes, "train_steps": len(acts),
                           "train_accuracy": fit.train_accuracy[-1],
                           "val_accuracy": fit.val_accuracy[-1] if fit.val_accuracy else None})
            print(f"DAgger round {r + 1}: the clone agreed with the expert on {visits.agreed}/{len(new_acts)} "
                  f"visited states, {visits.successes}/{visits.episodes} successes; {len(acts)} steps now",
                  flush=True)
    finally:
        env.close()
    return agent, fit, rounds


def main(argv: list[str] | None = None) -> int:
    ap = _parser()
    args = ap.parse_args(argv)
    if args.dagger_rounds < 0 or args.dagger_episodes < 1:  # before any folder or fit
        ap.error(f"--dagger-rounds must be >= 0 and --dagger-episodes >= 1, got {args.dagger_rounds} "
                 f"and {args.dagger_episodes}")
    try:
        args.out.mkdir(parents=True, exist_ok=False)
        summary = run(args)
    except FileExistsError:
        print(f"sacq_bc: error: {args.out} exists: give a new --out", file=sys.stderr)
        return 2
    except SkillgraphError as exc:
        print(f"sacq_bc: error: {exc}", file=sys.stderr)
        return 2
    val = summary["val_accuracy"][-1] if summary["val_accuracy"] else float("nan")
    print(f"cloned {summary['expert_steps']['train']} expert steps: train accuracy "
          f"{summary['train_accuracy'][-1]:.3f}, validation {val:.3f}")
    for mode, res in summary.get("evaluation", {}).get("modes", {}).items():
        for name, r in res.items():
            print(f"{mode:8s} {name}: success {r['success_rate']:.2f}, at the end {r['success_at_end_rate']:.2f}"
                  + (f", placed {r['placed_at_end']}" if "placed_at_end" in r else ""))
    print(f"agent: {args.out / 'agent'}   summary: {args.out / 'summary.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
