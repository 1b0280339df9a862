"""SAC-N-GMM training speed: our SAC against stable-baselines3's, and SSP collection, in one run.

    make bench-sac                       # puts stable-baselines3 2.9.2 (+ torch 2.13.0) into .venv-bench,
                                         # then runs this
    python bench/sac.py --peer-python .venv-bench/bin/python --rounds 5 --seconds 2

What is measured (each for ``--seconds`` per round, ``--rounds`` rounds interleaved so
machine noise hits every line alike; medians reported; one torch thread everywhere):

* SAC gradient updates/s of ``skillgraph.rl.sac.SAC`` with the dimensions of the default
  SAC-N-GMM agent (``SACNGMMConfig``): input = EE pose (7) + image latent (256) +
  conditioning vector (the skills' initial GMM parameters, from the shipped skills),
  action = the refinement delta (K x 10), two 1024-unit layers, batch 32, fixed alpha.
  One update = ``ReplayBuffer.sample`` + ``SAC.update`` on a buffer of random transitions.
* the same for stable-baselines3 ``SAC("MlpPolicy")`` with the same Box spaces, layer
  sizes, batch size, learning rates, tau, gamma and fixed entropy coefficient, its replay
  buffer filled with random transitions, timed as ``model.train(gradient_steps=N,
  batch_size=B)`` (sampling included). It runs in its own interpreter (``--peer-python``,
  this script with ``--sb3-worker``: a persistent process answering one JSON line per
  round) so its pins never touch ours. Ratio = ours / SB3 per round, then the median.
* what our agent adds per decision on top of the SAC step (SB3 has no image part):
  the autoencoder's ``train_step`` on the batch's 32 images, the latents of the batch
  (``features`` of 32 images and 32 next images), the whole ``SACNGMMAgent.update``
  (sample from ``ImageReplay`` + latents + SAC + AE step), and ``agent.act`` (one image
  encoded + actor forward).
* the same per-decision costs for the agent that was trained and shipped (``--recipe``:
  256x256 nets, 32-D latent, small frozen autoencoder whose latents are cached in the
  replay): one ``ImageReplay.add`` of a new transition + ``SACNGMMAgent.update``, and ``act``.
* SSP collection: ``RefineEnv`` macro-steps (decisions)/s and control steps/s with
  random actions (resets included), in this process and in 2 spawned worker
  processes (one env each) running at once; their rates are summed (the workspace-clamp
  warnings random deltas cause are silenced). And the physics alone: ``stepSimulation``
  calls/s of the same world (a decision is 16 control steps x 8 substeps).

Projection for ``--interactions`` (500K) on 2 cores, from the medians. An interaction is
one control step, as the SAC-N-GMM paper and its code count it, and one decision holds for
16 of them: N = interactions / 16 decisions (500K interactions = 31,250 decisions).

* serial: ``N * (1/collect_2proc + t_act + t_agent_update)`` (collection at the 2-process
  rate, then one full agent update -- SAC + latents + AE -- per decision);
* overlapped (a collector core and a learner core, perfect pipelining):
  ``N * max(1/collect_1proc + t_act, t_agent_update)``;
* the lower bound of any schedule on 2 cores: all the CPU work divided by two,
  ``N * (1/collect_1proc + t_act + t_agent_update) / 2``, for the paper-size and the shipped
  agent; and the floors that no learner can beat: collection alone
  (``N / collect_2proc``) and the physics substeps alone (``N * 128 / steps_per_s / 2``).

Goals: our updates/s >= SB3's; SSP of 500K interactions <= 5 minutes of wall time on the
2 cores (the skill-chaining issue; the paper: 8.5 h on an RTX 2080 Ti), reported with its
ratio to the physics floor measured in the same run (``ssp_over_physics_floor``, the
shipped recipe's two-core bound over the physics floor). Results go to ``bench/sac.json``.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import platform
import subprocess
import sys
import time
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

import benchlib  # bench/benchlib.py, first: it puts this checkout on sys.path
import numpy as np

REPO = benchlib.REPO

SB3_INSTALL_HINT = ("install it with `make bench-sac` (or: python3.11 -m venv .venv-bench && "
                    ".venv-bench/bin/pip install \"torch==2.13.0\" \"stable-baselines3==2.9.2\")")


# -- stable-baselines3 side (runs in the peer interpreter; imports nothing of ours) --------------
def sb3_worker(p: argparse.Namespace) -> int:
    """Build SB3's SAC on a dummy env, fill its buffer, then answer ``run SECONDS`` lines on stdin."""
    import importlib.metadata as md

    try:
        import gymnasium as gym
        import torch
        from stable_baselines3 import SAC
        from stable_baselines3.common.logger import configure
    except ImportError as exc:
        print(json.dumps({"error": f"{exc}; {SB3_INSTALL_HINT}"}), flush=True)
        return 3
    torch.set_num_threads(1)

    class Dummy(gym.Env):
        observation_space = gym.spaces.Box(-np.inf, np.inf, (p.obs_dim,), np.float32)
        action_space = gym.spaces.Box(-1.0, 1.0, (p.act_dim,), np.float32)

        def reset(self, *, seed: int | None = None, options: dict | None = None):
            super().reset(seed=seed)
            return np.zeros(p.obs_dim, np.float32), {}

        def step(self, action: np.ndarray):
            return np.zeros(p.obs_dim, np.float32), 0.0, False, False, {}

    hidden = list(p.hidden)
    model = SAC("MlpPolicy", Dummy(), policy_kwargs=dict(net_arch=dict(pi=hidden, qf=hidden)),
                batch_size=p.batch_size, buffer_size=p.buffer, learning_starts=0, learning_rate=p.lr,
                tau=p.tau, gamma=p.gamma, ent_coef=p.alpha, device="cpu", seed=0, verbose=0)
    model.set_logger(configure(None, []))
    rb = model.replay_buffer
    rng = np.random.default_rng(0)
    n = rb.buffer_size
    rb.observations[:] = rng.standard_normal(rb.observations.shape).astype(np.float32)
    rb.next_observations[:] = rng.standard_normal(rb.next_observations.shape).astype(np.float32)
    rb.actions[:] = rng.uniform(-1, 1, rb.actions.shape).astype(np.float32)
    rb.rewards[:] = (rng.random((n, 1)) < 0.05) * 10.0
    rb.dones[:] = rb.rewards > 0
    rb.pos, rb.full = 0, True
    model.train(gradient_steps=10, batch_size=p.batch_size)  # warm-up
    n_params = {"actor": sum(x.numel() for x in model.actor.parameters()),
                "critic": sum(x.numel() for x in model.critic.parameters())}
    print(json.dumps({"ready": True, "params": n_params,
                      "versions": {"python": platform.python_version(),
                                   "stable_baselines3": md.version("stable-baselines3"),
                                   "torch": md.version("torch"), "gymnasium": md.version("gymnasium"),
                                   "numpy": md.version("numpy")}}), flush=True)
    chunk = 10
    for line in sys.stdin:
        cmd = line.split()
        if not cmd or cmd[0] == "quit":
            break
        seconds = float(cmd[1])
        done, t0 = 0, time.perf_counter()
        while time.perf_counter() - t0 < seconds:
            model.train(gradient_steps=chunk, batch_size=p.batch_size)
            done += chunk
        print(json.dumps({"updates_per_s": done / (time.perf_counter() - t0), "updates": done}), flush=True)
    return 0


