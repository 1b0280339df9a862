"""SAC-Q gradient updates/s against a plain one-step discrete SAC update on the same nets.

    .venv/bin/python bench/sacq_updates.py --rounds 5 --seconds 2
    .venv/bin/python bench/sacq_updates.py --rounds 5 --seconds 2 --heads 19 --out bench/sacq_updates_19heads.json

Both sides use one ``SACQAgent``'s networks and optimisers (torso + one head per intention:
the stacking scene's 5, or with ``--heads 19`` the gear assembly's; twin critics, 8 actions)
and update every intention:

* SAC-Q: ``SACQAgent.update`` on ``--batch`` windows of ``--n-steps`` from a
  ``TrajectoryReplay`` (sampling included): Retrace targets over each window. Timed twice:
  the update as published and with ``fast_update`` (``--fast-update`` of the trainer).
* one-step SAC: the same batch*n_steps transitions, sampled uniformly, with the target
  r + gamma (1 - done) E_pi Q_target(s', .) (no traces) and the same critic and actor
  losses (``one_step_update`` below); sampling included.

Replay content: random trajectories of 120 steps with the stacking env's observation
size (``--obs-dim``, default 29), random behaviour probabilities and sparse rewards: the
update's cost does not depend on the values. ``--rounds`` rounds take the three in turn (the order
reversed every other round), each timed for ``--seconds``; medians are reported, with the ratios
SAC-Q / one-step. One torch thread (``torch.set_num_threads(1)``): small nets on a shared
2-core machine. Also timed: ``act`` (one observation, the rollout path) and
``TrajectoryReplay.sample``. Results go to ``bench/sacq_updates.json``.
"""

from __future__ import annotations

import json
import os
import statistics
import sys

import benchlib  # bench/benchlib.py, first: it puts this checkout on sys.path
import numpy as np
import torch
from torch.nn import functional as F

from sim_bridge.assembly.env import STATE_SIZE as ASSEMBLY_STATE_SIZE
from sim_bridge.assembly.rewards import INTENTIONS as ASSEMBLY_INTENTIONS
from skillgraph.sacq.agent import SACQAgent, SACQConfig
from skillgraph.sacq.trajectory_replay import TrajectoryReplay, WindowBatch
from skillgraph.wire.intentions import INTENTIONS, N_ACTIONS


def one_step_update(agent: SACQAgent, batch: WindowBatch) -> float:
    """Plain discrete SAC on the batch's steps as independent transitions (all intentions)."""
    cfg = agent.cfg
    obs = torch.as_tensor(batch.obs).reshape(-1, cfg.obs_dim)
    nxt = torch.as_tensor(batch.next_obs).reshape(-1, cfg.obs_dim)
    k = len(cfg.intentions)
    actions = torch.as_tensor(batch.actions).reshape(-1, 1, 1).expand(-1, k, 1)
    rew = torch.as_tensor(batch.rewards).reshape(-1, k)
    not_done = 1.0 - torch.as_tensor(batch.terminated).reshape(-1, 1).float()
    logits = agent.actor(obs)
    logp = F.log_softmax(logits, -1)
    pi = logp.exp()
    with torch.no_grad():
        pi_next = F.softmax(agent.actor(nxt), -1)
        v_next = (pi_next * agent.critic_target.min_q(nxt)).sum(-1)
        target = rew + cfg.gamma * not_done * v_next
    qs = agent.critic(obs)
    critic_loss = sum(0.5 * ((q.gather(-1, actions).squeeze(-1) - target) ** 2).mean(0).sum() for q in qs)
    agent.opt_critic.zero_grad()
    critic_loss.backward()
    torch.nn.utils.clip_grad_norm_(agent.critic.parameters(), cfg.grad_clip)
    agent.opt_critic.step()
    with torch.no_grad():
        q_pi = torch.minimum(qs[0], qs[1]) if len(qs) == 2 else qs[0]
    actor_loss = (pi * (cfg.alpha * logp - q_pi)).sum(-1).mean(0).sum()
    agent.opt_actor.zero_grad()
    actor_loss.backward()
    torch.nn.utils.clip_grad_norm_(agent.actor.parameters(), cfg.grad_clip)
    agent.opt_actor.step()
    with torch.no_grad():
        for p, pt in zip(agent.critic.parameters(), agent.critic_target.parameters(), strict=True):
            pt.lerp_(p, cfg.tau)
    return float(critic_loss.detach())


def fill(replay: TrajectoryReplay, episodes: int, rng: np.random.Generator, k: int = len(INTENTIONS)) -> None:
    d, t = replay.obs_dim, 120
    for _ in range(episodes):
        states = rng.normal(size=(t + 1, d)).astype(np.float32)
        replay.add_trajectory(states[:-1], rng.integers(0, N_ACTIONS, t),
                              rng.uniform(0.05, 1, t), (rng.random((t, k)) < 0.05).astype(np.float32),
                              rng.integers(0, k, t), np.zeros(t, bool),
                              np.r_[np.zeros(t - 1, bool), True], states[1:])


def rate(fn, seconds: float) -> float:
    """Calls/s of ``fn`` over ``seconds``, after 3 warm-up calls (allocator, first-call paths)."""
    return benchlib.rate(fn, seconds, warmup=3)


