"""``skillgraph-train``: train the SAC-N-GMM refiner (Stochastic Skill Pretraining) or SAC-Q.

    skillgraph-train sac-n-gmm --steps 2000 --seed 0 --out recordings/train/sac-n-gmm-s0
    skillgraph-train sac-n-gmm --steps 500 --hidden 256 256 --latent 64   # a small, fast agent
    skillgraph-train sac-n-gmm --steps 4000 --record-bags recordings/rollouts/s0   # keep the rollouts
    skillgraph-train sac-n-gmm --from-bags recordings/rollouts/s0 --steps 4000      # learn from them, no sim
    skillgraph-train sac-q --help                                                  # box stacking

SAC-N-GMM: each episode draws a random skill and a random SSP start (scene in that
skill's precondition) in the macro-step refinement environment (``sim_bridge.tabletop.refine_env``);
``--steps`` counts decisions (macro-steps, 16 control steps each). ``--workers`` environment
processes step while this process runs the gradient updates, so collection and learning
overlap on both cores (results are identical for a given seed and worker count). The
first ``learning_starts`` decisions are random; then ``updates_per_step`` SAC updates per
decision (the autoencoder every ``ae_updates_every`` updates).

``--record-bags DIR`` writes the rollouts as a rosbag2 bag (observations, deltas, rewards,
terminated/truncated, skills, seeds: ``skillgraph.sacngmm.rollout_bag``); ``--from-bags`` fills the
replay buffer from such bags and runs ``--steps`` gradient updates with no simulator.

Written to ``--out``: ``log.csv`` (per episode), ``summary.json`` (config, seeds, versions,
rates), ``curve.png`` (success rate), and the agent (``agent/``), saved every
``--save-every`` decisions and at the end; the last good checkpoint stays if training
stops on NaN/inf. ``--resume DIR`` continues from a saved agent (its config wins).
"""

from __future__ import annotations

import argparse
import csv
import functools
import json
import sys
import time
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from policies import SKILLS_DIR
from skillgraph.errors import SkillgraphError
from skillgraph.skills.refinement import RefinementSpace
from skillgraph.rl.replay import NonFiniteError
from skillgraph.sacngmm.rollout_bag import fill_replay, find_bags
from skillgraph.rl.sac import CheckpointError
from skillgraph.sacngmm.agent import ImageReplay, SACNGMMAgent, SACNGMMConfig, conditioning_vectors
from skillgraph.seeding import check_seed, versions
from skillgraph.skills.skill_file import load_skills
from skillgraph.skill_ids import SKILL_IDS

MACRO_STEPS_PER_DECISION = 16


def make_refine_env(skills_dir: str, skill: str | None = None, no_quaternion: bool = False,
                    chain_prob: float = 0.0):
    """Top-level (picklable) factory for environment worker processes."""
    import logging
    import multiprocessing

    from sim_bridge.tabletop.refine_env import RefineEnv

    # Random SSP actions push targets against the workspace box all the time; the world's
    # clamp warnings would bury the progress bar (the clamp itself still applies). Only in
    # worker processes: the vector env also builds one env here to read the spaces.
    if multiprocessing.parent_process() is not None:
        logging.getLogger("sim_bridge").setLevel(logging.ERROR)
    from skillgraph.skills.refinement import rotation_free_mask

    skills = load_skills(Path(skills_dir))
    mask = rotation_free_mask(next(iter(skills.values()))) if no_quaternion else None
    return RefineEnv(skills, skill=skill, field_mask=mask, chain_prob=chain_prob)


def _vector_env(skills_dir: Path, workers: int, skill: str | None, no_quaternion: bool, chain_prob: float = 0.0):
    from gymnasium.vector import AsyncVectorEnv, AutoresetMode

    fns = [functools.partial(make_refine_env, str(skills_dir), skill, no_quaternion, chain_prob)] * workers
    # SAME_STEP: a finished episode's last observation comes back in info["final_obs"] and
    # the reset observation in obs, so every step yields one transition per worker.
    return AsyncVectorEnv(fns, context="spawn", autoreset_mode=AutoresetMode.SAME_STEP)