class SB3Peer:
    """The persistent ``--sb3-worker`` subprocess."""

    def __init__(self, python: str, dims: dict[str, Any]) -> None:
        cmd = [python, str(Path(__file__).resolve()), "--sb3-worker", "--obs-dim", str(dims["obs_dim"]),
               "--act-dim", str(dims["act_dim"]), "--batch-size", str(dims["batch_size"]),
               "--buffer", str(dims["buffer"]), "--lr", str(dims["lr"]), "--tau", str(dims["tau"]),
               "--gamma", str(dims["gamma"]), "--alpha", str(dims["alpha"]),
               "--hidden", *map(str, dims["hidden"])]
        self.proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        self.hello = self._read()
        if "error" in self.hello:
            raise RuntimeError(self.hello["error"])

    def _read(self) -> dict:
        line = self.proc.stdout.readline()
        if not line:
            rc = self.proc.wait(timeout=30)
            raise RuntimeError(f"SB3 worker exited (rc {rc}) without an answer; {SB3_INSTALL_HINT}")
        return json.loads(line)

    def run(self, seconds: float) -> dict:
        self.proc.stdin.write(f"run {seconds}\n")
        self.proc.stdin.flush()
        return self._read()

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.stdin.write("quit\n")
            self.proc.stdin.close()
            self.proc.wait(timeout=30)


