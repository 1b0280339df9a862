"""``skillgraph-train``: train the SAC-N-GMM refiner (Stochastic Skill Pretraining) or SAC-Q.

    skillgraph-train sac-n-gmm --steps 31250 --seed 0     # the shipped agent's run: 500K interactions
    skillgraph-train sac-n-gmm --steps 31250 --hidden 1024 1024 --latent 256 --ae-channels 32 64 128 256 \
        --ae-updates-every 1 --ae-pretrain-demos none --lr 3e-5 --action-l2 0 --no-residual-init \
        --chain-starts 0                                  # the paper's settings
    skillgraph-train sac-n-gmm --steps 4000 --record-bags recordings/rollouts/s0   # keep the rollouts
    skillgraph-train sac-n-gmm --from-bags recordings/rollouts/s0 --steps 4000      # learn from them, no sim
    skillgraph-train sac-n-gmm --scene kitchen --steps 31250 --seed 0   # the kitchen's refiner: 500K interactions
    skillgraph-train sac-q --help                                                  # box stacking
    skillgraph-train finetune --from recordings/train/sac-n-gmm-s0/agent --task BDCA --steps 15625

SAC-N-GMM (the loop: ``skillgraph.sacngmm.ssp``): each episode draws a random skill and a
random SSP start (scene in that skill's precondition) in the macro-step refinement
environment (``sim_bridge.tabletop.refine_env``);
``--steps`` counts decisions (macro-steps, 16 control steps each). The SAC-N-GMM paper and
its code count an *interaction* as one environment (control) step, so one decision is 16
interactions and the paper's 500K interactions are 31,250 decisions. ``--workers`` environment
processes step while this process runs the gradient updates, so collection and learning
overlap on both cores (results are identical for a given seed and worker count). The
first ``learning_starts`` decisions are random; then ``updates_per_step`` SAC updates per
decision (the autoencoder every ``ae_updates_every`` updates).

The defaults are the recipe of the shipped agent (``policies/sac_n_gmm/agent``, seed 0):
256x256 networks, a 32-D latent of a small autoencoder pretrained on the experts' gripper
images (recorded into ``recordings/demo_images`` on first use) and then frozen, critic lr
3e-4 and actor lr 3e-5, an action penalty of 5, the residual start and half the episodes
started where another skill ended (``--help`` names the paper's value of each).

``--record-bags DIR`` writes the rollouts as a rosbag2 bag (observations, deltas, rewards,
terminated/truncated, skills, seeds: ``skillgraph.sacngmm.rollout_bag``, written by
``skillgraph.sacngmm.rollout_writer``); ``--from-bags`` fills the
replay buffer from such bags and runs ``--steps`` gradient updates with no simulator.

Written to ``--out``: ``log.csv`` (per episode), ``summary.json`` (config, seeds, versions,
rates), ``curve.png`` (success rate), and the agent (``agent/``), saved every
``--save-every`` decisions and at the end; the last good checkpoint stays if training
stops on NaN/inf. ``--resume DIR`` continues from a saved agent (its config wins);
``--snapshot-at N`` also keeps the agent as it was after N decisions (``agent_at_<N>/``).

``--scene kitchen`` refines Franka Kitchen's seven skills (``sim_bridge.kitchen.refine_env``: the same
episodes, decisions and reward on the env's own completion tests; the hand camera is a free camera
on the hand; the autoencoder is pretrained on the kitchen experts' hand-camera frames).

Task fine-tuning (``finetune``, the paper's section 5.2): a pretrained agent goes on
learning on one task (``--task``), each episode the whole task from a seeded task start,
with the sparse reward of 10 per completed skill (``sim_bridge.tabletop.refine_env``,
task episodes). The agent acts from its first decision (no random warm-up); the replay
starts empty. The paper's split: 250K SSP interactions (15,625 decisions, ``--snapshot-at
15625``) plus 250K of fine-tuning (``--steps 15625``) against 500K of SSP alone.
"""

from __future__ import annotations

import argparse
import functools
import json
import shutil
import subprocess
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import asdict
from pathlib import Path
from types import ModuleType

import numpy as np
import torch
from tqdm import tqdm

