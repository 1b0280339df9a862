"""Check a trained SAC-Q critic against recorded episodes (``skillgraph.sacq.critic_check``).

    python -m skillgraph_cli.sacq_critic recordings/train/assembly2/sac-q-s0/agent \\
        --bags recordings/demos_assembly/expert_eps0.1_forward_seed400000/bag

On the first ``--first-steps`` steps of the first ``--episodes`` complete episodes of the bags
(in their merge order), per intention: the critic's value of the recorded action, the
recording's own discounted return (a lower bound of its behaviour's value), and how often the
critic's argmax and the head's most likely action are the recorded one (chance: 1/8). Prints
a table; ``--out FILE`` writes it as JSON with the agent, the bags and the versions.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from skillgraph.errors import SkillgraphError
from skillgraph.seeding import versions


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m skillgraph_cli.sacq_critic", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("agent", type=Path, help="a SAC-Q agent folder (a training run's agent/)")
    ap.add_argument("--bags", type=Path, nargs="+", required=True,
                    help="bags (or folders of bags) of the agent's scene")
    ap.add_argument("--episodes", type=int, default=20, help="episodes to read (default 20)")
    ap.add_argument("--first-steps", type=int, default=40, help="steps from each episode's start (default 40)")
    ap.add_argument("--out", type=Path, default=None, help="write the result as JSON here")
    args = ap.parse_args(argv)
    try:
        from skillgraph.sacngmm.rollout_bag import find_bags
        from skillgraph.sacq.agent import SACQAgent
        from skillgraph.sacq.bag import read_many
        from skillgraph.sacq.critic_check import critic_check

        if args.episodes < 1 or args.first_steps < 1:
            raise SkillgraphError("--episodes and --first-steps must be >= 1")
        if not (args.agent / "config.json").is_file():
            raise SkillgraphError(f"{args.agent} is not a SAC-Q agent folder (no config.json)")
        agent = SACQAgent.load(args.agent)
        if agent.acting_only:
            raise SkillgraphError(f"{args.agent} was saved for acting only: it has no critic to check")
        bags = find_bags(args.bags)
        trajectories, _ = read_many(bags, tuple(agent.cfg.intentions))
        res = critic_check(agent, trajectories, args.episodes, args.first_steps)
    except (SkillgraphError, ValueError) as exc:
        print(f"sacq_critic: error: {exc}", file=sys.stderr)
        return 2
    print(f"{args.agent}: {res['steps']} steps of {res['episodes']} episodes, gamma {res['gamma']}, "
          f"chance {res['chance']}")
    print(f"{'intention':<18} {'Q(s,a_rec)':>10} {'rec. return':>11} {'Q agrees':>9} {'pi agrees':>9}")
    for name, v in res["intentions"].items():
        print(f"{name:<18} {v['q_taken']:>10.2f} {v['behaviour_return']:>11.2f} {v['q_agrees']:>9.2f} "
              f"{v['pi_agrees']:>9.2f}")
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        doc = {"agent": str(args.agent), "bags": [str(b) for b in bags], **res, "versions": versions()}
        args.out.write_text(json.dumps(doc, indent=1) + "\n")
        print(f"written to {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