def _row(obs: dict[str, np.ndarray], i: int) -> dict[str, np.ndarray]:
    return {k: v[i] for k, v in obs.items()}


class SSPTrainer:
    """Stochastic Skill Pretraining: collection in ``workers`` processes, updates here.

    Kept as an object so a test can compare ``replay`` after an online run with a buffer
    rebuilt from the run's bag (``skillgraph.sacngmm.rollout_bag.fill_replay``)."""

    def __init__(self, cfg: SACNGMMConfig, skills_dir: Path, out: Path, workers: int = 2,
                 record_bags: Path | None = None, resume: Path | None = None, capacity: int | None = None,
                 skill: str | None = None, no_quaternion: bool = False, chain_prob: float = 0.0) -> None:
        if workers < 1:
            raise SkillgraphError(f"--workers must be >= 1, got {workers}")
        self.skills = load_skills(skills_dir)
        self.spaces = {sid: RefinementSpace(s) for sid, s in self.skills.items()}
        self.cond = conditioning_vectors(self.skills)
        act_dim = next(iter(self.spaces.values())).size
        cond_dim = len(SKILL_IDS) if cfg.conditioning == "onehot" else next(iter(self.cond.values())).size
        if resume is not None:
            self.agent = SACNGMMAgent.load(resume, cond_dim=cond_dim, act_dim=act_dim)
            self.cfg = replace(self.agent.cfg, seed=cfg.seed)
        else:
            self.agent = SACNGMMAgent(cfg, cond_dim, act_dim)
            self.cfg = cfg
        self.skills_dir, self.out, self.workers = skills_dir, out, workers
        self.record_bags = record_bags
        self.skill, self.no_quaternion = skill, no_quaternion
        if not 0.0 <= chain_prob <= 1.0:
            raise SkillgraphError(f"--chain-starts must be in [0, 1], got {chain_prob}")
        self.chain_prob = chain_prob
        self.replay = ImageReplay(capacity or self.cfg.buffer_size, self.agent.low_dim, act_dim)

    def low_of(self, skill: str, ee_pose: np.ndarray) -> np.ndarray:
        """The image-free observation part from a skill id and pose (the bag reader's view)."""
        one_hot = np.zeros(len(SKILL_IDS), np.float32)
        one_hot[SKILL_IDS.index(skill)] = 1.0
        return self.agent.low({"ee_pose": ee_pose, "skill_params": self.cond[skill], "skill": one_hot})

    # -- online: collect + learn ------------------------------------------------------
    def run(self, steps: int, save_every: int = 1000, progress: bool = True) -> dict[str, Any]:
        torch.set_num_threads(1)  # small batches on 2 shared cores: one thread is far faster
        cfg, agent, replay, n = self.cfg, self.agent, self.replay, self.workers
        self.out.mkdir(parents=True, exist_ok=True)
        envs = _vector_env(self.skills_dir, n, self.skill, self.no_quaternion, self.chain_prob)
        envs.action_space.seed(cfg.seed)
        writer = None
        if self.record_bags is not None:
            from sim_bridge.tabletop.rollout_writer import RolloutBagWriter

            writer = RolloutBagWriter(self.record_bags, {"seed": str(cfg.seed), "workers": str(n),
                                                         "config": json.dumps(asdict(cfg))}).__enter__()
        log_f = open(self.out / "log.csv", "w", newline="")
        log = csv.writer(log_f)
        log.writerow(["episode", "decision", "env", "skill", "success", "control_steps", "return", "wall_s",
                      "prev_skill", "episode_seed"])
        t0 = time.perf_counter()
        stopped, last = None, {}
        successes: list[bool] = []
        chained = prefix_steps = 0  # episodes started after another skill, and that skill's control steps
        episode = 0
        decisions = 0
        bar = tqdm(total=steps, desc="SSP", unit="dec", file=sys.stderr, disable=not progress, dynamic_ncols=True)
        try:
            obs, info = envs.reset(seed=cfg.seed)
            ep_skill = list(info["skill"])
            ep_prev = [str(p) for p in info["prev_skill"]]  # the skill run first (chained starts), or ""
            ep_seed = [int(s) for s in info["episode_seed"]]
            ep_index = list(range(n))
            chained += sum(bool(p) for p in info["prev_skill"])
            prefix_steps += int(np.sum(info["prefix_steps"]))
            episode = n
            ep_return = [0.0] * n
            stamps = [writer.observation(obs["ee_pose"][i], obs["gripper_image"][i]) if writer else 0
                      for i in range(n)]
            while decisions < steps:
                if decisions < cfg.learning_starts and not cfg.residual_init:
                    actions = envs.action_space.sample()
                else:
                    actions = agent.act_batch(obs)
                envs.step_async(actions)
                # Learn while the workers simulate: the overlap is what uses both cores.
                if decisions >= cfg.learning_starts:
                    for _ in range(n * cfg.updates_per_step):
                        last = agent.update(replay)
                next_obs, reward, terminated, truncated, info = envs.step_wait()
                final = info.get("final_obs")
                final_info = info.get("final_info", {})
                for i in range(n):
                    done = bool(terminated[i] or truncated[i])
                    nxt = final[i] if done else _row(next_obs, i)
                    replay.add(agent.low(_row(obs, i)), obs["gripper_image"][i], actions[i], float(reward[i]),
                               agent.low(nxt), nxt["gripper_image"], bool(terminated[i]), bool(truncated[i]))
                    steps_i = int(final_info["steps"][i] if done else info["steps"][i])
                    success = bool(final_info["success"][i]) if done else bool(info["success"][i])
                    if writer is not None:
                        next_stamp = writer.observation(nxt["ee_pose"], nxt["gripper_image"])
                        writer.transition(
                            delta=self.spaces[ep_skill[i]].from_action(actions[i]), env=i, episode=ep_index[i],
                            decision=decisions, skill=ep_skill[i], episode_seed=ep_seed[i], reward=reward[i],
                            terminated=terminated[i], truncated=truncated[i], success=success,
                            control_steps=steps_i, obs_stamp_ns=stamps[i], next_obs_stamp_ns=next_stamp)
                        stamps[i] = next_stamp
                    ep_return[i] += float(reward[i])
                    decisions += 1
                    if done:
                        successes.append(success)
                        log.writerow([ep_index[i], decisions, i, ep_skill[i], int(success), steps_i,
                                      ep_return[i], round(time.perf_counter() - t0, 2), ep_prev[i], ep_seed[i]])
                        log_f.flush()  # a run stopped midway still leaves its log
                        ep_skill[i], ep_seed[i] = str(info["skill"][i]), int(info["episode_seed"][i])
                        ep_prev[i] = str(info["prev_skill"][i])
                        chained += bool(ep_prev[i])
                        prefix_steps += int(info["prefix_steps"][i])
                        ep_index[i], episode, ep_return[i] = episode, episode + 1, 0.0
                        if writer is not None:  # the reset observation starts the next episode
                            stamps[i] = writer.observation(next_obs["ee_pose"][i], next_obs["gripper_image"][i])
                obs = next_obs
                if decisions // save_every != (decisions - n) // save_every:
                    agent.save(self.out / "agent", {"decisions": decisions})
                rate = decisions / (time.perf_counter() - t0)
                recent = successes[-50:]
                bar.update(n)
                bar.set_postfix(dec_s=f"{rate:.1f}", ctrl_s=f"{MACRO_STEPS_PER_DECISION * rate:.0f}",
                                success=f"{np.mean(recent):.2f}" if recent else "-")
        except NonFiniteError as exc:
            stopped = f"stopped on non-finite values at decision {decisions}: {exc}; the last saved checkpoint is kept"
            print(f"skillgraph-train: {stopped}", file=sys.stderr)
        finally:
            bar.close()
            log_f.close()
            envs.close()
            if writer is not None:
                writer.__exit__(None, None, None)
        elapsed = time.perf_counter() - t0
        if stopped is None:
            agent.save(self.out / "agent", {"decisions": decisions})
        summary = {
            "algorithm": "sac-n-gmm" if self.skill is None else f"n-sac-gmm/{self.skill}", "mode": "online",
            "no_quaternion": self.no_quaternion, "chain_starts": self.chain_prob,
            "chained_episodes": chained, "prefix_control_steps": prefix_steps, "decisions": decisions,
            "control_steps_approx": MACRO_STEPS_PER_DECISION * decisions,
            "episodes_finished": len(successes), "workers": n,
            "success_rate_last_50": float(np.mean(successes[-50:])) if successes else None,
            "elapsed_s": round(elapsed, 1), "decisions_per_s": decisions / elapsed if elapsed else None,
            "sac_updates": agent.sac.updates, "rollout_bag": str(self.record_bags) if self.record_bags else None,
            "config": asdict(cfg), "versions": versions(), "stopped": stopped, "last_losses": last,
        }
        (self.out / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
        _plot(successes, self.out / "curve.png")
        return summary

    # -- offline: bags -> buffer -> updates ---------------------------------------------
    def run_from_bags(self, bags: list[Path], updates: int, progress: bool = True) -> dict[str, Any]:
        torch.set_num_threads(1)
        self.out.mkdir(parents=True, exist_ok=True)
        t0 = time.perf_counter()
        n = fill_replay(bags, self.replay, self.spaces, self.low_of)
        t_fill = time.perf_counter() - t0
        if n == 0:
            raise SkillgraphError(f"the bags hold no transitions: {', '.join(map(str, bags))}")
        stopped, last, done = None, {}, 0
        bar = tqdm(range(updates), desc="updates", unit="upd", file=sys.stderr, disable=not progress)
        try:
            for done in bar:
                last = self.agent.update(self.replay)
            done = updates
        except NonFiniteError as exc:
            stopped = f"stopped on non-finite values at update {done}: {exc}; nothing saved"
            print(f"skillgraph-train: {stopped}", file=sys.stderr)
        finally:
            bar.close()
        if stopped is None:
            self.agent.save(self.out / "agent", {"updates_from_bags": done, "bags": [str(b) for b in bags]})
        elapsed = time.perf_counter() - t0
        summary = {"algorithm": "sac-n-gmm", "mode": "from-bags", "bags": [str(b) for b in bags],
                   "transitions": n, "fill_s": round(t_fill, 2), "updates": done, "elapsed_s": round(elapsed, 1),
                   "config": asdict(self.cfg), "versions": versions(), "stopped": stopped, "last_losses": last}
        (self.out / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
        return summary


def train(cfg: SACNGMMConfig, steps: int, out: Path, skills_dir: Path, save_every: int = 1000,
          progress: bool = True, workers: int = 1, record_bags: Path | None = None) -> dict:
    """One online SSP run (see ``SSPTrainer``); returns the summary written to ``out``."""
    cap = min(cfg.buffer_size, max(steps, 1))
    return SSPTrainer(cfg, skills_dir, out, workers, record_bags, capacity=cap).run(steps, save_every, progress)


def _plot(successes: list[bool], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3))
    if successes:
        s = np.asarray(successes, float)
        w = min(50, len(s))
        ax.plot(np.arange(w, len(s) + 1), np.convolve(s, np.ones(w) / w, mode="valid"))
    ax.set_xlabel("episode")
    ax.set_ylabel("success (moving mean)")
    ax.set_ylim(0, 1)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _add_ssp_parsers(sub) -> None:
    for name, helptext in (("sac-n-gmm", "the SAC-N-GMM refiner: one skill-conditioned SAC (Stochastic Skill "
                                         "Pretraining)"),
                           ("n-sac-gmm", "the N-SAC-GMM baseline: one SAC per skill, --steps split evenly "
                                         "over the 7 skills (same total budget)")):
        p = sub.add_parser(name, help=helptext, description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
        _add_ssp_args(p)


def _add_ssp_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--steps", type=int, required=True,
                   help="decisions to collect (online) or gradient updates (--from-bags)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, default=None, help="output folder (default recordings/train/sac-n-gmm-s<seed>)")
    p.add_argument("--skills-dir", type=Path, default=SKILLS_DIR,
                   help="skill files (default: the shipped ones, policies/skills)")
    p.add_argument("--workers", type=int, default=2, help="environment processes (default 2: both cores)")
    p.add_argument("--hidden", type=int, nargs="+", default=[1024, 1024], help="SAC layer sizes (default 1024 1024)")
    p.add_argument("--latent", type=int, default=256, help="image latent size (default 256)")
    p.add_argument("--ae-channels", type=int, nargs=4, default=[32, 64, 128, 256],
                   help="autoencoder conv channels (default 32 64 128 256)")
    p.add_argument("--ae-updates-every", type=int, default=1,
                   help="one autoencoder update per N SAC updates (0: keep the pretrained encoder frozen)")
    p.add_argument("--ae-pretrain-demos", type=Path, nargs="+", default=None,
                   help="pretrain the autoencoder on these demonstration bags' gripper images first")
    p.add_argument("--ae-pretrain-steps", type=int, default=2000, help="autoencoder pretraining minibatches")
    p.add_argument("--conditioning", choices=("params", "onehot"), default="params",
                   help="condition on the skill's initial GMM parameters (official) or a one-hot")
    p.add_argument("--learning-starts", type=int, default=256, help="random decisions before learning")
    p.add_argument("--residual-init", action="store_true",
                   help="start the actor at the zero delta (std e^-4) and warm up with it instead of uniform "
                        "random deltas: SSP starts from the raw skills (not in the paper)")
    p.add_argument("--batch-size", type=int, default=32)
    p.add_argument("--lr", type=float, default=3e-5, help="learning rate (critic; actor too unless --lr-actor)")
    p.add_argument("--lr-actor", type=float, default=None, help="actor learning rate (default --lr)")
    p.add_argument("--action-l2", type=float, default=0.0,
                   help="penalty on the squared action in the actor loss: keeps refinements small (default 0)")
    p.add_argument("--save-every", type=int, default=1000)
    p.add_argument("--record-bags", type=Path, default=None, help="write the rollouts to this bag directory")
    p.add_argument("--from-bags", type=Path, nargs="+", default=None,
                   help="learn from these rollout bags (or folders of bags), no simulator")
    p.add_argument("--resume", type=Path, default=None, help="continue from this saved agent folder")
    p.add_argument("--no-quaternion", action="store_true",
                   help="ablation: no orientation refinement (the deltas' rotation fields are zeroed)")
    p.add_argument("--chain-starts", type=float, default=0.0, metavar="P",
                   help="fraction of episodes that start where another skill, run unrefined, ends -- as every "
                        "skill but the first does in a task (default 0: the paper's SSP starts only)")


def _run_sac_n_gmm(args: argparse.Namespace) -> int:
    """sac-n-gmm and n-sac-gmm share their options; n-sac-gmm branches off once the config is built."""
    torch.set_num_threads(1)  # before anything trains (AE pretraining too): 1 thread is far faster here
    seed = check_seed(args.seed, "--seed")
    if args.steps < 1:
        raise SkillgraphError("--steps must be >= 1")
    if args.ae_updates_every < 0:
        raise SkillgraphError("--ae-updates-every must be >= 0")
    if args.ae_updates_every == 0 and not (args.ae_pretrain_demos or args.resume):
        raise SkillgraphError("--ae-updates-every 0 freezes the encoder: give --ae-pretrain-demos (or --resume)")
    cfg = SACNGMMConfig(latent_dim=args.latent, ae_channels=tuple(args.ae_channels), conditioning=args.conditioning,
                        hidden=tuple(args.hidden), learning_starts=args.learning_starts, batch_size=args.batch_size,
                        lr=args.lr, lr_actor=args.lr_actor, action_l2=args.action_l2,
                        ae_updates_every=args.ae_updates_every, residual_init=args.residual_init,
                        seed=seed)
    variant = ("-noquat" if args.no_quaternion else "") + ("-chain" if args.chain_starts else "")
    out = args.out or Path("recordings/train") / f"{args.algorithm}{variant}-s{seed}"
    if args.no_quaternion and args.record_bags:
        raise SkillgraphError("--record-bags with --no-quaternion is refused: the zeroed rotation fields would "
                              "not give back the policy's actions")
    if args.algorithm == "n-sac-gmm":
        return _run_n_sac_gmm(args, cfg, out)
    if args.from_bags:
        trainer = SSPTrainer(cfg, args.skills_dir, out, 1, resume=args.resume)
        summary = trainer.run_from_bags(find_bags(args.from_bags), args.steps)
        keys = ("transitions", "updates", "elapsed_s", "stopped")
    else:
        cap = min(cfg.buffer_size, max(args.steps, 1))
        trainer = SSPTrainer(cfg, args.skills_dir, out, args.workers, args.record_bags, args.resume, capacity=cap,
                             no_quaternion=args.no_quaternion, chain_prob=args.chain_starts)
        _pretrain(trainer, args)
        summary = trainer.run(args.steps, args.save_every)
        keys = ("decisions", "episodes_finished", "success_rate_last_50", "elapsed_s", "decisions_per_s", "stopped")
    print(json.dumps({k: summary[k] for k in keys}, indent=1))
    print(f"written to {out}/ (summary.json, agent/{', log.csv, curve.png' if not args.from_bags else ''})")
    return 0 if summary["stopped"] is None else 1


def _pretrain(trainer: SSPTrainer, args: argparse.Namespace) -> None:
    if args.ae_pretrain_demos:
        from skillgraph.sacngmm.agent import demo_images

        losses = trainer.agent.pretrain_ae(demo_images(args.ae_pretrain_demos), args.ae_pretrain_steps, True)
        print(f"autoencoder pretrained: reconstruction MSE {losses[0]:.4f} -> {np.mean(losses[-50:]):.4f}",
              file=sys.stderr)


def _run_n_sac_gmm(args: argparse.Namespace, cfg: SACNGMMConfig, out: Path) -> int:
    """Seven independent agents, each on its own skill, ``--steps // 7`` decisions each."""
    from skillgraph.skill_ids import skill_info

    if args.from_bags or args.resume:
        raise SkillgraphError("n-sac-gmm trains from scratch online (no --from-bags / --resume)")
    per_skill = max(1, args.steps // len(SKILL_IDS))
    summaries = {}
    for sid in SKILL_IDS:
        sub = out / skill_info(sid).slug
        print(f"n-sac-gmm: skill {sid}: {per_skill} decisions -> {sub}", file=sys.stderr)
        trainer = SSPTrainer(cfg, args.skills_dir, sub, args.workers, capacity=min(cfg.buffer_size, per_skill),
                             skill=sid, no_quaternion=args.no_quaternion, chain_prob=args.chain_starts)
        _pretrain(trainer, args)
        summaries[sid] = trainer.run(per_skill, args.save_every)
    total = {"algorithm": "n-sac-gmm", "decisions_per_skill": per_skill,
             "decisions": sum(s["decisions"] for s in summaries.values()),
             "elapsed_s": round(sum(s["elapsed_s"] for s in summaries.values()), 1),
             "success_rate_last_50": {sid: s["success_rate_last_50"] for sid, s in summaries.items()},
             "stopped": {sid: s["stopped"] for sid, s in summaries.items() if s["stopped"]} or None,
             "config": asdict(cfg), "versions": versions()}
    (out / "summary.json").write_text(json.dumps(total, indent=1) + "\n")
    print(json.dumps({k: total[k] for k in ("decisions", "elapsed_s", "success_rate_last_50", "stopped")}, indent=1))
    print(f"written to {out}/ (one agent folder per skill; evaluate with skillgraph-eval --policy n-sac-gmm "
          f"--agents {out})")
    return 0 if total["stopped"] is None else 1


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="skillgraph-train", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="algorithm", required=True, metavar="{sac-n-gmm,n-sac-gmm,sac-q}")
    _add_ssp_parsers(sub)
    runners = {"sac-n-gmm": _run_sac_n_gmm, "n-sac-gmm": _run_sac_n_gmm}
    try:
        from ros_nodes.cli import train_sacq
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