from policies import skills_dir
from skillgraph.errors import CheckpointError, SkillgraphError
from skillgraph.sacngmm.agent import SACNGMMConfig
from skillgraph.sacngmm.macro_step import MACRO_STEP
from skillgraph.sacngmm.rollout_bag import find_bags
from skillgraph.sacngmm.ssp import SSPProgress, SSPTrainer
from skillgraph.seeding import check_seed, versions
from skillgraph.skill_ids import SKILL_IDS, SKILL_TABLES
from skillgraph.skills.skill_file import load_skills
from skillgraph_cli.engine_args import add_engine_arguments
from skillgraph_cli.outputs import refuse_previous_run

__all__ = ["SSPTrainer", "main", "make_refine_env", "ssp_trainer", "train"]

# The shipped agent's autoencoder images: the experts' SSP demonstrations with the gripper camera.
AE_IMAGES_DIR = Path("recordings/demo_images")
AE_IMAGES_ARGS = ("--skill", "all", "--count", "6", "--seed", "100", "--images")


def make_refine_env(skills_dir: str, skill: str | None = None, no_quaternion: bool = False,
                    chain_prob: float = 0.0, task: str | None = None, scene: str = "tabletop"):
    """Top-level (picklable) factory for environment worker processes."""
    import logging
    import multiprocessing

    # Random SSP actions push targets against the workspace box all the time; the world's
    # clamp warnings would bury the progress bar (the clamp itself still applies). Only in
    # worker processes: the vector env also builds one env here to read the spaces.
    if multiprocessing.parent_process() is not None:
        logging.getLogger("sim_bridge").setLevel(logging.ERROR)
    from skillgraph.skills.refinement import rotation_free_mask

    skills = load_skills(Path(skills_dir), SKILL_TABLES[scene])
    mask = rotation_free_mask(next(iter(skills.values()))) if no_quaternion else None
    if scene == "kitchen":
        from sim_bridge.kitchen.refine_env import KitchenRefineEnv

        return KitchenRefineEnv(skills, skill=skill, field_mask=mask, chain_prob=chain_prob, task=task)
    from sim_bridge.tabletop.refine_env import RefineEnv

    return RefineEnv(skills, skill=skill, field_mask=mask, chain_prob=chain_prob, task=task)


def _vector_env(skills_dir: Path, workers: int, skill: str | None, no_quaternion: bool, chain_prob: float = 0.0,
                task: str | None = None, engine: str = "local", ray_address: str | None = None,
                scene: str = "tabletop"):
    from gymnasium.vector import AsyncVectorEnv, AutoresetMode

    fns = [functools.partial(make_refine_env, str(skills_dir), skill, no_quaternion, chain_prob, task,
                             scene)] * workers
    # SAME_STEP: a finished episode's last observation comes back in info["final_obs"] and
    # the reset observation in obs, so every step yields one transition per worker.
    if engine == "ray":  # the same vector env with its envs in Ray actors, here or on a cluster
        from skillgraph.scale.ray_vector_env import RayVectorEnv

        return RayVectorEnv(fns, address=ray_address, autoreset_mode=AutoresetMode.SAME_STEP)
    return AsyncVectorEnv(fns, context="spawn", autoreset_mode=AutoresetMode.SAME_STEP)