# -- SSP collection workers (spawned, .venv interpreter) -----------------------------------------
def _collect(env: Any, seconds: float, seed: int) -> dict[str, float]:
    """Random-action macro-steps for ``seconds`` (resets included): decisions and control steps."""
    env.action_space.seed(seed)
    env.reset(seed=seed)
    decisions = control = episodes = 0
    prev = 0
    t0 = time.perf_counter()
    while True:
        _, _, term, trunc, info = env.step(env.action_space.sample())
        decisions += 1
        control += info["steps"] - prev
        prev = info["steps"]
        if term or trunc:
            episodes += 1
            env.reset()
            prev = 0
        dt = time.perf_counter() - t0
        if dt >= seconds:
            return {"decisions_per_s": decisions / dt, "control_steps_per_s": control / dt,
                    "episodes": episodes, "decisions": decisions, "seconds": dt}


def _quiet() -> None:
    """Random deltas push many targets out of the workspace box; the clamp warnings are noise here."""
    logging.getLogger("sim_bridge").setLevel(logging.ERROR)


def _env_worker(conn: Connection, skills_dir: str, seed: int) -> None:
    import torch

    _quiet()

    torch.set_num_threads(1)
    from sim_bridge.tabletop.refine_env import RefineEnv
    from skillgraph_cli.evaluate import load_skills

    env = RefineEnv(load_skills(skills_dir))
    conn.send("ready")
    round_ = 0
    while True:
        msg = conn.recv()
        if msg is None:
            break
        conn.send(_collect(env, float(msg), seed + 1000 * round_))
        round_ += 1
    env.close()


