"""``skillgraph-train sac-q``: SAC-Q / SAC-U / main-only on the box-stacking env (``skillgraph/Stack-v0``).

    skillgraph-train sac-q --steps 300000 --seed 0 --method sac-q --out recordings/train/sac-q-s0
    skillgraph-train sac-q --steps 300000 --seed 0 --method main-only    # the sparse-reward baseline

One intention (reach, move, lift, hover, stack) acts for ``--xi`` actions at a time, chosen by
the scheduler of ``--method``: sac-q learns a Boltzmann table of main-task returns
(temperature ``--eta``, constant step ``--scheduler-lr``), sac-u draws uniformly,
main-only always runs the main task and trains only its heads. ``--steps`` counts env
actions (1/15 s of simulated time each). Written to ``--out``: ``log.csv`` (per episode),
``eval.csv`` and ``curve.png`` (success rate of each intention's own head vs actions),
``summary.json`` (config, seed, versions, actions/s, wall time) and the agent
(``agent/``: weights.pt, config.json, scheduler.json), saved every ``--save-every``
actions and at the end; the last good checkpoint stays if training stops on NaN/inf.

``--resume`` continues the run in ``--out`` from its last checkpoint (every ``--save-every``
actions: weights, optimiser, scheduler, replay, counters and generator states), with the
same settings and ``--steps`` as the new total; the result equals an uninterrupted run.

``--from-bags DIR...`` learns off-policy from recorded stacking graphs instead
(``skillgraph run --scene stack --record``: every complete episode, with the behaviour
probabilities Retrace needs), with no simulator; ``--steps`` then counts gradient updates.

``--from-bags DIR... --mix P`` trains online as above and draws the fraction P of every
update's windows from the recorded episodes, e.g. an epsilon-soft expert's
(``skillgraph run --scene stack --policy expert --episodes 100 --record``); ``--steps``
counts env actions again. Retrace's c = lambda min(1, pi/b), with each recorded step's b,
makes those episodes count for the policy being learned without any special case.

    skillgraph-train sac-q --from-bags recordings/runs/*_stack_seed*/bag --mix 0.25 --steps 60000

``--workers N [--engine ray [--ray-address ADDR]]`` collects on N workers (processes here, or
Ray actors on this machine or a cluster), each owning one env: rounds of N whole episodes
with the policy of the round's start, their seeds drawn by the learner, merged in episode
order; the learner (this process) then runs the updates those steps are due. Same seeds,
same run, on either engine.

    skillgraph-train sac-q --steps 300000 --workers 2 --engine ray
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import json
import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from skillgraph.errors import SkillgraphError
from skillgraph.seeding import check_seed
from skillgraph_cli.engine_args import add_engine_arguments
from skillgraph_cli.outputs import refuse_previous_run

if TYPE_CHECKING:
    from skillgraph.sacq.agent import SACQConfig

DEFAULT_ENV = "skillgraph/Stack-v0"


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``sac-q`` sub-command to ``skillgraph-train``'s sub-parsers; sets ``func=main``."""
    from skillgraph.sacq.agent import SACQConfig

    d = SACQConfig(obs_dim=1)  # defaults shown in --help come from the config itself
    p = subparsers.add_parser("sac-q", help="SAC-Q / SAC-U / main-only (Scheduled Auxiliary Control) on the "
                                            "stacking or gear-assembly env", description=__doc__,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    _add_run_arguments(p)
    _add_sacq_arguments(p.add_argument_group("SAC-Q"), d)
    c = p.add_argument_group("collection workers (scale-out)")
    add_engine_arguments(c, None, "collect with N worker processes (--engine local) or Ray actors (--engine ray), "
                         "each owning one env and a copy of the policy, in rounds of N whole episodes with the "
                         "policy of the round's start (default: collect in the learner itself; with --engine "
                         "ray: this machine's cores). --from-bags: the bags are read on them too, one job "
                         "per bag, and merged by their recorded seeds and stamps")
    c.add_argument("--collect-ahead", action="store_true",
                   help="with --workers: send the next round out before this round's updates run (the workers "
                        "then act with the policy one round old), so collection and learning overlap; the same "
                        "update-to-data ratio (default: off, each round waits for the updates before it)")
    _add_eval_arguments(p.add_argument_group("evaluation and output"))
    p.set_defaults(func=main)
    return p


def _add_run_arguments(p: argparse.ArgumentParser) -> None:
    """The run's own options: budget, seed, method, output, resume, env and recorded episodes."""
    p.add_argument("--steps", type=int, required=True, help="env actions to collect (evaluation not counted)")
    p.add_argument("--seed", type=int, default=0, help="seed of networks, scheduler, actions and resets (default 0)")
    p.add_argument("--method", choices=("sac-q", "sac-u", "main-only"), default="sac-q",
                   help="sac-q: learned Boltzmann scheduler; sac-u: uniform; main-only: main task only (default sac-q)")
    p.add_argument("--out", type=Path, default=None, help="output folder (default recordings/train/<method>-s<seed>)")
    p.add_argument("--overwrite", action="store_true", help="write into --out even if it holds a previous run")
    p.add_argument("--resume", action="store_true",
                   help="continue the run in --out from its last checkpoint (same settings; --steps is the total)")
    p.add_argument("--env-id", default=DEFAULT_ENV,
                   help=f"gymnasium id: {DEFAULT_ENV}, skillgraph/Assembly-v0 (the gear scene), one shaft or part of "
                        f"it (skillgraph/AssemblyShaftA-v0, skillgraph/AssemblySpacerA-v0, ...) or any of those with "
                        f"grasp intentions (skillgraph/AssemblyGrasps-v0, skillgraph/AssemblyShaftAGrasps-v0, ...); "
                        f"the env names its intentions and horizon (default {DEFAULT_ENV})")
    p.add_argument("--from-bags", type=Path, nargs="+", default=None,
                   help="learn from these recorded bags (or folders of bags) with no simulator; --steps = updates")
    p.add_argument("--mix", type=float, default=None, metavar="P",
                   help="with --from-bags: train online and draw this fraction (0..1) of every update's windows "
                        "from the bags' episodes (default: learn from the bags only, no simulator)")
    p.add_argument("--demo-episodes", type=int, default=None, metavar="N",
                   help="with --mix: use only the first N recorded episodes (default: all)")
    p.add_argument("--max-steps", type=int, default=None,
                   help="episode horizon in actions (default: the env's: 120 for stacking, 300 for assembly)")


def _add_sacq_arguments(g: argparse._ArgumentGroup, d: SACQConfig) -> None:
    """The algorithm's settings (group "SAC-Q"), their defaults from ``d`` (a ``SACQConfig``)."""
    from skillgraph.sacq.agent import TORSOS

    g.add_argument("--xi", type=int, default=d.xi, help=f"actions per scheduled intention (default {d.xi})")
    g.add_argument("--eta", type=float, default=d.eta, help=f"scheduler temperature (default {d.eta})")
    g.add_argument("--scheduler-lr", type=float, default=d.scheduler_lr,
                   help=f"constant step of the scheduler's return table (default {d.scheduler_lr})")
    g.add_argument("--gamma", type=float, default=d.gamma, help=f"discount (default {d.gamma})")
    g.add_argument("--lambda", dest="lam", type=float, default=d.retrace_lambda,
                   help=f"Retrace lambda (default {d.retrace_lambda})")
    g.add_argument("--n-steps", type=int, default=d.n_steps, help=f"Retrace window length (default {d.n_steps})")
    g.add_argument("--batch", type=int, default=d.batch, help=f"windows per update (default {d.batch})")
    g.add_argument("--alpha", type=float, default=d.alpha, help=f"entropy weight, >= 0 (default {d.alpha})")
    g.add_argument("--lr", type=float, default=d.lr_critic,
                   help=f"actor and critic learning rate (default {d.lr_critic})")
    g.add_argument("--hidden", type=int, nargs="+", default=list(d.hidden),
                   help=f"torso layer sizes (default {' '.join(map(str, d.hidden))})")
    g.add_argument("--head-hidden", type=int, default=d.head_hidden,
                   help=f"hidden units of each intention head, 0 for linear heads (default {d.head_hidden})")
    g.add_argument("--torso", choices=TORSOS, default=d.torso,
                   help=f"shared: one torso with a head per intention (SAC-X's networks); per-intention: a whole "
                        f"network of the same layers for each intention (default {d.torso})")
    g.add_argument("--no-twin", action="store_true", help="one critic instead of twin critics")
    g.add_argument("--fast-update", action="store_true",
                   help="the faster update: the actor's gradient pass skips each window's last next-state and "
                        "Retrace runs as an affine scan; the same losses, equal to the published update up to "
                        "float rounding (default: off, bit for bit as published)")
    g.add_argument("--no-clip-targets", action="store_true",
                   help="do not clamp the critic's targets to [0, 1/(1-gamma)], the range of 0/1-reward returns")
    g.add_argument("--cql", type=float, default=d.cql,
                   help="weight of a conservative Q-learning term in the critic's loss (logsumexp of Q minus "
                        f"Q of the taken action, per intention), against the values of actions the data never "
                        f"took (default {d.cql:g}: off, SAC-Q as published)")
    g.add_argument("--bc-weight", type=float, default=d.bc_weight, metavar="W",
                   help="add W x the main head's cross-entropy to the expert's actions in the windows drawn "
                        f"from --from-bags (DQfD-style; default {d.bc_weight:g}: off, SAC-Q as published)")
    g.add_argument("--bc-q-filter", action="store_true",
                   help="apply --bc-weight only where the critic rates the expert's action at least as high "
                        "as the head's policy (the Q-filter)")
    g.add_argument("--expert-resets", type=float, default=d.expert_resets, metavar="P",
                   help="start this fraction (0..1) of the training episodes along the scene's scripted expert: "
                        "after it acted k times, k uniform in 1..--expert-reset-steps (Nair et al. 2018's "
                        "demonstration resets; evaluation always starts plainly; default "
                        f"{d.expert_resets:g}: off, SAC-Q as published)")
    g.add_argument("--expert-reset-steps", type=int, default=d.expert_reset_steps, metavar="N",
                   help="longest expert start for --expert-resets (default 0: half the episode horizon)")
    g.add_argument("--tau", type=float, default=d.tau, help=f"Polyak step of the target critic (default {d.tau})")
    g.add_argument("--target-period", type=int, default=d.target_period,
                   help="hard target copy every N updates instead of Polyak (default 0: Polyak)")
    g.add_argument("--update-every", type=int, default=d.update_every,
                   help=f"env actions between update rounds (default {d.update_every})")
    g.add_argument("--updates-per-round", type=int, default=d.updates_per_round,
                   help=f"updates per round (default {d.updates_per_round}); update-to-data = this / --update-every")
    g.add_argument("--learning-starts", type=int, default=d.learning_starts,
                   help=f"random actions stored before updates start (default {d.learning_starts})")
    g.add_argument("--buffer-size", type=int, default=d.buffer_size,
                   help=f"replay capacity in steps (default {d.buffer_size})")


def _add_eval_arguments(e: argparse._ArgumentGroup) -> None:
    """Evaluation, checkpoints and progress (group "evaluation and output")."""
    e.add_argument("--eval-every", type=int, default=10_000, help="actions between evaluations (default 10000)")
    e.add_argument("--eval-episodes", type=int, default=10, help="episodes per intention per evaluation (default 10)")
    e.add_argument("--eval-greedy", action="store_true", help="evaluate with argmax actions (default: sampled)")
    e.add_argument("--eval-intentions", nargs="+", default=None, metavar="NAME",
                   help="evaluate only these heads ('main' for the main task's; default: every trained head). "
                        "The assembly has 19 heads of 300 actions each: 'main' keeps evaluation affordable, and "
                        "its episodes still give each part's placement rate (eval_parts.csv)")
    e.add_argument("--save-every", type=int, default=None, help="actions between checkpoints (default --eval-every)")
    e.add_argument("--no-progress", action="store_true", help="no tqdm progress bar")


def _make_env(env_id: str, max_steps: int | None):
    import gymnasium

    import sim_bridge.envs  # noqa: F401 - registers the skillgraph/* ids

    try:
        horizon: dict[str, Any] = {} if max_steps is None else {"max_steps": max_steps}
        env = gymnasium.make(env_id, **horizon)
    except gymnasium.error.Error as exc:
        raise SkillgraphError(f"cannot make env {env_id!r}: {exc}") from exc
    if not hasattr(env.unwrapped, "intentions") or not hasattr(env.unwrapped, "max_steps"):
        env.close()
        raise SkillgraphError(f"env {env_id!r} does not say its intentions and horizon (env.intentions, "
                              f"env.max_steps): not a SAC-Q scene")
    return env


def main(args: argparse.Namespace) -> int:
    """Run ``skillgraph-train sac-q`` with parsed ``args``; 0 on success, 1 if stopped on NaN, 2 on bad input."""
    from skillgraph.sacq.train import train_sacq

    try:
        seed = check_seed(args.seed, "--seed")
        for name in ("steps", "max_steps", "eval_every"):
            if getattr(args, name) is not None and getattr(args, name) < 1:
                raise SkillgraphError(f"--{name.replace('_', '-')} must be >= 1, got {getattr(args, name)}")
        if args.eval_episodes < 0:
            raise SkillgraphError(f"--eval-episodes must be >= 0, got {args.eval_episodes}")
        out = args.out or Path("recordings/train") / f"{args.method}-s{seed}"
        if args.resume and args.overwrite:
            raise SkillgraphError("--resume continues the run in --out; --overwrite would start it again: give one")
        if args.resume and args.from_bags and args.mix is None:
            raise SkillgraphError("--resume continues online training; learning from bags alone has nothing to resume")
        if not args.resume:
            refuse_previous_run(out, args.overwrite)
        mix = args.mix
        if mix is not None and not 0.0 <= mix <= 1.0:
            raise SkillgraphError(f"--mix must be a fraction in [0, 1] (the share of each update's windows drawn "
                                  f"from the bags), got {mix}")
        if mix is not None and not args.from_bags:
            raise SkillgraphError("--mix needs --from-bags (the recorded episodes to mix in)")
        if args.bc_weight > 0 and not args.from_bags:
            raise SkillgraphError("--bc-weight needs --from-bags (the expert's actions to clone)")
        if args.from_bags and mix is None:
            return _from_bags(args, seed, out)
        env = _make_env(args.env_id, args.max_steps)
        try:
            scene = env.unwrapped
            cfg = _config(args, seed, int(env.observation_space.shape[0]), int(env.action_space.n),
                          tuple(scene.intentions), scene.main_intention, int(scene.max_steps))
            heads = _eval_heads(args.eval_intentions, cfg) if args.eval_intentions else None
        except (SkillgraphError, ValueError, AttributeError, TypeError):
            env.close()
            raise
        made = [env]  # the env made above (to read its spaces) is the one training uses
        with _collection_pool(args, cfg) as (pool, workers):
            # the collection workers read the bags too, one job per bag, when there are any
            demos, sources = (_demos(args.from_bags, args.demo_episodes, scene, pool)
                              if args.from_bags else (None, None))
            summary = train_sacq(cfg, lambda: made.pop(), args.steps, out, eval_every=args.eval_every,
                                 eval_episodes=args.eval_episodes, progress=not args.no_progress,
                                 save_every=args.save_every, env_name=args.env_id, demos=demos, mix=mix or 0.0,
                                 demo_sources=sources, resume=args.resume, eval_intentions=heads, pool=pool,
                                 workers=workers, collect_ahead=args.collect_ahead)
            if pool is not None:
                summary["collection"] = {"engine": args.engine, "workers": workers, "ray_address": args.ray_address,
                                         "worker_restarts": getattr(pool, "restarts", 0)}
                (out / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    except (SkillgraphError, ValueError) as exc:
        print(f"skillgraph-train: error: {exc}", file=sys.stderr)
        return 2
    final = summary["final_eval"]["results"] if summary["final_eval"] else {}
    print(json.dumps({"env_steps": summary["env_steps"], "episodes": summary["episodes"],
                      "updates": summary["updates"], "actions_per_s": summary["actions_per_s"],
                      "wall_s": summary["wall_s"], "final_success": {k: v["success_rate"] for k, v in final.items()},
                      "stopped": summary["stopped"]}, indent=1))
    print(f"written to {out}/ (log.csv, eval.csv, summary.json, curve.png, agent/)")
    return 0 if summary["stopped"] is None else 1


def _engine_workers(args: argparse.Namespace) -> int | None:
    """The workers of --engine/--workers (--engine ray alone: this machine's cores), or None
    when the learner does it all itself."""
    from skillgraph.scale.engines import check_engine

    if args.workers is None and args.engine != "ray":
        if args.ray_address is not None:
            raise SkillgraphError("--ray-address needs --engine ray")
        return None
    workers = args.workers if args.workers is not None else (os.cpu_count() or 1)
    check_engine(args.engine, workers, args.ray_address)
    return workers


@contextlib.contextmanager
def _collection_pool(args: argparse.Namespace, cfg):
    """(pool, workers) of --engine/--workers, each worker owning an env, or (None, 0) to
    collect in the learner."""
    from skillgraph.sacq.collect import init_worker
    from skillgraph.scale.engines import job_pool

    workers = _engine_workers(args)
    if workers is None:
        yield None, 0
        return
    env_fn = functools.partial(_make_env, args.env_id, args.max_steps)
    with job_pool(args.engine, workers, init_worker, (env_fn, cfg), args.ray_address) as pool:
        yield pool, workers


@contextlib.contextmanager
def _reading_pool(args: argparse.Namespace):
    """A job pool of --engine/--workers to read bags in parallel (learning from bags alone), or None."""
    from skillgraph.scale.engines import job_pool

    workers = _engine_workers(args)
    if workers is None:
        yield None
        return
    with job_pool(args.engine, workers, address=args.ray_address) as pool:
        yield pool


def _eval_heads(names: list[str], cfg) -> tuple[int, ...]:
    """Indices of the heads ``--eval-intentions`` names ('main': the main task's)."""
    out = []
    for n in names:
        name = cfg.main_intention if n == "main" else n
        if name not in cfg.intentions:
            raise SkillgraphError(f"--eval-intentions: {n!r} is not an intention of this env "
                                  f"({', '.join(cfg.intentions)})")
        if cfg.intentions.index(name) not in cfg.trained_intentions:
            raise SkillgraphError(f"--eval-intentions: {name!r} is not trained by --method {cfg.method}")
        out.append(cfg.intentions.index(name))
    return tuple(dict.fromkeys(out))


def _config(args: argparse.Namespace, seed: int, obs_dim: int, n_actions: int, intentions: tuple[str, ...],
            main: str, horizon: int):
    from skillgraph.sacq.agent import SACQConfig

    try:
        return SACQConfig(obs_dim=obs_dim, n_actions=n_actions, intentions=intentions, main_intention=main,
                          hidden=tuple(args.hidden),
                          head_hidden=args.head_hidden, torso=args.torso, twin=not args.no_twin,
                          fast_update=args.fast_update,
                          clip_targets=not args.no_clip_targets, cql=args.cql, bc_weight=args.bc_weight,
                          bc_q_filter=args.bc_q_filter, expert_resets=args.expert_resets,
                          expert_reset_steps=args.expert_reset_steps, lr_actor=args.lr,
                          lr_critic=args.lr, gamma=args.gamma, retrace_lambda=args.lam, n_steps=args.n_steps,
                          batch=args.batch, alpha=args.alpha, tau=args.tau, target_period=args.target_period,
                          seed=seed, method=args.method, xi=args.xi, eta=args.eta,
                          scheduler_lr=args.scheduler_lr, horizon=horizon,
                          update_every=args.update_every, updates_per_round=args.updates_per_round,
                          learning_starts=args.learning_starts, buffer_size=args.buffer_size,
                          eval_greedy=args.eval_greedy, extra={"env_id": args.env_id})
    except (ValueError, TypeError) as exc:
        raise SkillgraphError(f"bad SAC-Q settings: {exc}") from exc


def _demos(paths: list[Path], limit: int | None, scene, pool=None):
    """The complete episodes of the bags under ``paths`` (refused with the reason when a bag has no
    behaviour probabilities or a different action set) in their merge order (by recorded seed
    and stamp; read in parallel on ``pool`` when given), the first ``limit`` of them when
    given, and the bags' names. A task that is part of what the bags recorded (one shaft of
    the assembly) gets its rewards from the env's ``task_rewards``."""
    from skillgraph.sacngmm.rollout_bag import find_bags
    from skillgraph.sacq.bag import read_many, retarget

    bags = find_bags(paths)
    intentions = tuple(scene.intentions)
    recorded = tuple(getattr(scene, "recorded_intentions", intentions))
    demos, _ = read_many(bags, recorded, pool)
    obs_of = getattr(scene, "observation_of_recorded", None)  # e.g. the assembly's cues
    if recorded != intentions or obs_of is not None:
        demos = retarget(demos, recorded, intentions, getattr(scene, "task_rewards", lambda r, o: r), obs_of)
    if not demos:
        raise SkillgraphError(f"no complete SAC-Q episodes in {', '.join(map(str, bags))}")
    if limit is not None:
        if limit < 1:
            raise SkillgraphError(f"--demo-episodes must be >= 1, got {limit}")
        if limit > len(demos):
            raise SkillgraphError(f"--demo-episodes {limit}: the bags hold only {len(demos)} complete episodes")
        demos = demos[:limit]
    print(f"mixing in {len(demos)} recorded episodes ({sum(len(t) for t in demos)} steps) from {len(bags)} bag(s)")
    return demos, [str(b) for b in bags]


def _from_bags(args: argparse.Namespace, seed: int, out: Path) -> int:
    from skillgraph.sacngmm.rollout_bag import find_bags
    from skillgraph.sacq.bag import read_trajectories
    from skillgraph.sacq.train import train_sacq_from_bags
    from skillgraph.wire.intentions import N_ACTIONS, main_of

    bags = find_bags(args.from_bags)
    got = next((g for g in (read_trajectories(b) for b in bags) if g.trajectories), None)
    if got is None:
        raise SkillgraphError(f"no complete SAC-Q episodes in {', '.join(map(str, bags))}")
    first = got.trajectories[0]
    horizon = args.max_steps if args.max_steps is not None else len(first)
    cfg = _config(args, seed, int(first.obs.shape[1]), N_ACTIONS, got.intentions, main_of(got.intentions), horizon)
    with _reading_pool(args) as pool:
        summary = train_sacq_from_bags(cfg, bags, args.steps, out, progress=not args.no_progress, pool=pool)
    print(json.dumps({k: summary[k] for k in ("episodes", "steps", "dropped_partial", "updates", "wall_s",
                                              "stopped")}, indent=1))
    print(f"written to {out}/ (summary.json, agent/)")
    return 0 if summary["stopped"] is None else 1


def build_parser() -> argparse.ArgumentParser:
    """A stand-alone ``skillgraph-train`` parser with only this sub-command
    (``python -m skillgraph_cli.train_sacq``)."""
    p = argparse.ArgumentParser(prog="skillgraph-train")
    add_parser(p.add_subparsers(dest="algorithm", required=True))
    return p


if __name__ == "__main__":
    parsed = build_parser().parse_args()
    sys.exit(parsed.func(parsed))