def ssp_trainer(cfg: SACNGMMConfig, skills_dir: Path, out: Path, workers: int = 2, record_bags: Path | None = None,
                resume: Path | None = None, capacity: int | None = None, skill: str | None = None,
                no_quaternion: bool = False, chain_prob: float = 0.0, task: str | None = None,
                engine: str = "local", ray_address: str | None = None, scene: str = "tabletop") -> SSPTrainer:
    """An SSP trainer over ``workers`` refinement-env processes (``sim_bridge.tabletop.refine_env``).

    ``skill`` fixes the env's skill (n-sac-gmm), ``no_quaternion`` zeroes the deltas' rotation
    fields, ``chain_prob`` is the fraction of chained starts (``--chain-starts``), ``task``
    makes every episode that whole task (fine-tuning); ``engine`` "ray" puts the envs in Ray
    actors (here, or on the cluster at ``ray_address``) instead of local processes; ``scene`` "kitchen"
    refines the kitchen's skills in ``sim_bridge.kitchen.refine_env``."""
    from skillgraph.scale.engines import check_engine

    if workers < 1:
        raise SkillgraphError(f"--workers must be >= 1, got {workers}")
    check_engine(engine, workers, ray_address)
    if not 0.0 <= chain_prob <= 1.0:
        raise SkillgraphError(f"--chain-starts must be in [0, 1], got {chain_prob}")
    env_fn = functools.partial(_vector_env, skills_dir, workers, skill, no_quaternion, chain_prob, task, engine,
                               ray_address, scene)
    algorithm = "sac-n-gmm" if skill is None else f"n-sac-gmm/{skill}"
    run_info = {"algorithm": algorithm if task is None else f"sac-n-gmm/finetune/{task}", "scene": scene,
                "no_quaternion": no_quaternion, "chain_starts": chain_prob, "task": task,
                "engine": engine, "ray_address": ray_address,
                "resumed_from": None if resume is None else str(resume)}
    return SSPTrainer(cfg, load_skills(skills_dir, SKILL_TABLES[scene]), out, env_fn, record_bags=record_bags,
                      resume=resume,
                      capacity=capacity, run_info=run_info)


@contextmanager
def _ssp_bar(steps: int, enabled: bool) -> Iterator[Callable[[SSPProgress], None]]:
    """A tqdm bar over decisions, as the trainer's progress callback."""
    with tqdm(total=steps, desc="SSP", unit="dec", file=sys.stderr, disable=not enabled, dynamic_ncols=True) as bar:
        def show(p: SSPProgress) -> None:
            bar.update(p.decisions - bar.n)
            ctrl_s = MACRO_STEP * p.decisions_per_s
            bar.set_postfix(dec_s=f"{p.decisions_per_s:.1f}", ctrl_s=f"{ctrl_s:.0f}",
                            success="-" if p.success_rate is None else f"{p.success_rate:.2f}")

        yield show


def run_online(trainer: SSPTrainer, steps: int, save_every: int = 1000, progress: bool = True,
               snapshots: tuple[int, ...] = ()) -> dict:
    """``trainer.run`` with a progress bar, then ``curve.png`` from the run's ``log.csv``."""
    from skillgraph.plots import plot_success_curve  # matplotlib: only once a run has a curve to draw

    with _ssp_bar(steps, progress) as show:
        summary = trainer.run(steps, save_every, show, snapshots)
    plot_success_curve(_successes(trainer.out / "log.csv"), trainer.out / "curve.png")
    return summary


def train(cfg: SACNGMMConfig, steps: int, out: Path, skills_dir: Path, save_every: int = 1000,
          progress: bool = True, workers: int = 1, record_bags: Path | None = None) -> dict:
    """One online SSP run (see ``skillgraph.sacngmm.ssp``); returns the summary written to ``out``."""
    cap = min(cfg.buffer_size, max(steps, 1))
    return run_online(ssp_trainer(cfg, skills_dir, out, workers, record_bags, capacity=cap), steps, save_every,
                      progress)


def _successes(log_csv: Path) -> list[bool]:
    # The log has one row per finished episode, in the order they finished.
    import csv

    with open(log_csv, newline="") as f:
        return [r["success"] == "1" for r in csv.DictReader(f)]


def _add_ssp_parsers(sub) -> None:
    for name, helptext in (("sac-n-gmm", "the SAC-N-GMM refiner: one skill-conditioned SAC (Stochastic Skill "
                                         "Pretraining)"),
                           ("n-sac-gmm", "the N-SAC-GMM baseline: one SAC per skill, --steps split evenly "
                                         "over the 7 skills (same total budget)")):
        p = sub.add_parser(name, help=helptext, description=__doc__,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
        _add_ssp_args(p)


def _add_scene_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scene", choices=tuple(SKILL_TABLES), default="tabletop",
                   help="whose skills to refine: the tabletop's (default) or Franka Kitchen's "
                        "(sim_bridge.kitchen.refine_env)")
    p.add_argument("--skills-dir", type=Path, default=None,
                   help="skill files (default: the scene's shipped ones, policies/skills or policies/kitchen/skills)")


