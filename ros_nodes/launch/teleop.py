"""``skillgraph teleop``: record demonstrations of a skill by driving the arm with geometry_msgs/Twist.

    skillgraph teleop --skill D --trusted-publisher /joy_teleop --episodes 5 --record
    skillgraph-fit --demos recordings/runs/<time>_teleop_D_seed0/bag --skill D --out my_skills/D.json

The sim runs in free mode, real time, with the skill server's sequencer (which judges each
episode and resets the world between them) and the teleop node in place of the skill executor
(``ros_nodes.teleop_node``): publish ``geometry_msgs/Twist`` on ``/teleop/cmd_vel`` -- Foxglove's
teleop panel, a joystick driver (``teleop_twist_joy``), a space mouse -- from the node you name
with ``--trusted-publisher``; commands from any other node are refused and counted. Linear
velocity is the end effector's in the robot base frame (m/s), angular likewise (rad/s); an
episode ends when the skill's success test passes (or after its step budget), and the world is
reset to the next seed. With ``--record`` the bag marks each demonstration on ``/skill/active``,
which ``skillgraph-fit --skill`` splits into one demonstration each.

Exit codes as ``skillgraph run``: 0 every episode ended and the run is trusted; 1 a node died
or no result came; 2 a bad command line; 3 a result that cannot be trusted; 130 interrupted.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from policies import SKILLS_DIR
from ros_nodes.launch.launcher import (
    RunResult,
    RunSpec,
    _domain_id_arg,
    _new_run_dir,
    _str_list,
)
from ros_nodes.launch.serve import run_serving
from ros_nodes.teleop_node import TWIST_TOPIC
from skillgraph.skill_ids import canonical_skill_id

__all__ = ["add_teleop_parser", "teleop", "teleop_main"]

TELEOP_POLICY = "teleop"  # what the sequencer serves: the person's
TELEOP_STEPS = 900  # an episode's budget: 30 s at 30 Hz (a person is slower than the skills' 160 steps)


def teleop(skill: str, trusted_publisher: str, episodes: int = 5, seed: int = 0, record: bool = False,
           domain_id: int | None = None, out: Path | str = Path("recordings/runs"), twist_topic: str = TWIST_TOPIC,
           max_linear_m_s: float | None = None, max_steps: int = TELEOP_STEPS, connect_timeout_s: float = 60.0,
           timeout_s: float = 3600.0,
           log=print) -> RunResult:
    """Run a teleop session (module docstring); what happened (``result``: the episodes)."""
    skill = canonical_skill_id(skill)
    spec = RunSpec(task=skill, seed=seed, policy="n-gmm", mode="free", skills_dir=SKILLS_DIR, record=record,
                   out=out, domain_id=domain_id, entry="never", connect_timeout_s=connect_timeout_s,
                   timeout_s=timeout_s)
    run_dir = _new_run_dir(out, f"teleop_{spec.run_name}")
    nodes = spec.nodes(run_dir)
    del nodes["skill_executor"]
    readers = ["teleop"] + ["recorder"] * record  # the pose's (entry never: the sequencer reads no pose)
    nodes["sim_bridge"].update(wait_for_nodes=_str_list(readers), wait_for_subscribers=len(readers))
    nodes["sequencer"].update(serve=True, policy=TELEOP_POLICY, max_steps=max_steps)
    nodes["teleop"] = {"skill": skill, "trusted_publisher": trusted_publisher, "twist_topic": twist_topic,
                       "episodes": episodes, "seed": spec.seed, "result_path": str(run_dir / "result.json"),
                       **({"max_linear_m_s": max_linear_m_s} if max_linear_m_s is not None else {})}
    res = RunResult(f"teleop {skill}", spec.seed, run_dir, bag=run_dir / "bag" if record else None)
    return run_serving(nodes, spec.domain_id, res, "teleop",
                       lambda domain: f"teleop of {skill}: publish geometry_msgs/Twist on {twist_topic} from "
                                      f"node {trusted_publisher} in ROS domain {domain} ({episodes} episode(s); "
                                      "Ctrl-C stops)",
                       connect_timeout_s, timeout_s, log)


def add_teleop_parser(sub: argparse._SubParsersAction) -> None:
    t = sub.add_parser("teleop", help="record demonstrations by driving the arm with geometry_msgs/Twist",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    t.add_argument("--skill", required=True, help="the skill to demonstrate (A, A', B, B', C, C', D)")
    t.add_argument("--trusted-publisher", required=True, metavar="NODE",
                   help="the node (/namespace/name) whose Twist commands drive the arm; others are refused")
    t.add_argument("--episodes", type=int, default=5, help="demonstrations to record (default 5)")
    t.add_argument("--seed", type=int, default=0, help="world seed of the first episode; then seed+1, ... (default 0)")
    t.add_argument("--record", action="store_true", help="record every topic to a bag (what skillgraph-fit reads)")
    t.add_argument("--twist-topic", default=TWIST_TOPIC, help=f"velocity command topic (default {TWIST_TOPIC})")
    t.add_argument("--max-speed", type=float, default=None, metavar="M_S",
                   help="end-effector speed limit in m/s (default 0.5)")
    t.add_argument("--max-steps", type=int, default=TELEOP_STEPS,
                   help=f"control steps an episode may take before it counts as failed (default {TELEOP_STEPS}: 30 s)")
    t.add_argument("--out", type=Path, default=Path("recordings/runs"), help="the run folder goes here")
    t.add_argument("--domain-id", type=_domain_id_arg, default=None,
                   help="ROS_DOMAIN_ID (default: a free one in 1-100, printed: publish your Twist there)")
    t.add_argument("--timeout", type=float, default=3600.0, help="wall seconds before the session is abandoned")


def teleop_main(args: argparse.Namespace) -> RunResult:
    return teleop(args.skill, args.trusted_publisher, args.episodes, args.seed, args.record, args.domain_id,
                  args.out, args.twist_topic, args.max_speed, args.max_steps, timeout_s=args.timeout)