def main(argv: list[str] | None = None) -> int:
    p = benchlib.parser(__doc__, __file__)
    p.add_argument("--rounds", type=int, default=5)
    p.add_argument("--seconds", type=float, default=2.0, help="timed seconds per side per round")
    p.add_argument("--heads", type=int, default=len(INTENTIONS), choices=(len(INTENTIONS), len(ASSEMBLY_INTENTIONS)),
                   help=f"intentions: the stacking scene's {len(INTENTIONS)} (default) or the gear assembly's "
                        f"{len(ASSEMBLY_INTENTIONS)}")
    p.add_argument("--obs-dim", type=int, default=None,
                   help="observation size (default: the scene's state, 29 for stacking, 91 for the assembly)")
    p.add_argument("--batch", type=int, default=32, help="windows per SAC-Q update")
    p.add_argument("--n-steps", type=int, default=8, help="steps per window")
    p.add_argument("--hidden", type=int, nargs="+", default=None, help="torso sizes (default: SACQConfig's)")
    p.add_argument("--head-hidden", type=int, default=None, help="head hidden units (default: SACQConfig's)")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    load_watch = benchlib.start()  # the machine's load before, during and after (bench/machine_load.py)
    torch.set_num_threads(1)
    intentions = INTENTIONS if args.heads == len(INTENTIONS) else ASSEMBLY_INTENTIONS
    obs_dim = args.obs_dim or (29 if intentions == INTENTIONS else ASSEMBLY_STATE_SIZE)
    kw = {"obs_dim": obs_dim, "batch": args.batch, "n_steps": args.n_steps, "seed": args.seed,
          "intentions": intentions, "main_intention": intentions[-1]}
    if args.hidden:
        kw["hidden"] = tuple(args.hidden)
    if args.head_hidden is not None:
        kw["head_hidden"] = args.head_hidden
    cfg = SACQConfig(**kw)
    rng = np.random.default_rng(args.seed)
    replay = TrajectoryReplay(100 * 120, cfg.obs_dim, len(intentions), N_ACTIONS)
    fill(replay, 100, rng, len(intentions))
    sacq, plain = SACQAgent(cfg), SACQAgent(cfg)
    fast = SACQAgent(SACQConfig(**kw, fast_update=True))

    def sacq_step() -> None:
        sacq.update(replay.sample(cfg.batch, cfg.n_steps, rng))

    def fast_step() -> None:
        fast.update(replay.sample(cfg.batch, cfg.n_steps, rng))

    def plain_step() -> None:  # batch * n_steps independent transitions: windows of length 1
        one_step_update(plain, replay.sample(cfg.batch * cfg.n_steps, 1, rng))

    sacq_rates, fast_rates, plain_rates = [], [], []
    for r in range(args.rounds):
        for fn, store in benchlib.in_turn(r, [(sacq_step, sacq_rates), (fast_step, fast_rates),
                                              (plain_step, plain_rates)]):
            store.append(rate(fn, args.seconds))
        print(f"round {r + 1}: SAC-Q {sacq_rates[-1]:.1f} upd/s, fast {fast_rates[-1]:.1f}, one-step SAC "
              f"{plain_rates[-1]:.1f} upd/s", file=sys.stderr)
    obs = rng.normal(size=cfg.obs_dim).astype(np.float32)
    act_rate = rate(lambda: sacq.act(obs, 3, rng), args.seconds)
    sample_rate = rate(lambda: replay.sample(cfg.batch, cfg.n_steps, rng), args.seconds)
    med_q, med_f, med_p = (statistics.median(x) for x in (sacq_rates, fast_rates, plain_rates))
    result = benchlib.header(__file__, torch_threads=torch.get_num_threads(),
                             load_average_1min=os.getloadavg()[0] if hasattr(os, "getloadavg") else None) | {
        "params": {"rounds": args.rounds, "seconds": args.seconds, "seed": args.seed, "obs_dim": cfg.obs_dim,
                   "n_actions": cfg.n_actions, "intentions": len(cfg.intentions), "batch_windows": cfg.batch,
                   "n_steps": cfg.n_steps, "transitions_per_update": cfg.batch * cfg.n_steps,
                   "hidden": list(cfg.hidden), "head_hidden": cfg.head_hidden, "twin": cfg.twin},
        "sacq_updates_per_s": {"median": med_q, "rounds": sacq_rates},
        "sacq_fast_updates_per_s": {"median": med_f, "rounds": fast_rates},
        "one_step_sac_updates_per_s": {"median": med_p, "rounds": plain_rates},
        "ratio_sacq_over_one_step": med_q / med_p,
        "ratio_fast_over_one_step": med_f / med_p,
        # per round, the sides timed within the same round: less exposed to the load drifting
        "ratio_fast_over_one_step_per_round": [f / p for f, p in zip(fast_rates, plain_rates, strict=True)],
        "act_per_s": act_rate,
        "replay_samples_per_s": sample_rate,
        "note": "sampling included on both sides; SAC-Q's networks see the N+1 states of each window in one pass "
                "(B*(N+1) rows for the actor and the target critic) and add the Retrace recursion over n_steps; "
                "one-step SAC passes s and s' separately (2*B*N rows)",
    }
    benchlib.save(result, args.out, load_watch)
    print(json.dumps({k: result[k] for k in ("ratio_sacq_over_one_step", "ratio_fast_over_one_step", "act_per_s")} |
                     {"sacq_median": med_q, "fast_median": med_f, "one_step_median": med_p}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