def _default_out(args: argparse.Namespace, name: str) -> Path:
    """recordings/train/<name>, with the scene's name before it where it is not the tabletop."""
    return Path("recordings/train") / (name if args.scene == "tabletop" else f"{args.scene}-{name}")


def _add_ssp_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--steps", type=int, required=True,
                   help="decisions to collect (online; 1 decision = 16 control steps = 16 interactions as the "
                        "paper counts them) or gradient updates (--from-bags)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, default=None, help="output folder (default recordings/train/sac-n-gmm-s<seed>)")
    p.add_argument("--overwrite", action="store_true", help="write into --out even if it holds a previous run")
    _add_scene_args(p)
    add_engine_arguments(p, 2, "environment processes, or Ray actors with --engine ray (default 2: both cores); "
                               "the learner keeps the policy and steps them all at once")
    p.add_argument("--hidden", type=int, nargs="+", default=[256, 256],
                   help="SAC layer sizes (default 256 256; the paper: 1024 1024)")
    p.add_argument("--latent", type=int, default=32, help="image latent size (default 32; the paper: 256)")
    p.add_argument("--ae-channels", type=int, nargs=4, default=[16, 32, 32, 64],
                   help="autoencoder conv channels (default 16 32 32 64; the paper: 32 64 128 256)")
    p.add_argument("--ae-updates-every", type=int, default=0,
                   help="one autoencoder update per N SAC updates (default 0: the pretrained encoder stays "
                        "frozen; the paper: 1)")
    p.add_argument("--ae-pretrain-demos", nargs="+", default=["auto"], metavar="DIR",
                   help="pretrain the autoencoder on these demonstration bags' gripper images first (default "
                        f"auto: {AE_IMAGES_DIR}, recorded by the experts on first use, ~15 s; none: no pretraining)")
    p.add_argument("--ae-pretrain-steps", type=int, default=1500, help="autoencoder pretraining minibatches "
                                                                       "(default 1500)")
    p.add_argument("--conditioning", choices=("params", "onehot"), default="params",
                   help="condition on the skill's initial GMM parameters (official) or a one-hot")
    p.add_argument("--learning-starts", type=int, default=256, help="random decisions before learning")
    p.add_argument("--residual-init", action=argparse.BooleanOptionalAction, default=True,
                   help="start the actor at the zero delta (std e^-4) and warm up with it instead of uniform "
                        "random deltas: SSP starts from the raw skills (default on; not in the paper)")
    p.add_argument("--batch-size", type=int, default=32)
    p.add_argument("--lr", type=float, default=3e-4,
                   help="learning rate (critic; actor too unless --lr-actor; default 3e-4; the paper: 3e-5)")
    p.add_argument("--lr-actor", type=float, default=3e-5, help="actor learning rate (default 3e-5)")
    p.add_argument("--action-l2", type=float, default=5.0,
                   help="penalty on the squared action in the actor loss: keeps refinements small (default 5; "
                        "the paper: 0)")
    p.add_argument("--save-every", type=int, default=1000)
    p.add_argument("--record-bags", type=Path, default=None, help="write the rollouts to this bag directory")
    p.add_argument("--from-bags", type=Path, nargs="+", default=None,
                   help="learn from these rollout bags (or folders of bags), no simulator")
    p.add_argument("--resume", type=Path, default=None, help="continue from this saved agent folder")
    p.add_argument("--snapshot-at", type=int, nargs="+", default=[], metavar="N",
                   help="also keep the agent after N decisions in OUT/agent_at_<N>/ (e.g. 15625: 250K interactions); "
                        "n-sac-gmm: each skill's agent after N // 7 decisions, gathered in OUT/at_<N>/")
    p.add_argument("--no-quaternion", action="store_true",
                   help="ablation: no orientation refinement (the deltas' rotation fields are zeroed)")
    p.add_argument("--chain-starts", type=float, default=0.5, metavar="P",
                   help="fraction of episodes that start where another skill, run unrefined, ends -- as every "
                        "skill but the first does in a task (default 0.5; 0: the paper's SSP starts only)")


