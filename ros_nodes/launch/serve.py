"""``skillgraph serve``: the tabletop graph as a long-running skill server.

    skillgraph serve                          # the shipped policy; prints the ROS domain it serves on
    skillgraph serve --policy n-gmm --domain-id 7 --record

The graph (sim bridge, skill executor, sequencer, the refiner with a ``sac-n-gmm`` policy,
optionally the recorder) comes up once and stays up. Tasks arrive as goals of the
sequencer's ``execute_task`` action (skillgraph_interfaces/ExecuteTask; feedback every step,
cancel holds the pose, a new goal preempts: ``ros_nodes.runtime.task_server``); a goal's
seed resets the simulated world first (the sim bridge's ``reset_world``). The sim runs in
free mode, real time, as a robot would: between goals the arm holds where it is. From Python:
``ros_nodes.commander.SkillCommander(domain_id=...).run_task("ABCD", seed=3)``. Ctrl-C (or
SIGTERM) stops the graph; with ``--record`` the bag is complete.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

from policies import SKILLS_DIR
from ros_nodes.launch.launcher import (
    DEFAULT_AGENT,
    RunResult,
    RunSpec,
    _domain_id_arg,
    _new_run_dir,
    _run_domain,
    _run_graph,
    _str_list,
)
from skillgraph.errors import SkillgraphError
from skillgraph.skills.entry import ENTRY_MODES
from skillgraph.wire import topics as tn

__all__ = ["ServerProcess", "add_serve_parser", "run_serving", "serve"]


def serve(policy: str = "n-gmm", seed: int = 0, record: bool = False, domain_id: int | None = None,
          skills_dir: str | Path = SKILLS_DIR, out: Path | str = Path("recordings/runs"), entry: str = "auto",
          refiner: str = "none", connect_timeout_s: float = 60.0, timeout_s: float = math.inf,
          trusted_clients: tuple[str, ...] = (), log=print) -> RunResult:
    """Bring the server's graph up and keep it up until interrupted (or ``timeout_s``); what happened."""
    spec = RunSpec(task="ABCD", seed=seed, policy=policy, refiner=refiner, mode="free", skills_dir=skills_dir,
                   record=record, out=out, domain_id=domain_id, entry=entry, connect_timeout_s=connect_timeout_s,
                   timeout_s=timeout_s)
    run_dir = _new_run_dir(out, f"serve_seed{spec.seed}")
    nodes = spec.nodes(run_dir)
    nodes["sim_bridge"]["task"] = ""  # a random scene of the seed until a goal resets it
    nodes["sequencer"].update(serve=True, policy=policy)
    if trusted_clients:  # an empty list on the command line has no type for ROS
        nodes["sequencer"]["trusted_clients"] = _str_list(list(trusted_clients))
    res = RunResult("serve", spec.seed, run_dir, bag=run_dir / "bag" if record else None)
    return run_serving(nodes, spec.domain_id, res, "sequencer",
                       lambda domain: f"the skill server: execute_task goals on ROS domain {domain} (python: "
                                      f"SkillCommander(domain_id={domain}).run_task('ABCD', seed=3)); Ctrl-C stops it",
                       connect_timeout_s, timeout_s, log)


def run_serving(nodes: dict[str, dict], domain_id: int | None, res: RunResult, ender: str,
                what: Callable[[int], str], connect_timeout_s: float, timeout_s: float, log=print) -> RunResult:
    """Run a graph that serves goals (``serve``, ``teleop``) in its domain until ``ender`` exits or
    it is interrupted; ``what(domain)`` is the line that says how to reach it."""
    with _run_domain(domain_id, res.run_dir) as domain:
        # Between goals nothing is on the progress topic: the sim's first pose says the graph is up.
        return _run_graph(nodes, res.run_dir, domain, res, ender, what(domain), connect_timeout_s, timeout_s, log,
                          started_by=tn.EE_POSE, serving=True)


def add_serve_parser(sub: argparse._SubParsersAction) -> None:
    s = sub.add_parser("serve", help="keep the graph up and take tasks as execute_task action goals",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    s.add_argument("--policy", default=None, choices=("n-gmm", "sac-n-gmm"),
                   help=f"n-gmm (raw skills) or sac-n-gmm (the shipped refiner; the default when {DEFAULT_AGENT} "
                        "exists); goals may name it or leave policy empty")
    s.add_argument("--seed", type=int, default=0, help="seed of the world before the first goal (default 0)")
    s.add_argument("--record", action="store_true", help="record every topic to a bag while it serves")
    s.add_argument("--entry", default="auto", choices=ENTRY_MODES, help="entry moves, as skillgraph run")
    s.add_argument("--skills-dir", default=str(SKILLS_DIR), help="skill files (default: the shipped ones)")
    s.add_argument("--out", type=Path, default=Path("recordings/runs"), help="the run folder goes here")
    s.add_argument("--domain-id", type=_domain_id_arg, default=None,
                   help="ROS_DOMAIN_ID to serve on (default: a free one in 1-100, printed)")
    s.add_argument("--trusted-client", nargs="+", default=(), metavar="NODE",
                   help="take goals and cancels only while no other goal client than these nodes (/ns/name) is on "
                        "the graph, e.g. /skill_commander (default: any client)")
    s.add_argument("--timeout", type=float, default=math.inf, help="stop after this many wall seconds (default: "
                                                                   "never)")


def serve_main(args: argparse.Namespace) -> RunResult:
    policy = args.policy or ("sac-n-gmm" if (DEFAULT_AGENT / "agent.json").is_file() else "n-gmm")
    return serve(policy, args.seed, args.record, args.domain_id, args.skills_dir, args.out, args.entry,
                 timeout_s=args.timeout, trusted_clients=tuple(args.trusted_client))


class ServerProcess:
    """``skillgraph serve ARGS`` as a process of its own session, with the lines it printed and the
    ROS domain it serves on (:meth:`domain`); :meth:`stop` is SIGTERM, then SIGKILL to its group."""

    def __init__(self, *args: str) -> None:
        env = {**os.environ, "PYTHONUNBUFFERED": "1"}
        env.pop("ROS_DOMAIN_ID", None)  # the server reserves a free domain and prints it
        exe = Path(sys.executable).parent / "skillgraph"
        self.proc = subprocess.Popen([str(exe), "serve", *args], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                     stdin=subprocess.DEVNULL, text=True, env=env, start_new_session=True)
        self.lines: list[str] = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.append(line.rstrip("\n"))

    def domain(self, timeout_s: float = 90.0) -> int:
        """The domain of "graph connected: ..." once printed; SkillgraphError if it never comes."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for line in list(self.lines):
                if m := re.search(r"graph connected: .* ROS domain (\d+)", line):
                    return int(m.group(1))
            if self.proc.poll() is not None:
                break
            time.sleep(0.1)
        raise SkillgraphError("the skill server did not come up:\n" + "\n".join(self.lines[-20:]))

    def stop(self, timeout_s: float = 30.0) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
        try:
            return self.proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            os.killpg(self.proc.pid, signal.SIGKILL)
            return self.proc.wait(timeout=10)