def main(argv: list[str] | None = None) -> int:
    ap = benchlib.parser(__doc__, __file__)
    ap.add_argument("--peer-python", default=str(REPO / ".venv-bench" / "bin" / "python"),
                    help="interpreter with stable-baselines3 (make bench-sac installs it into .venv-bench)")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--seconds", type=float, default=2.0, help="seconds per measurement per round")
    ap.add_argument("--buffer", type=int, default=10_000, help="random transitions in each SAC replay buffer")
    ap.add_argument("--image-buffer", type=int, default=2_048, help="transitions in our image replay")
    ap.add_argument("--interactions", type=int, default=500_000,
                    help="interactions (control steps) for the projection; decisions = interactions / 16")
    ap.add_argument("--skills-dir", type=Path, default=REPO / "policies" / "skills")
    # --sb3-worker mode (internal: the driver starts it in the peer interpreter)
    ap.add_argument("--sb3-worker", action="store_true", help=argparse.SUPPRESS)
    for name, typ in (("--obs-dim", int), ("--act-dim", int), ("--batch-size", int), ("--lr", float),
                      ("--tau", float), ("--gamma", float), ("--alpha", float)):
        ap.add_argument(name, type=typ, help=argparse.SUPPRESS)
    ap.add_argument("--hidden", type=int, nargs="+", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.sb3_worker:
        return sb3_worker(args)
    if not Path(args.peer_python).exists():
        print(f"bench/sac.py: peer interpreter {args.peer_python} not found; {SB3_INSTALL_HINT}", file=sys.stderr)
        return 2
    return drive(args, benchlib.start())  # the machine's load before, during and after (bench/machine_load.py)


def _random_image_replay(ir: Any, rng: np.random.Generator) -> Any:
    """Fill an ``ImageReplay`` with random transitions (speed only depends on the shapes)."""
    f = ir.flat
    f.obs[:] = rng.standard_normal(f.obs.shape).astype(np.float32)
    f.next_obs[:] = rng.standard_normal(f.next_obs.shape).astype(np.float32)
    f.actions[:] = rng.uniform(-1, 1, f.actions.shape).astype(np.float32)
    f.pos, f.size = 0, len(f.obs)
    ir.images[:] = rng.integers(0, 256, ir.images.shape, dtype=np.uint8)
    ir.next_images[:] = rng.integers(0, 256, ir.next_images.shape, dtype=np.uint8)
    return ir


def drive(args: argparse.Namespace, load_watch: Any) -> int:
    import multiprocessing as mp

    import torch

    torch.set_num_threads(1)
    _quiet()
    from sim_bridge.tabletop.layout import SUBSTEPS
    from sim_bridge.tabletop.refine_env import RefineEnv
    from skillgraph.rl.replay import ReplayBuffer
    from skillgraph.sacngmm.agent import IMAGE_SHAPE, ImageReplay, SACNGMMAgent, SACNGMMConfig
    from skillgraph_cli.evaluate import load_skills

    env = RefineEnv(load_skills(args.skills_dir))
    cfg = SACNGMMConfig()
    cond_dim = env.observation_space["skill_params" if cfg.conditioning == "params" else "skill"].shape[0]
    act_dim = env.action_space.shape[0]
    agent = SACNGMMAgent(cfg, cond_dim, act_dim)
    sac = agent.sac
    obs_dim = sac.cfg.obs_dim
    B = cfg.batch_size
    dims = {"obs_dim": obs_dim, "act_dim": act_dim, "hidden": list(cfg.hidden), "batch_size": B,
            "buffer": args.buffer, "lr": cfg.lr, "tau": cfg.tau, "gamma": cfg.gamma, "alpha": cfg.alpha,
            "ee_pose": 7, "latent_dim": cfg.latent_dim, "cond_dim": cond_dim, "conditioning": cfg.conditioning,
            "ae_channels": list(cfg.ae_channels), "macro_step": env.macro_step}
    print(f"dims: obs {obs_dim} = 7 + latent {cfg.latent_dim} + cond {cond_dim}, act {act_dim}, "
          f"hidden {list(cfg.hidden)}, batch {B}", flush=True)

    try:
        peer = SB3Peer(args.peer_python, dims)
    except RuntimeError as exc:
        print(f"bench/sac.py: stable-baselines3 peer unavailable: {exc}", file=sys.stderr)
        return 2

    rng = np.random.default_rng(0)
    # Our flat replay (the SAC input, latents already in it) filled with random transitions.
    rb = ReplayBuffer(args.buffer, obs_dim, act_dim)
    rb.obs[:] = rng.standard_normal(rb.obs.shape).astype(np.float32)
    rb.next_obs[:] = rng.standard_normal(rb.next_obs.shape).astype(np.float32)
    rb.actions[:] = rng.uniform(-1, 1, rb.actions.shape).astype(np.float32)
    rb.rewards[:] = (rng.random(args.buffer) < 0.05) * 10.0
    rb.terminated[:] = rb.rewards > 0
    rb.pos, rb.size = 0, args.buffer
    # The agent's image replay (raw uint8 images; latents recomputed at update time).
    ir = _random_image_replay(ImageReplay(args.image_buffer, agent.low_dim, act_dim), rng)
    f = ir.flat
    imgs = ir.images[:B]
    obs0, _ = env.reset(seed=0)
    # The shipped agent's recipe (README): small nets, frozen pretrained encoder, latents cached
    # in the replay. Steady state: the cache holds every transition but the one just added.
    recipe = SACNGMMAgent(SACNGMMConfig(hidden=(256, 256), latent_dim=32, ae_channels=(16, 32, 32, 64),
                                        ae_updates_every=0, lr=3e-4, lr_actor=3e-5, action_l2=5.0,
                                        residual_init=True), cond_dim, act_dim)
    rr = _random_image_replay(ImageReplay(args.image_buffer, recipe.low_dim, act_dim), rng)
    rr.cached_latents(np.arange(len(rr)), recipe.ae)
    new = (rr.flat.obs[0], rr.images[0], rr.flat.actions[0], 0.0, rr.flat.next_obs[0], rr.next_images[0], False, False)

    def recipe_update() -> None:
        rr.add(*new)  # one new transition per update, as in training: its latents are encoded once
        recipe.update(rr)

    def sac_update() -> None:
        sac.update(rb.sample(B, rng))

    def features() -> None:
        agent.features(f.obs[:B], imgs)
        agent.features(f.next_obs[:B], ir.next_images[:B])

    for _ in range(5):  # warm-up
        sac_update()
        agent.update(ir)
        agent.act(obs0)
        recipe_update()
        recipe.act(obs0)

    ctx = mp.get_context("spawn")
    workers = []
    for i in range(2):
        a, b = ctx.Pipe()
        proc = ctx.Process(target=_env_worker, args=(b, str(args.skills_dir), 100 + i), daemon=True)
        proc.start()
        workers.append((proc, a))
    for _, conn in workers:
        if conn.recv() != "ready":
            raise RuntimeError("env worker failed to start")

    S = args.seconds
    load_start = os.getloadavg()  # other jobs on a shared machine show up here
    rounds = []
    for r in range(args.rounds):
        sides = {}
        for side in benchlib.in_turn(r, ("ours", "sb3")):  # who goes first alternates: drift hits both alike
            sides[side] = benchlib.rate(sac_update, S) if side == "ours" else peer.run(S)["updates_per_s"]
        ours, sb3 = sides["ours"], sides["sb3"]
        agent_rate = benchlib.rate(lambda: agent.update(ir), S)
        ae_rate = benchlib.rate(lambda: agent.ae.train_step(imgs), S / 2)
        feat_rate = benchlib.rate(features, S / 2)
        act_rate = benchlib.rate(lambda: agent.act(obs0), S / 3)
        recipe_rate = benchlib.rate(recipe_update, S / 2)
        recipe_act_rate = benchlib.rate(lambda: recipe.act(obs0), S / 3)
        physics_rate = benchlib.rate(env.world._p.stepSimulation, S / 2)
        one = _collect(env, S, seed=r)
        for _, conn in workers:
            conn.send(S)
        two = [conn.recv() for _, conn in workers]
        rec = {
            "ours_sac_updates_per_s": ours, "sb3_sac_updates_per_s": sb3, "ratio_ours_vs_sb3": ours / sb3,
            "agent_update_ms": 1e3 / agent_rate, "ae_train_step_ms": 1e3 / ae_rate,
            "batch_latents_ms": 1e3 / feat_rate, "act_ms": 1e3 / act_rate, "sac_update_ms": 1e3 / ours,
            "recipe_update_ms": 1e3 / recipe_rate, "recipe_act_ms": 1e3 / recipe_act_rate,
            "physics_substeps_per_s": physics_rate,
            "decisions_per_s_1proc": one["decisions_per_s"], "control_steps_per_s_1proc": one["control_steps_per_s"],
            "decisions_per_s_2proc": sum(w["decisions_per_s"] for w in two),
            "control_steps_per_s_2proc": sum(w["control_steps_per_s"] for w in two),
            "workers_2proc": two,
        }
        rounds.append(rec)
        print(f"round {r + 1}/{args.rounds}: SAC ours {ours:.1f}/s, SB3 {sb3:.1f}/s ({ours / sb3:.2f}x) | "
              f"agent update {rec['agent_update_ms']:.1f} ms (AE {rec['ae_train_step_ms']:.1f}, latents "
              f"{rec['batch_latents_ms']:.1f}), act {rec['act_ms']:.1f} ms | recipe update "
              f"{rec['recipe_update_ms']:.2f} ms, act {rec['recipe_act_ms']:.2f} ms | decisions/s 1 proc "
              f"{rec['decisions_per_s_1proc']:.1f}, 2 proc {rec['decisions_per_s_2proc']:.1f}", flush=True)
    for _, conn in workers:
        conn.send(None)
    for proc, _ in workers:
        proc.join(timeout=30)
    peer.close()
    env.close()

    keys = [k for k in rounds[0] if k != "workers_2proc"]
    med = benchlib.medians(rounds, keys)
    N = args.interactions // env.macro_step  # decisions: one holds for macro_step interactions
    t_collect2 = 1.0 / med["decisions_per_s_2proc"]
    t_collect1 = 1.0 / med["decisions_per_s_1proc"]
    t_act = med["act_ms"] / 1e3
    t_upd = med["agent_update_ms"] / 1e3
    t_sac = med["sac_update_ms"] / 1e3
    serial_h = N * (t_collect2 + t_act + t_upd) / 3600
    overlap_h = N * max(t_collect1 + t_act, t_upd) / 3600
    bound_h = N * (t_collect1 + t_act + t_upd) / 2 / 3600
    recipe_bound_h = N * (t_collect1 + (med["recipe_act_ms"] + med["recipe_update_ms"]) / 1e3) / 2 / 3600
    substeps = env.macro_step * SUBSTEPS
    physics_floor_h = N * substeps / med["physics_substeps_per_s"] / 2 / 3600
    parts = {"collection (2 procs)": N * t_collect2 / 3600, "policy act": N * t_act / 3600,
             "SAC update": N * t_sac / 3600, "AE step + batch latents": N * (t_upd - t_sac) / 3600}
    projection = {
        "interactions": args.interactions,
        "decisions": N,
        "interactions_per_decision": env.macro_step,
        "serial_formula": "N * (1/decisions_per_s_2proc + act_s + agent_update_s)",
        "serial_hours": serial_h,
        "overlap_formula": "N * max(1/decisions_per_s_1proc + act_s, agent_update_s)  (collector core + learner core)",
        "overlap_hours": overlap_h,
        "serial_breakdown_hours": parts,
        "dominant": max(parts, key=parts.get),
        "sac_only_hours_no_image_part": N * (t_collect2 + t_act + t_sac) / 3600,
        "two_core_bound_formula": "N * (1/decisions_per_s_1proc + act_s + agent_update_s) / 2",
        "two_core_bound_hours": bound_h,
        "recipe_two_core_bound_hours": recipe_bound_h,
        "collection_floor_hours": N * t_collect2 / 3600,
        "physics_floor_formula": f"N * {substeps} substeps / physics_substeps_per_s / 2 cores",
        "physics_floor_hours": physics_floor_h,
        "paper_hours_rtx2080ti": 8.5,
        "ssp_minutes_recipe_bound": recipe_bound_h * 60,
        "physics_floor_minutes": physics_floor_h * 60,
        "ssp_over_physics_floor": recipe_bound_h / physics_floor_h,
    }
    goals = {"ours_updates_at_least_sb3": med["ratio_ours_vs_sb3"] >= 1.0,
             "ssp_500k_interactions_within_5min_recipe_bound": recipe_bound_h * 60 <= 5.0,
             "500k_interactions_within_1h_serial": serial_h <= 1.0,
             "500k_interactions_within_1h_overlap": overlap_h <= 1.0,
             "500k_interactions_within_1h_recipe_bound": recipe_bound_h <= 1.0}
    result = benchlib.header(__file__, torch_threads=torch.get_num_threads(),
                             loadavg_1_5_15_start=list(load_start), loadavg_1_5_15_end=list(os.getloadavg())) | {
        "peer": peer.hello["versions"] | {"params": peer.hello["params"]},
        "ours_params": {"actor": sum(x.numel() for x in sac.actor.parameters()),
                        "critic": sum(x.numel() for x in sac.critic.parameters()),
                        "autoencoder": sum(x.numel() for x in agent.ae.parameters())},
        "params": {"rounds": args.rounds, "seconds": S, "buffer": args.buffer, "image_buffer": args.image_buffer,
                   "image_shape": list(IMAGE_SHAPE), "ae_updates_every": cfg.ae_updates_every,
                   "updates_per_step": cfg.updates_per_step} | dims,
        "median": med,
        "projection": projection,
        "goals_met": goals,
        "rounds": rounds,
    }
    benchlib.save(result, args.out, load_watch)
    print(json.dumps({"median": med, "projection": projection, "goals_met": result["goals_met"]}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