def config_from_args(args: argparse.Namespace, seed: int) -> SACNGMMConfig:
    """The agent's config from the sac-n-gmm / n-sac-gmm options (their defaults: the shipped recipe)."""
    return SACNGMMConfig(latent_dim=args.latent, ae_channels=tuple(args.ae_channels), conditioning=args.conditioning,
                         hidden=tuple(args.hidden), learning_starts=args.learning_starts, batch_size=args.batch_size,
                         lr=args.lr, lr_actor=args.lr_actor, action_l2=args.action_l2,
                         ae_updates_every=args.ae_updates_every, residual_init=args.residual_init, seed=seed)


def _run_sac_n_gmm(args: argparse.Namespace) -> int:
    """sac-n-gmm and n-sac-gmm share their options; n-sac-gmm branches off once the config is built."""
    torch.set_num_threads(1)  # before anything trains (AE pretraining too): 1 thread is far faster here
    seed = check_seed(args.seed, "--seed")
    if args.steps < 1:
        raise SkillgraphError("--steps must be >= 1")
    if args.ae_updates_every < 0:
        raise SkillgraphError("--ae-updates-every must be >= 0")
    if args.ae_updates_every == 0 and not (_ae_image_dirs(args, record=False) or args.resume):
        raise SkillgraphError("--ae-updates-every 0 freezes the encoder: give --ae-pretrain-demos (or --resume)")
    args.skills_dir = args.skills_dir or skills_dir(args.scene)
    if args.scene != "tabletop" and args.algorithm == "n-sac-gmm":
        raise SkillgraphError(f"n-sac-gmm trains the tabletop's skills only (not --scene {args.scene})")
    cfg = config_from_args(args, seed)
    variant = "-noquat" if args.no_quaternion else ""
    out = args.out or _default_out(args, f"{args.algorithm}{variant}-s{seed}")
    refuse_previous_run(out, args.overwrite, args.resume)
    if args.no_quaternion and args.record_bags:
        raise SkillgraphError("--record-bags with --no-quaternion is refused: the zeroed rotation fields would "
                              "not give back the policy's actions")
    if args.algorithm == "n-sac-gmm":
        return _run_n_sac_gmm(args, cfg, out)
    if args.from_bags:
        trainer = SSPTrainer(cfg, load_skills(args.skills_dir, SKILL_TABLES[args.scene]), out, resume=args.resume)
        _pretrain(trainer, args)
        # delay: bags refused once read leave their one-line error, no empty bar above it
        with tqdm(total=args.steps, desc="updates", unit="upd", file=sys.stderr, delay=0.1) as bar:
            summary = trainer.run_from_bags(find_bags(args.from_bags), args.steps, lambda k: bar.update(k - bar.n))
        keys: tuple[str, ...] = ("transitions", "updates", "elapsed_s", "stopped")
    else:
        cap = min(cfg.buffer_size, max(args.steps, 1))
        trainer = ssp_trainer(cfg, args.skills_dir, out, args.workers, args.record_bags, args.resume, capacity=cap,
                              no_quaternion=args.no_quaternion, chain_prob=args.chain_starts, engine=args.engine,
                              ray_address=args.ray_address, scene=args.scene)
        _pretrain(trainer, args)
        summary = run_online(trainer, args.steps, args.save_every, snapshots=tuple(args.snapshot_at))
        keys = ("decisions", "episodes_finished", "success_rate_last_50", "elapsed_s", "decisions_per_s", "stopped")
    print(json.dumps({k: summary[k] for k in keys}, indent=1))
    print(f"written to {out}/ (summary.json, agent/{', log.csv, curve.png' if not args.from_bags else ''})")
    return 0 if summary["stopped"] is None else 1


def _ae_image_dirs(args: argparse.Namespace, record: bool = True) -> list[Path]:
    """The folders of ``--ae-pretrain-demos``; ``auto`` is AE_IMAGES_DIR, recorded first if absent."""
    names = list(args.ae_pretrain_demos or [])
    if names in (["none"], []):
        return []
    if names != ["auto"]:
        if "auto" in names or "none" in names:
            raise SkillgraphError("--ae-pretrain-demos: auto and none stand alone, not among folders")
        return [Path(n) for n in names]
    if record and not any(AE_IMAGES_DIR.glob("*/*_seed*/metadata.yaml")):
        # skillgraph-demos writes ROS messages: run as a process, so this command imports no ROS layer.
        cmd = [sys.executable, "-m", "ros_nodes.launch.demos", *AE_IMAGES_ARGS, "--out", str(AE_IMAGES_DIR)]
        print(f"autoencoder images: recording {AE_IMAGES_DIR} (skillgraph-demos {' '.join(AE_IMAGES_ARGS)})",
              file=sys.stderr)
        if subprocess.run(cmd, check=False).returncode != 0:
            raise SkillgraphError(f"recording the autoencoder images into {AE_IMAGES_DIR} failed (see above)")
    return [AE_IMAGES_DIR]


