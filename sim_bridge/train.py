"""``skillgraph-train``: train the SAC-N-GMM refiner with Stochastic Skill Pretraining.

    skillgraph-train sac-n-gmm --steps 2000 --seed 0 --out recordings/train/sac-n-gmm-s0
    skillgraph-train sac-n-gmm --steps 500 --hidden 256 256 --latent 64   # a small, fast agent

Each episode draws a random skill and a random SSP start (scene in that skill's
precondition) in the macro-step refinement environment (``sim_bridge.refine_env``);
``--steps`` counts macro-steps (decisions), each 16 control steps. The first
``learning_starts`` decisions are random; then one SAC update (and one autoencoder
update) per decision. Written to ``--out``: ``log.csv`` (per episode), ``summary.json``
(config, seeds, versions, interactions/s), ``curve.png`` (success rate), and the agent
(``agent/``), saved every ``--save-every`` decisions and at the end; the last good
checkpoint stays if training stops on NaN/inf.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from sim_bridge.evaluate import load_skills
from sim_bridge.refine_env import RefineEnv
from skillgraph.errors import SkillgraphError
from skillgraph.replay import NonFiniteError
from skillgraph.sac_n_gmm import ImageReplay, SACNGMMAgent, SACNGMMConfig
from skillgraph.seeding import check_seed, versions


def train(cfg: SACNGMMConfig, steps: int, out: Path, skills_dir: Path, save_every: int = 1000,
          progress: bool = True) -> dict:
    torch.set_num_threads(1)  # small batches on 2 shared cores: one thread is far faster
    env = RefineEnv(load_skills(skills_dir))
    env.action_space.seed(cfg.seed)
    cond_dim = env.observation_space["skill_params" if cfg.conditioning == "params" else "skill"].shape[0]
    agent = SACNGMMAgent(cfg, cond_dim, env.action_space.shape[0])
    replay = ImageReplay(min(cfg.buffer_size, max(steps, 1)), agent.low_dim, agent.act_dim)
    out.mkdir(parents=True, exist_ok=True)
    log_f = open(out / "log.csv", "w", newline="")
    log = csv.writer(log_f)
    log.writerow(["episode", "decision", "skill", "success", "control_steps", "return", "wall_s"])
    obs, info = env.reset(seed=cfg.seed)
    episode, ep_return, successes, finished = 0, 0.0, [], 0
    t0 = time.perf_counter()
    last = {}
    stopped = None
    bar = tqdm(range(steps), desc="SSP", unit="dec", file=sys.stderr, disable=not progress, dynamic_ncols=True)
    try:
        for step in bar:
            if step < cfg.learning_starts:
                action = env.action_space.sample()
            else:
                action = agent.act(obs)
            next_obs, reward, terminated, truncated, info = env.step(action)
            replay.add(agent.low(obs), obs["gripper_image"], action, reward, agent.low(next_obs),
                       next_obs["gripper_image"], terminated, truncated)
            ep_return += reward
            obs = next_obs
            if step >= cfg.learning_starts:
                for _ in range(cfg.updates_per_step):
                    last = agent.update(replay)
            if terminated or truncated:
                successes.append(bool(info["success"]))
                log.writerow([episode, step + 1, info["skill"], int(info["success"]), info["steps"], ep_return,
                              round(time.perf_counter() - t0, 2)])
                episode += 1
                ep_return = 0.0
                obs, info = env.reset()
            if (step + 1) % save_every == 0:
                agent.save(out / "agent", {"decisions": step + 1})
            rate = (step + 1) / (time.perf_counter() - t0)
            recent = successes[-50:]
            bar.set_postfix(dec_s=f"{rate:.1f}", ctrl_s=f"{16 * rate:.0f}",
                            success=f"{np.mean(recent):.2f}" if recent else "-")
            finished = step + 1
    except NonFiniteError as exc:
        stopped = f"stopped on non-finite values at decision {finished}: {exc}; the last saved checkpoint is kept"
        print(f"skillgraph-train: {stopped}", file=sys.stderr)
    finally:
        bar.close()
        log_f.close()
        env.close()
    elapsed = time.perf_counter() - t0
    if stopped is None:
        agent.save(out / "agent", {"decisions": finished})
    summary = {
        "algorithm": "sac-n-gmm", "decisions": finished, "control_steps_approx": 16 * finished, "episodes": episode,
        "success_rate_last_50": float(np.mean(successes[-50:])) if successes else None,
        "elapsed_s": round(elapsed, 1), "decisions_per_s": finished / elapsed if elapsed else None,
        "config": asdict(cfg), "versions": versions(), "stopped": stopped, "last_losses": last,
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    _plot(successes, out / "curve.png")
    return summary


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
    ax.set_ylabel(f"success (moving mean)")
    ax.set_ylim(0, 1)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="skillgraph-train", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("algorithm", choices=("sac-n-gmm",), help="what to train")
    p.add_argument("--steps", type=int, required=True, help="macro-step decisions to collect")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, default=None, help="output folder (default recordings/train/<alg>-s<seed>)")
    p.add_argument("--skills-dir", type=Path, default=Path("policies/skills"))
    p.add_argument("--hidden", type=int, nargs="+", default=[1024, 1024], help="SAC layer sizes (default 1024 1024)")
    p.add_argument("--latent", type=int, default=256, help="image latent size (default 256)")
    p.add_argument("--conditioning", choices=("params", "onehot"), default="params")
    p.add_argument("--learning-starts", type=int, default=256)
    p.add_argument("--batch-size", type=int, default=32)
    p.add_argument("--save-every", type=int, default=1000)
    args = p.parse_args(argv)
    try:
        seed = check_seed(args.seed, "--seed")
        if args.steps < 1:
            raise SkillgraphError("--steps must be >= 1")
        cfg = SACNGMMConfig(latent_dim=args.latent, conditioning=args.conditioning, hidden=tuple(args.hidden),
                            learning_starts=args.learning_starts, batch_size=args.batch_size, seed=seed)
        out = args.out or Path("recordings/train") / f"sac-n-gmm-s{seed}"
        summary = train(cfg, args.steps, out, args.skills_dir, args.save_every)
    except SkillgraphError as exc:
        print(f"skillgraph-train: error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps({k: summary[k] for k in ("decisions", "episodes", "success_rate_last_50", "elapsed_s",
                                              "decisions_per_s", "stopped")}, indent=1))
    print(f"written to {out}/ (log.csv, summary.json, curve.png, agent/)")
    return 0 if summary["stopped"] is None else 1


if __name__ == "__main__":
    sys.exit(main())