def _ae_images(args: argparse.Namespace) -> np.ndarray | None:
    """The autoencoder's pretraining images: the kitchen's ``auto`` are its experts' hand-camera
    frames, run in process (its demonstration bags have no hand camera); else the bags' frames."""
    if args.scene == "kitchen" and list(args.ae_pretrain_demos or []) == ["auto"]:
        from sim_bridge.kitchen.demo_images import DEMO_IMAGE_SEEDS, expert_gripper_images

        print(f"autoencoder images: the kitchen's experts in process, seeds {DEMO_IMAGE_SEEDS.start}-"
              f"{DEMO_IMAGE_SEEDS.stop - 1}", file=sys.stderr)
        return expert_gripper_images()
    dirs = _ae_image_dirs(args)
    if not dirs:
        return None
    from skillgraph.sacngmm.agent import demo_images

    return demo_images(dirs)


def _pretrain(trainer: SSPTrainer, args: argparse.Namespace) -> None:
    images = None if args.resume else _ae_images(args)  # a resumed agent keeps its encoder
    if images is not None:
        losses = trainer.agent.pretrain_ae(images, args.ae_pretrain_steps, True)
        print(f"autoencoder pretrained: reconstruction MSE {losses[0]:.4f} -> {np.mean(losses[-50:]):.4f}",
              file=sys.stderr)


def _run_n_sac_gmm(args: argparse.Namespace, cfg: SACNGMMConfig, out: Path) -> int:
    """Seven independent agents, each on its own skill, ``--steps // 7`` decisions each."""
    from skillgraph.skill_ids import skill_info

    if args.from_bags or args.resume:
        raise SkillgraphError("n-sac-gmm trains from scratch online (no --from-bags / --resume)")
    per_skill = max(1, args.steps // len(SKILL_IDS))
    # A total budget N is N // 7 decisions of each skill's agent, as --steps is split.
    budgets = {n: max(1, n // len(SKILL_IDS)) for n in args.snapshot_at}
    summaries = {}
    for sid in SKILL_IDS:
        sub = out / skill_info(sid).slug
        print(f"n-sac-gmm: skill {sid}: {per_skill} decisions -> {sub}", file=sys.stderr)
        trainer = ssp_trainer(cfg, args.skills_dir, sub, args.workers, capacity=min(cfg.buffer_size, per_skill),
                              skill=sid, no_quaternion=args.no_quaternion, chain_prob=args.chain_starts,
                              engine=args.engine, ray_address=args.ray_address)
        _pretrain(trainer, args)
        summaries[sid] = run_online(trainer, per_skill, args.save_every, snapshots=tuple(budgets.values()))
        for budget, at in budgets.items():
            if (sub / f"agent_at_{at}").is_dir():  # evaluable as one policy: OUT/at_<N>/<skill>/agent
                shutil.copytree(sub / f"agent_at_{at}", out / f"at_{budget}" / skill_info(sid).slug / "agent",
                                dirs_exist_ok=True)
    total = {"algorithm": "n-sac-gmm", "decisions_per_skill": per_skill,
             "snapshots": {str(b): f"at_{b}" for b, at in budgets.items() if at <= per_skill},
             "decisions": sum(s["decisions"] for s in summaries.values()),
             "elapsed_s": round(sum(s["elapsed_s"] for s in summaries.values()), 1),
             "success_rate_last_50": {sid: s["success_rate_last_50"] for sid, s in summaries.items()},
             "stopped": {sid: s["stopped"] for sid, s in summaries.items() if s["stopped"]} or None,
             "config": asdict(cfg), "versions": versions()}
    (out / "summary.json").write_text(json.dumps(total, indent=1) + "\n")
    print(json.dumps({k: total[k] for k in ("decisions", "elapsed_s", "success_rate_last_50", "stopped")}, indent=1))
    print(f"written to {out}/ (one agent folder per skill; evaluate with skillgraph-eval --policy n-sac-gmm "
          f"--agents {out})")
    for budget, at in budgets.items():
        if at <= per_skill:
            print(f"the agents at a total budget of {budget} decisions: {out / f'at_{budget}'}")
    return 0 if total["stopped"] is None else 1


def _add_finetune_parser(sub) -> None:
    p = sub.add_parser("finetune", help="task fine-tuning: a pretrained SAC-N-GMM agent goes on learning on one task",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--from", dest="from_agent", type=Path, required=True,
                   help="the pretrained agent folder (e.g. recordings/train/sac-n-gmm-s0/agent_at_15625)")
    p.add_argument("--task", required=True, help="the task string, e.g. BDCA or \"AB'C'D\"")
    p.add_argument("--steps", type=int, required=True,
                   help="decisions of fine-tuning (1 decision = 16 interactions: 15625 = 250K interactions)")
    p.add_argument("--seed", type=int, default=0, help="seed of the task starts and the updates (default 0)")
    p.add_argument("--out", type=Path, default=None,
                   help="output folder (default recordings/train/finetune-<task slug>-s<seed>)")
    p.add_argument("--overwrite", action="store_true", help="write into --out even if it holds a previous run")
    _add_scene_args(p)
    add_engine_arguments(p, 2, "environment processes, or Ray actors with --engine ray (default 2: both cores); "
                               "the learner keeps the policy and steps them all at once")
    p.add_argument("--save-every", type=int, default=1000)


def _run_finetune(args: argparse.Namespace) -> int:
    from skillgraph.skill_ids import parse_task, skill_info

    torch.set_num_threads(1)
    seed = check_seed(args.seed, "--seed")
    if args.steps < 1:
        raise SkillgraphError("--steps must be >= 1")
    ids = parse_task(args.task, SKILL_TABLES[args.scene])
    args.skills_dir = args.skills_dir or skills_dir(args.scene)
    if not (args.from_agent / "agent.json").is_file():
        raise SkillgraphError(f"--from {args.from_agent}: not a saved agent folder (no agent.json)")
    slug = "-".join(skill_info(s).slug for s in ids)
    out = args.out or _default_out(args, f"finetune-{slug}-s{seed}")
    refuse_previous_run(out, args.overwrite)
    cfg = SACNGMMConfig(seed=seed)  # only the seed is used: the pretrained agent's config wins
    trainer = ssp_trainer(cfg, args.skills_dir, out, args.workers, resume=args.from_agent,
                          capacity=min(cfg.buffer_size, args.steps), task=" ".join(ids) if args.scene != "tabletop"
                          else "".join(ids), engine=args.engine, ray_address=args.ray_address, scene=args.scene)
    summary = run_online(trainer, args.steps, args.save_every)
    keys = ("decisions", "episodes_finished", "success_rate_last_50", "elapsed_s", "decisions_per_s", "stopped")
    print(json.dumps({k: summary[k] for k in keys}, indent=1))
    print(f"written to {out}/ (summary.json, agent/, log.csv (return / 10 = skills completed), curve.png: "
          f"whole-task success)")
    return 0 if summary["stopped"] is None else 1


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="skillgraph-train", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="algorithm", required=True, metavar="{sac-n-gmm,n-sac-gmm,finetune,sac-q}")
    _add_ssp_parsers(sub)
    _add_finetune_parser(sub)
    runners = {"sac-n-gmm": _run_sac_n_gmm, "n-sac-gmm": _run_sac_n_gmm, "finetune": _run_finetune}
    train_sacq: ModuleType | None
    try:
        from skillgraph_cli import train_sacq
    except ImportError:  # SAC-Q lives in its own module; without it only sac-n-gmm is offered
        train_sacq = None
    if train_sacq is not None:
        train_sacq.add_parser(sub)
        runners["sac-q"] = train_sacq.main
    args = p.parse_args(argv)
    try:
        return runners[args.algorithm](args)
    except (SkillgraphError, CheckpointError) as exc:
        print(f"skillgraph-train: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
