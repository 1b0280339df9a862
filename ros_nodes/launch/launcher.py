"""``skillgraph run``: start the node graph as separate processes, run a task, stop cleanly.

    skillgraph run --task ABCD                  # sim_bridge + skill_executor + sequencer, lockstep
    skillgraph run --task ABCD --record         # + the recorder: one bag of the whole run
    skillgraph run --task ABCD --wait-for-recorder   # your own skillgraph-record (it prints how)
    skillgraph run --task "CA'" --seed 7 --refiner zero
    skillgraph run --scene stack --policy sac-q --episodes 10 --record   # box stacking, trained SAC-Q
    skillgraph run --scene stack --policy expert --episodes 100 --record   # epsilon-soft expert demonstrations
    skillgraph run --scene assembly --policy expert --episodes 100 --record   # gear-assembly demonstrations

The nodes run in one isolated ROS domain (a free ROS_DOMAIN_ID reserved for the run with
``ros_nodes.runtime.domains``, so runs and tests never share one, unless --domain-id;
discovery limited to this machine). The launcher waits until every node is on the
graph, lets the sequencer run the task, and stops everything (SIGINT, then SIGKILL
after a grace period) when the sequencer finishes, on Ctrl-C, or when any node dies —
then it says which one, with the end of its log. The graph's nodes (the Foxglove view aside)
are managed (lifecycle) nodes: started with ``autostart:=false``, then configured in order and
activated in order by ``ros_nodes.launch.lifecycle_manager``, as Nav2's lifecycle manager does;
one that fails to configure (a bad parameter, a missing skill file) stops the run with its name
and reason (exit 2). Each run gets a folder ``recordings/runs/<time>_<task>/`` with the nodes'
logs, ``result.json`` and the bag.

Trust. Every node counts what it rejected (malformed, stale, duplicate, future-stamped or
foreign messages, timeouts: ``skillgraph.wire.faults``) and leaves a fault report in
``<run>/reports/``; the launcher sums them and prints them under the result. A run with a
fault counted, a node without a report, a node that did not exit 0, or a recording
without a complete bag cannot be trusted: the launcher says why and exits 3.

Exit codes: 0 a trusted result; 1 a node died or no result came; 2 a bad command line or
setting; 3 a result that cannot be trusted; 130 interrupted (Ctrl-C or SIGTERM). The nodes
run in their own process groups and get SIGTERM from the kernel if the launcher itself
dies (``PR_SET_PDEATHSIG``), so no node outlives it, whatever signal it got.

From Python (what the CLI calls)::

    from ros_nodes.launch.launcher import run_task
    result = run_task("ABCD", seed=0, record=True)
    print(result.table(), result.bag)
"""

from __future__ import annotations

import argparse
import ctypes
import json
import os
import re
import signal
import subprocess
import sys
import time
from collections.abc import Iterator, Sequence
from contextlib import ExitStack, contextmanager, suppress
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from policies import SAC_N_GMM_AGENT, SAC_Q_AGENT, SAC_Q_ASSEMBLY_AGENT, SKILLS_DIR
from ros_nodes.launch.lifecycle_manager import BringUpError, LifecycleManager, bring_up_order, unstarted
from ros_nodes.runtime.domains import domain_env, join_domain_id, reserve_domain_id, use_domain_id
from skillgraph.atomic_write import write_text_atomic
from skillgraph.errors import SkillgraphError
from skillgraph.seeding import check_seed
from skillgraph.skill_ids import KITCHEN_D4RL_TASK, parse_task
from skillgraph.skills.entry import ENTRY_MODES
from skillgraph.task_machine import format_result as format_task
from skillgraph.teleop import format_episodes as format_demonstrations
from skillgraph.wire import faults
from skillgraph.wire import topics as tn
from skillgraph.wire.sacq_episodes import format_result as format_episodes

if TYPE_CHECKING:
    from rclpy.subscription import Subscription

# Valid ROS_DOMAIN_IDs for Fast DDS on Linux (its port formula overflows above 232).
MAX_DOMAIN_ID = 232
EXIT_UNTRUSTED = 3

NODE_MODULES = {
    "sim_bridge": "ros_nodes.sim_bridge_node",
    "skill_executor": "ros_nodes.skill_executor_node",
    "skill_refiner": "ros_nodes.skill_refiner_node",
    "sequencer": "ros_nodes.sequencer_node",
    "recorder": "ros_nodes.recorder",
    "stack_bridge": "ros_nodes.stack_bridge_node",
    "assembly_bridge": "ros_nodes.assembly_bridge_node",
    "sacq_scheduler": "ros_nodes.sacq_scheduler_node",
    "sacq_actor": "ros_nodes.sacq_actor_node",
    "foxglove": "ros_nodes.foxglove_node",
    "teleop": "ros_nodes.teleop_node",
    "kitchen_bridge": "ros_nodes.kitchen_bridge_node",
    "kitchen_expert": "ros_nodes.kitchen_expert_node",
}
STOP_ORDER = ("teleop", "sequencer", "skill_refiner", "skill_executor", "kitchen_expert", "sim_bridge",
              "kitchen_bridge", "stack_bridge", "assembly_bridge",
              "sacq_scheduler", "sacq_actor", "foxglove", "recorder")  # recorder last
DEFAULT_SACQ_AGENT = SAC_Q_AGENT  # the shipped SAC-Q checkpoint (stacking)
DEFAULT_SACQ_AGENTS = {"stack": SAC_Q_AGENT, "assembly": SAC_Q_ASSEMBLY_AGENT}  # per scene
# How each scene's SAC-Q actor acts unless --sample/--greedy says: the shipped stacking agent
# was measured greedy; the assembly's greedy head loops where its policy is unsure (docs/assembly.md).
SAMPLES_BY_DEFAULT = {"stack": False, "assembly": True}
GRACE_S = 10.0
DEFAULT_AGENT = SAC_N_GMM_AGENT  # where a shipped SAC-N-GMM agent goes


def acts_greedily(scene: str, sample: bool | None) -> bool:
    """Whether the SAC-Q actor takes the most probable action: as ``--sample``/``--greedy`` say
    (``sample``), else the scene's default."""
    return not (SAMPLES_BY_DEFAULT[scene] if sample is None else sample)


class LaunchError(SkillgraphError):
    """The graph could not be started or a node died; the message names the node."""


@dataclass
class NodeProc:
    name: str
    argv: list[str]
    log_path: Path
    proc: subprocess.Popen | None = None

    def tail(self, n: int = 15) -> str:
        try:
            return "\n".join(self.log_path.read_text(errors="replace").splitlines()[-n:])
        except OSError:
            return "(no log)"


@dataclass
class RunResult:
    task: str  # the task string, or "stack" / "assembly" for a SAC-Q scene
    seed: int
    run_dir: Path
    result: dict | None = None
    bag: Path | None = None
    died: list[str] = field(default_factory=list)  # "name (exit code N)"
    interrupted: bool = False
    exit_codes: dict[str, int | None] = field(default_factory=dict)
    faults: faults.FaultSummary = field(default_factory=faults.FaultSummary)

    @property
    def ok(self) -> bool:
        return self.result is not None and not self.died and not self.interrupted and self.faults.trusted

    def table(self) -> str:
        if self.result is None:
            return f"task {self.task}: no result"
        if self.result.get("scene") in ("stack", "assembly"):
            return format_episodes(self.result)
        if self.result.get("mode") == "teleop":
            return format_demonstrations(self.result)
        return format_task(self.result)


RECORDER_OPTIONS = ("max_bag_size_mb", "max_duration_s", "include")


def _recorder_params(opts: dict) -> dict:
    unknown = sorted(set(opts) - set(RECORDER_OPTIONS))
    if unknown:
        raise LaunchError(f"unknown recorder option(s) {unknown}: {', '.join(RECORDER_OPTIONS)}")
    return {k: (_str_list(v) if isinstance(v, list) else v) for k, v in opts.items() if v not in (None, [])}


def _str_list(names: list[str]) -> str:
    """A string[] parameter value on the command line (``-p name:=['a', 'b']``)."""
    return "[" + ", ".join(f"'{n}'" for n in names) + "]"


def _args(params: dict) -> list[str]:
    out = ["--ros-args"]
    for k, v in params.items():
        if isinstance(v, bool):
            v = "true" if v else "false"
        elif v == "":
            v = "''"  # rcl refuses an empty override; YAML's empty string
        out += ["-p", f"{k}:={v}"]
    return out


class Graph:
    """The node processes of one run: start, watch, stop. Usable as a context manager."""

    def __init__(self, nodes: dict[str, dict], run_dir: Path, domain_id: int, joined: bool = False) -> None:
        self.run_dir = run_dir
        self.domain_id = domain_id
        self.joined = joined
        self.reports_dir = run_dir / "reports"
        for sub in ("logs", "reports"):
            (run_dir / sub).mkdir(parents=True, exist_ok=True)
        # -P: the working directory is not put on sys.path, so no file lying there (next to a
        # bag, say) can stand in for a module a node imports.
        self.procs = {name: NodeProc(name, [sys.executable, "-P", "-m", NODE_MODULES[name], *_args(params)],
                                     run_dir / "logs" / f"{name}.log")
                      for name, params in nodes.items()}

    def start(self) -> None:
        env = {**domain_env(self.domain_id, joined=self.joined), faults.REPORT_DIR_ENV: str(self.reports_dir.resolve())}
        # The recorder first, so it sees every topic from the first message on.
        for name in sorted(self.procs, key=lambda n: n != "recorder"):
            np_ = self.procs[name]
            # The child holds its own copy of the log's descriptor: ours closes once it is started.
            with open(np_.log_path, "w") as log:
                np_.proc = subprocess.Popen(np_.argv, env=env, stdout=log, stderr=subprocess.STDOUT,
                                            stdin=subprocess.DEVNULL, start_new_session=True, cwd=os.getcwd(),
                                            preexec_fn=_die_with_parent)

    def exited(self) -> dict[str, int]:
        return {n: p.proc.returncode for n, p in self.procs.items() if p.proc is not None and p.proc.poll() is not None}

    def stop(self, grace_s: float = GRACE_S) -> dict[str, int | None]:
        """SIGINT each node (recorder last), wait, SIGKILL what is left; return exit codes."""
        for name in STOP_ORDER:
            np_ = self.procs.get(name)
            if np_ is None or np_.proc is None or np_.proc.poll() is not None:
                continue
            _signal_group(np_.proc, signal.SIGINT)
            try:
                np_.proc.wait(timeout=grace_s)
            except subprocess.TimeoutExpired:
                _signal_group(np_.proc, signal.SIGKILL)
                np_.proc.wait(timeout=5)
        return {n: (p.proc.returncode if p.proc else None) for n, p in self.procs.items()}


def _die_with_parent() -> None:
    """In the child before exec: SIGTERM when the launcher dies, even by SIGKILL (Linux prctl)."""
    PR_SET_PDEATHSIG = 1
    with suppress(OSError, AttributeError):  # not Linux: the process groups and the stop path remain
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)


def _signal_group(proc: subprocess.Popen, sig: int) -> None:
    with suppress(ProcessLookupError, PermissionError):
        os.killpg(proc.pid, sig)


class _Monitor:
    """An rclpy node of the launcher's own, in the run's domain: sees the graph, takes the result."""

    def __init__(self, domain_id: int, joined: bool = False) -> None:
        import rclpy
        from rclpy.context import Context
        from skillgraph_interfaces.msg import TaskResult

        from msgs_py import qos
        from msgs_py import topics as T
        from ros_nodes.runtime.sources import MatchCounter

        env = domain_env(domain_id, joined=joined)
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = env["ROS_AUTOMATIC_DISCOVERY_RANGE"]
        # before this process's first participant: Fast DDS reads its profile once
        if "FASTRTPS_DEFAULT_PROFILES_FILE" in env:
            os.environ.setdefault("FASTRTPS_DEFAULT_PROFILES_FILE", env["FASTRTPS_DEFAULT_PROFILES_FILE"])
        self._rclpy = rclpy
        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=domain_id)
        self.node = rclpy.create_node("skillgraph_launcher", context=self.ctx)
        self.executor = rclpy.executors.SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.result: dict | None = None
        self.results_received = 0
        self.one_result = True  # a one-task run: a second result is a stranger's
        self.started = False
        self._start_sub: Subscription | None = None
        self._seen: set[str] = set()
        sub = self.node.create_subscription(TaskResult, T.SEQUENCER_RESULT, self._on_result,
                                            qos.qos_for(T.SEQUENCER_RESULT))
        # Every publisher ever matched on the result topic, even one gone again: only the sequencer may.
        self.result_publishers = MatchCounter()
        self.result_publishers.watch(self.node, sub, T.SEQUENCER_RESULT)

    def _on_result(self, msg) -> None:
        # The first result counts; anything after it is a stranger's (the sequencer publishes once).
        self.results_received += 1
        if self.result is not None:
            return
        from msgs_py.skill_msgs import msg_to_result

        self.result = msg_to_result(msg)

    def watch_start(self, topic: str) -> None:
        """Note the first message on ``topic``: the graph's start-up waits are over and it runs.
        Best effort, depth 1, no subscriber count anyone waits on is changed by it (see the callers)."""
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        from msgs_py.topics import TOPIC_TYPES, msg_class

        def on_first(_data: bytes) -> None:
            self.started = True

        self._start_sub = self.node.create_subscription(
            msg_class(TOPIC_TYPES[topic]), topic, on_first,
            QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT), raw=True)

    def stop_watching_start(self) -> None:
        if self._start_sub is not None:
            self.node.destroy_subscription(self._start_sub)
            self._start_sub = None

    def result_doubts(self) -> list[str]:
        """Why the published result cannot be taken as the sequencer's: foreign publishers, more than one result."""
        doubts = []
        if extra := self.result_publishers.extra(tn.SEQUENCER_RESULT):
            doubts.append(f"launcher: {extra} publisher(s) besides the sequencer matched on {tn.SEQUENCER_RESULT} "
                          "(a forged result?)")
        if self.one_result and self.results_received > 1:
            doubts.append(f"launcher: {self.results_received} results received on {tn.SEQUENCER_RESULT}, "
                          "where the sequencer publishes one")
        return doubts

    def node_names(self) -> set[str]:
        """Every node seen on the graph so far: one that was seen and then stalled (SIGSTOP) has connected;
        its fault is the run's to report, not a start-up failure."""
        self._seen |= {n for n, _ in self.node.get_node_names_and_namespaces()}
        return set(self._seen)

    def spin(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=max(0.0, min(0.05, end - time.monotonic())))

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        self._rclpy.try_shutdown(context=self.ctx)


@dataclass(frozen=True)
class RunSpec:
    """The choices of one tabletop run (``skillgraph run``; :func:`run_task` says what each does),
    checked all together when the spec is made, before anything is started or created.

    ``seed`` is kept as the int :func:`~skillgraph.seeding.check_seed` makes of it, and ``refiner``
    as the agent folder a ``sac-n-gmm`` policy runs with."""

    task: str = "ABCD"
    seed: int = 0
    policy: str = "n-gmm"
    refiner: str = "none"
    mode: str = "lockstep"
    skills_dir: str | Path = SKILLS_DIR
    images: bool = True
    static_every: int | None = None
    sim_time: bool = False
    record: bool = False
    recorder: dict = field(default_factory=dict)  # more recorder parameters (RECORDER_OPTIONS)
    external_recorder: bool = False
    out: Path | str = Path("recordings/runs")
    domain_id: int | None = None
    only: Sequence[str] | None = None
    join_domain: int | None = None
    foxglove_port: int | None = None
    connect_timeout_s: float = 60.0
    timeout_s: float = 600.0
    entry: str = "auto"  # entry moves (skillgraph.skills.entry): auto, always, never
    latency_ms: float = 0.0  # free mode: each pose target published this much later (a robot link's)

    def __post_init__(self) -> None:
        _check_domain_id(self.domain_id)
        if self.entry not in ENTRY_MODES:
            raise LaunchError(f"entry must be one of {', '.join(ENTRY_MODES)}, got {self.entry!r}")
        _check_recorder_choice(self.record, self.external_recorder)
        _check_part(self.only, self.join_domain, self.domain_id)
        parse_task(self.task)
        object.__setattr__(self, "seed", check_seed(self.seed))
        object.__setattr__(self, "refiner", _policy_refiner(self.policy, self.refiner))
        if self.mode not in ("lockstep", "free"):
            raise LaunchError(f"mode must be lockstep or free, got {self.mode!r}")
        if self.latency_ms and (self.mode != "free" or not 0 < self.latency_ms <= 1000):
            raise LaunchError(f"--latency-ms {self.latency_ms:g}: 0 < latency <= 1000 ms, with --mode free (in "
                              "lockstep the sim waits for every target, so a latency only slows the loop)")
        if not self.images and Path(self.refiner).is_dir():
            raise LaunchError(f"--no-images: the refiner {self.refiner} is a trained agent, which decides from the "
                              "gripper image; drop --no-images, or use --policy n-gmm")
        self.recorder_include()  # the regexes compile
        if self.foxglove_port is not None and not 0 <= self.foxglove_port <= 65535:
            raise LaunchError(f"--foxglove {self.foxglove_port}: a TCP port is 0-65535")
        if self.record:
            _recorder_params(self.recorder)  # no unknown option
        elif self.recorder:
            raise LaunchError("recorder options need --record")
        if self.only is not None:
            names = self.node_names()
            unknown = sorted(set(self.only) - set(names))
            if unknown:
                raise LaunchError(f"--nodes: {', '.join(unknown)} not in this run's graph ({', '.join(names)})")

    @property
    def refined(self) -> bool:
        return self.refiner != "none"

    @property
    def lockstep(self) -> bool:
        return self.mode == "lockstep"

    @property
    def recorded(self) -> bool:
        """A recorder (the run's own or the user's) takes part: the start-up waits include it."""
        return self.record or self.external_recorder

    @property
    def what(self) -> str:
        return f"task {self.task} ({' -> '.join(parse_task(self.task))})"

    @property
    def run_name(self) -> str:
        return f"{self.task.replace(chr(39), 'p')}_seed{self.seed}"

    def recorder_include(self) -> list[re.Pattern[str]]:
        try:
            return [re.compile(p) for p in self.recorder.get("include") or []]
        except re.error as exc:
            raise LaunchError(f"--record-topics: {exc.pattern!r} is not a regular expression: {exc}") from None

    def recorder_reads(self, topic: str) -> bool:
        """Whether the recorder subscribes to ``topic``: one told to record other topics never does."""
        include = self.recorder_include()
        return self.recorded and (not include or any(p.fullmatch(topic) for p in include))

    def node_names(self) -> list[str]:
        """The nodes of this run's whole graph, in the order :meth:`nodes` gives them."""
        return (["sim_bridge", "skill_executor", "sequencer"] + ["skill_refiner"] * self.refined
                + ["foxglove"] * (self.foxglove_port is not None) + ["recorder"] * self.record)

    def nodes(self, run_dir: Path) -> dict[str, dict]:
        """Every node of the run's graph and its parameters."""
        # Start-up waits name the nodes that must listen (a viewer on the domain fills counts).
        pose_readers = (["skill_executor"] + ["sequencer"] * (self.entry != "never") + ["skill_refiner"] * self.refined
                        + ["recorder"] * self.recorder_reads(tn.EE_POSE))
        progress_readers = (["skill_executor"] * self.lockstep + ["skill_refiner"] * self.refined
                            + ["recorder"] * self.recorder_reads(tn.SEQUENCER_PROGRESS))
        # With a refiner the gripper image of every step is there for its decisions.
        image_every = (1 if self.refined else 16) if self.images else 0
        nodes: dict[str, dict] = {
            "sim_bridge": {"task": self.task, "seed": self.seed, "mode": self.mode, "image_every": image_every,
                           "static_every": (self.static_every or 30) if self.images else 0,
                           "wait_for_nodes": _str_list(pose_readers),
                           "wait_for_subscribers": len(pose_readers), "wait_for_recorder": self.recorded},
            "skill_executor": {"skills_dir": str(self.skills_dir), "lockstep": self.lockstep,
                               "target_latency_ms": float(self.latency_ms),
                               "sync_refiner": self.lockstep and self.refined, "entry": self.entry},
            "sequencer": {"task": self.task, "result_path": str(run_dir / "result.json"), "entry": self.entry,
                          "expected_nodes": _str_list(progress_readers),
                          "expected_subscribers": len(progress_readers), "wait_for_recorder": self.recorded},
        }
        if self.refined:
            nodes["skill_refiner"] = {"policy": self.refiner, "skills_dir": str(self.skills_dir),
                                      "use_image": self.images, "seed": self.seed}
        if self.foxglove_port is not None:
            nodes["foxglove"] = {"port": self.foxglove_port}
        if self.record:
            nodes["recorder"] = {"output": str(run_dir / "bag"), "compress": True, **_recorder_params(self.recorder)}
            if self.recorder.get("include"):
                # The start-up waits for the recorder cover only the topics it is told to record.
                for name in ("sim_bridge", "sequencer"):
                    nodes[name]["recorder_include"] = _str_list(self.recorder["include"])
        if self.sim_time:
            nodes = {name: {**params, "use_sim_time": True} for name, params in nodes.items()}
        return nodes


def _policy_refiner(policy: str, refiner: str) -> str:
    """The refiner a policy runs with: a ``sac-n-gmm`` policy's agent folder (``refiner`` when it
    names one, else the shipped one); LaunchError for an unknown policy or a refiner that is not there."""
    if policy == "sac-n-gmm":
        agent_dir = Path(refiner if refiner not in ("none", "zero") else DEFAULT_AGENT)
        if not (agent_dir / "agent.json").is_file():
            raise LaunchError(f"policy sac-n-gmm needs a trained agent (a skillgraph-train output folder's agent/); "
                              f"none at {agent_dir}. Train one (skillgraph-train sac-n-gmm --steps N) and pass "
                              "--refiner <out>/agent, or use --policy n-gmm.")
        refiner = str(agent_dir)
    elif policy != "n-gmm":
        raise LaunchError(f"unknown policy {policy!r}: n-gmm or sac-n-gmm")
    if refiner not in ("none", "zero") and not (Path(refiner).is_file() or (Path(refiner) / "agent.json").is_file()):
        raise LaunchError(f"refiner must be 'none', 'zero', a policy file or an agent folder; {refiner!r} is none")
    return refiner


def run_task(task: str = "ABCD", seed: int = 0, record: bool = False, policy: str = "n-gmm",
             refiner: str = "none", mode: str = "lockstep", skills_dir: str | Path = SKILLS_DIR,
             out: Path | str = Path("recordings/runs"), domain_id: int | None = None,
             connect_timeout_s: float = 60.0, timeout_s: float = 600.0, images: bool = True,
             sim_time: bool = False, recorder: dict | None = None, external_recorder: bool = False,
             log=print, only: list[str] | None = None, join_domain: int | None = None,
             static_every: int | None = None, foxglove_port: int | None = None, entry: str = "auto",
             latency_ms: float = 0.0) -> RunResult:
    """Run one task on the graph (see the module docstring); returns what happened.

    ``foxglove_port``: also run the Foxglove live view (``ros_nodes.foxglove_node``) on
    ``ws://localhost:PORT``. ``static_every``: the static camera every that many control steps (default 30; 1 for a
    smooth video). ``only`` with ``join_domain``: start only these nodes of the graph, in that ROS domain,
    shared with the launchers (on this host or others) that start the rest; wait until the
    whole graph is up, run until the task's result is published, stop the nodes started here.

    ``sim_time``: every node runs with ``use_sim_time:=true`` on the sim's ``/clock`` (the
    recorder's log times are then simulated time too). ``recorder``: more recorder parameters
    (``max_bag_size_mb``, ``max_duration_s``, ``include``, ``exclude``; see skillgraph-record).
    ``external_recorder``: the graph waits, before its first message, for a recorder the user
    starts (a node named ``recorder`` subscribed to every topic; the log says how).

    The same as ``run_spec(RunSpec(...), log)``."""
    spec = RunSpec(task=task, seed=seed, policy=policy, refiner=refiner, mode=mode, skills_dir=skills_dir,
                   images=images, static_every=static_every, sim_time=sim_time, record=record,
                   recorder=recorder or {}, external_recorder=external_recorder, out=out, domain_id=domain_id,
                   only=only, join_domain=join_domain, foxglove_port=foxglove_port,
                   connect_timeout_s=connect_timeout_s, timeout_s=timeout_s, entry=entry, latency_ms=latency_ms)
    return run_spec(spec, log)


def run_spec(spec: RunSpec, log=print) -> RunResult:
    """Run the tabletop graph ``spec`` describes in a new run folder: the whole graph in a domain
    of its own, or (``spec.only``) the part of it started here, in the domain it joins."""
    run_dir = _new_run_dir(spec.out, spec.run_name)
    nodes = spec.nodes(run_dir)
    res = RunResult(spec.task, spec.seed, run_dir, bag=run_dir / "bag" if spec.record else None)
    if spec.only is not None:
        assert spec.join_domain is not None  # _check_part: --nodes comes with --join-domain
        with join_domain_id(spec.join_domain) as domain_id:
            return _run_graph({n: nodes[n] for n in nodes if n in spec.only}, run_dir, domain_id, res, "sequencer",
                              spec.what, spec.connect_timeout_s, spec.timeout_s, log, expected=set(nodes))
    with _run_domain(spec.domain_id, run_dir) as domain_id:
        if spec.external_recorder:
            _announce_external_recorder(domain_id, run_dir, log)
        return _run_graph(nodes, run_dir, domain_id, res, "sequencer", spec.what, spec.connect_timeout_s,
                          spec.timeout_s, log)


def _check_part(only: Sequence[str] | None, join_domain: int | None, domain_id: int | None) -> None:
    """A part of a graph joins the domain its other parts run in, and says so: --join-domain."""
    if only is None and join_domain is None:
        return
    if only is None:
        raise LaunchError("--join-domain is for a launcher that starts part of a graph: give --nodes too")
    if join_domain is None:
        raise LaunchError("--nodes starts part of a graph whose other nodes run elsewhere: give the domain they "
                          "share with --join-domain ID (on purpose: a whole-graph run reserves a domain of its own)")
    if domain_id is not None:
        raise LaunchError("--domain-id is for a whole graph; a part joins with --join-domain")
    if not only:
        raise LaunchError("--nodes needs at least one node name")
    _check_domain_id(join_domain)


def _check_recorder_choice(record: bool, external_recorder: bool) -> None:
    if record and external_recorder:
        raise LaunchError("--record starts the run's own recorder; --wait-for-recorder is for one you start "
                          "yourself: give one of them")


def _announce_external_recorder(domain_id: int, run_dir: Path, log) -> None:
    # The run's domain is reserved here, so a recorder started with the default domain
    # would see nothing: say exactly how to start it.
    log(f"waiting for your recorder: the graph publishes nothing until a node named 'recorder' in ROS domain "
        f"{domain_id} subscribes to every topic. Start it with:\n"
        f"  ROS_DOMAIN_ID={domain_id} ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST skillgraph-record "
        f"--ros-args -p output:={run_dir / 'bag'}")


@dataclass(frozen=True)
class StackRunSpec:
    """The choices of one SAC-Q scene run (:func:`run_stack` says what each does), checked all
    together when the spec is made, before anything is started or created."""

    episodes: int = 10
    seed: int = 0
    scene: str = "stack"
    policy: str = "sac-q"
    checkpoint: str | Path = DEFAULT_SACQ_AGENT
    scheduler: str = "main"
    greedy: bool = True
    xi: int = 40
    max_steps: int = 0
    epsilon: float = 0.2
    order: str = ""
    static_every: int = 0
    record: bool = False
    external_recorder: bool = False
    out: Path | str = Path("recordings/runs")
    domain_id: int | None = None
    connect_timeout_s: float = 60.0
    timeout_s: float = 600.0

    def __post_init__(self) -> None:
        from sim_bridge.sacq_scenes import SCENES

        _check_domain_id(self.domain_id)
        _check_recorder_choice(self.record, self.external_recorder)
        object.__setattr__(self, "seed", check_seed(self.seed))
        if self.scene not in SCENES:
            raise LaunchError(f"unknown SAC-Q scene {self.scene!r}: expected one of {', '.join(SCENES)}")
        if self.policy not in ("sac-q", "expert"):
            raise LaunchError(f"--scene {self.scene} runs --policy sac-q or expert, not {self.policy}")
        if self.order and (self.policy != "expert" or self.scene != "assembly"):
            raise LaunchError("--order picks the assembly expert's order: it needs --scene assembly --policy expert")
        if self.policy == "expert":
            self._check_expert()
        elif not (Path(self.checkpoint) / "config.json").is_file():
            raise LaunchError(f"policy sac-q needs a trained SAC-Q agent folder; none at {Path(self.checkpoint)}. "
                              "Train one: skillgraph-train sac-q --steps N (its agent/ folder), or give --checkpoint")
        if self.scheduler not in ("main", "checkpoint", "uniform"):
            raise LaunchError(f"scheduler must be main, checkpoint or uniform, got {self.scheduler!r}")
        if self.episodes < 1:
            raise LaunchError("episodes must be >= 1")

    def _check_expert(self) -> None:
        if not 0.0 <= self.epsilon <= 1.0:
            raise LaunchError(f"--epsilon must be in [0, 1], got {self.epsilon}")
        if self.scheduler != "main":
            raise LaunchError(f"--policy expert always acts on the main ({self.scene}) intention: use --scheduler main")
        if self.order:
            from sim_bridge.assembly.expert import ORDERS

            if self.order not in ORDERS:
                raise LaunchError(f"--order must be one of {', '.join(sorted(ORDERS))}, got {self.order!r}")

    @property
    def bridge(self) -> str:
        return f"{self.scene}_bridge"

    @property
    def what(self) -> str:
        return f"{self.episodes} {'stacking' if self.scene == 'stack' else 'assembly'} episodes"

    def nodes(self, run_dir: Path) -> dict[str, dict]:
        """Every node of the run's graph and its parameters."""
        recorded = self.record or self.external_recorder
        ckpt, xi, seed, scene = str(Path(self.checkpoint)), self.xi, self.seed, self.scene
        nodes: dict[str, dict] = {
            self.bridge: {"seed": seed, "episodes": self.episodes, "max_steps": int(self.max_steps),
                          "wait_for_subscribers": 2 + recorded, "wait_for_recorder": recorded,
                          "result_path": str(run_dir / "result.json"), "static_every": int(self.static_every)},
            "sacq_scheduler": {"mode": self.scheduler, "checkpoint": ckpt, "xi": xi, "seed": seed, "scene": scene},
            "sacq_actor": ({"policy": "expert", "epsilon": float(self.epsilon), "xi": xi, "seed": seed,
                            "scene": scene, **({"order": self.order} if self.order else {})}
                           if self.policy == "expert"
                           else {"checkpoint": ckpt, "xi": xi, "greedy": self.greedy, "seed": seed, "scene": scene}),
        }
        if self.record:
            nodes["recorder"] = {"output": str(run_dir / "bag"), "compress": True}
        return nodes


def run_stack(episodes: int = 10, seed: int = 0, record: bool = False, checkpoint: str | Path = DEFAULT_SACQ_AGENT,
              scheduler: str = "main", greedy: bool = True, xi: int = 40, max_steps: int = 0,
              out: Path | str = Path("recordings/runs"), domain_id: int | None = None,
              connect_timeout_s: float = 60.0, timeout_s: float = 600.0, external_recorder: bool = False,
              policy: str = "sac-q", epsilon: float = 0.2, static_every: int = 0, scene: str = "stack",
              order: str = "", log=print) -> RunResult:
    """Run a trained SAC-Q agent on a SAC-Q scene (``stack``: box stacking, ``assembly``: the
    gear assembly): <scene>_bridge + sacq_scheduler + sacq_actor (+ recorder) as separate
    processes, ``episodes`` episodes in lockstep. ``policy="expert"``: the scene's scripted
    expert, epsilon-soft (``epsilon``; ``order`` picks the assembly's valid order), always on the
    main intention -- with ``record`` its bags are demonstrations for ``skillgraph-train sac-q
    --from-bags``. ``static_every`` > 0 publishes the static camera every that many actions
    (for a video of the run). ``max_steps`` 0: the scene's horizon. ``external_recorder`` as for
    :func:`run_task`. The same as ``run_stack_spec(StackRunSpec(...), log)``."""
    spec = StackRunSpec(episodes=episodes, seed=seed, scene=scene, policy=policy, checkpoint=checkpoint,
                        scheduler=scheduler, greedy=greedy, xi=xi, max_steps=max_steps, epsilon=epsilon, order=order,
                        static_every=static_every, record=record, external_recorder=external_recorder, out=out,
                        domain_id=domain_id, connect_timeout_s=connect_timeout_s, timeout_s=timeout_s)
    return run_stack_spec(spec, log)


def run_stack_spec(spec: StackRunSpec, log=print) -> RunResult:
    """Run the SAC-Q scene graph ``spec`` describes in a new run folder and a domain of its own."""
    run_dir = _new_run_dir(spec.out, f"{spec.scene}_seed{spec.seed}")
    nodes = spec.nodes(run_dir)
    res = RunResult(spec.scene, spec.seed, run_dir, bag=run_dir / "bag" if spec.record else None)
    with _run_domain(spec.domain_id, run_dir) as domain_id:
        if spec.external_recorder:
            _announce_external_recorder(domain_id, run_dir, log)
        # The rewards of the first step: nobody counts their subscribers (the bridge counts the observation's).
        return _run_graph(nodes, run_dir, domain_id, res, spec.bridge, spec.what, spec.connect_timeout_s,
                          spec.timeout_s, log, started_by=tn.SACQ_REWARDS)


def _new_run_dir(out: Path | str, name: str) -> Path:
    """A run folder of its own: ``<out>/<time>_<name>``, with ``_2``, ``_3``... when another run
    (started in the same second) has that name. Created here, exclusively."""
    base = f"{time.strftime('%Y%m%d-%H%M%S')}_{name}"
    try:
        Path(out).mkdir(parents=True, exist_ok=True)
        for n in range(1, 1000):
            run_dir = Path(out) / (base if n == 1 else f"{base}_{n}")
            try:
                run_dir.mkdir()
                return run_dir
            except FileExistsError:
                continue
    except OSError as exc:
        raise LaunchError(f"cannot create a run folder in {out}: {exc.strerror or exc}") from None
    raise LaunchError(f"no free run folder name {base}_N in {out}")


def _check_domain_id(domain_id: int | None) -> None:
    if domain_id is not None and not 0 <= domain_id <= MAX_DOMAIN_ID:
        raise LaunchError(f"--domain-id {domain_id}: a ROS domain id is 0-{MAX_DOMAIN_ID}")


@contextmanager
def _run_domain(domain_id: int | None, run_dir: Path) -> Iterator[int]:
    """The run's ROS domain: ``domain_id`` as given, else a free one reserved until the run ends.
    A refused domain leaves no empty run folder behind."""
    stack = ExitStack()
    try:
        if domain_id is not None:
            _check_domain_id(domain_id)
            # A second run on the same id is refused, not mixed in.
            reserved = stack.enter_context(use_domain_id(domain_id))
        else:
            reserved = stack.enter_context(reserve_domain_id())
    except SkillgraphError:
        with suppress(OSError):
            run_dir.rmdir()  # only if still empty
        raise
    with stack:
        yield reserved


def _run_graph(nodes: dict[str, dict], run_dir: Path, domain_id: int, res: RunResult, ender: str, what: str,
               connect_timeout_s: float, timeout_s: float, log, expected: set[str] | None = None,
               started_by: str = tn.SEQUENCER_PROGRESS, serving: bool = False) -> RunResult:
    """Start ``nodes``, wait until all of ``expected`` (default: ``nodes``) are on the graph, run
    until ``ender`` exits -- or, when it runs elsewhere, until the result is published -- stop.
    ``started_by``: the topic whose first message says the graph is past its start-up waits.
    ``serving``: a skill server's graph, whose sequencer publishes a result per goal."""
    expected = set(nodes) if expected is None else expected
    elsewhere = sorted(expected - set(nodes))
    graph = Graph(unstarted(nodes), run_dir, domain_id, joined=bool(elsewhere))  # the managed ones: by the manager
    monitor = _Monitor(domain_id, joined=bool(elsewhere))
    monitor.one_result = not serving
    monitor.watch_start(started_by)
    log(f"starting {', '.join(nodes)} in ROS domain {domain_id} (logs: {run_dir / 'logs'})"
        + (f"; joining {', '.join(elsewhere)} started elsewhere" if elsewhere else ""))
    graph.start()
    try:
        deadline = time.monotonic() + connect_timeout_s
        # Configure all in order, then activate all (ros_nodes.launch.lifecycle_manager); a node's death ends it.
        manager = LifecycleManager(monitor.node, monitor.spin, graph.reports_dir,
                                   stop=lambda: _died(graph, res, ender))
        try:
            if not manager.bring_up(bring_up_order(nodes), connect_timeout_s):
                return _finish(graph, monitor, res, log, ender)
        except BringUpError as exc:
            raise LaunchError(str(exc)) from None
        # A node that already finished cleanly (a short task's sequencer) was connected too.
        while not expected <= monitor.node_names() | {n for n, c in graph.exited().items() if c == 0}:
            if ender not in nodes and monitor.result is not None:
                break  # the part elsewhere already ran the task (its short-lived nodes may never be seen)
            monitor.spin(0.1)
            _check_deaths(graph, res, ender)
            if res.died:
                return _finish(graph, monitor, res, log, ender)
            if time.monotonic() > deadline:
                missing = sorted(expected - monitor.node_names())
                raise LaunchError(f"graph not connected after {connect_timeout_s:.0f} s: missing {missing}")
        deadline = time.monotonic() + timeout_s
        announced = False
        while True:
            monitor.spin(0.1)
            if not announced and (monitor.started or graph.exited() or monitor.result is not None):
                # Only now: every node is past its start-up waits (the recorder subscribed to all).
                log(f"graph connected: {len(expected)} nodes; running {what}")
                monitor.stop_watching_start()
                announced = True
            exited = graph.exited()
            _check_deaths(graph, res, ender)  # first: a killed ender is a death, not the end
            if ender in exited:
                monitor.spin(0.3)  # the latched result may still be on its way
                break
            if ender not in nodes and monitor.result is not None:
                break  # the ender runs elsewhere: its published result ends this part
            if res.died:
                break
            if time.monotonic() > deadline:
                raise LaunchError(f"{what} did not finish within {timeout_s:.0f} s")
    except KeyboardInterrupt:
        res.interrupted = True
        log("interrupted: stopping the graph")
    except LaunchError:
        _finish(graph, monitor, res, log, ender)
        raise
    return _finish(graph, monitor, res, log, ender)


def _died(graph: Graph, res: RunResult, ender: str) -> bool:
    _check_deaths(graph, res, ender)
    return bool(res.died)


def _check_deaths(graph: Graph, res: RunResult, ender: str) -> None:
    for name, code in graph.exited().items():
        if name == ender and code == 0:
            continue
        entry = f"{name} (exit code {code})"
        if entry not in res.died:
            res.died.append(entry)


def _finish(graph: Graph, monitor: _Monitor, res: RunResult, log, ender: str) -> RunResult:
    res.exit_codes = graph.stop()
    monitor.spin(0.2)  # graph events of the last seconds (a publisher matched on the result topic)
    published, doubts = monitor.result, monitor.result_doubts()
    monitor.close()
    res.result = _take_result(res.run_dir / "result.json", published, ender_here=ender in graph.procs)
    for entry in res.died:
        name = entry.split(" ")[0]
        log(f"node {entry} died; the rest were stopped. End of its log:\n{graph.procs[name].tail()}")
    res.faults = faults.summarize(faults.read_reports(graph.reports_dir), res.exit_codes)
    res.faults.untrusted += doubts
    if ender == "sequencer" and ender in graph.procs and published is not None and res.result is not None \
            and published != res.result:
        res.faults.untrusted.append(f"launcher: the result published on {tn.SEQUENCER_RESULT} differs from the one "
                                    "the sequencer wrote (a forged result?); result.json holds the sequencer's")
    if res.bag is not None and not (res.bag / "metadata.yaml").is_file():
        res.faults.untrusted.append(f"recorder: the bag {res.bag} is not complete (no metadata.yaml); "
                                    f"recover it with skillgraph-reindex {res.bag}")
    _save_run_files(res, log)
    return res


def _take_result(result_file: Path, published: dict | None, ender_here: bool) -> dict | None:
    """The run's result: the file the ending node (started here) wrote -- a stranger on the
    domain can publish but not write into the run folder -- or, when it runs elsewhere, the
    first result published."""
    if not ender_here:
        return published if published is not None and "error" not in published else None
    try:
        result = json.loads(result_file.read_text())
    except FileNotFoundError:
        return None
    except (OSError, ValueError, RecursionError) as exc:
        print(f"skillgraph run: the result file {result_file} cannot be read: {exc}", file=sys.stderr)
        return None
    return result if isinstance(result, dict) else None


def _save_run_files(res: RunResult, log) -> None:
    """faults.json and result.json, each whole or not at all; a full disk is one line and an untrusted run."""
    files = [("faults.json", {"per_node": res.faults.per_node, "totals": res.faults.totals,
                              "untrusted": res.faults.untrusted})]
    if res.result is not None:
        files.append(("result.json", {**res.result, "seed": res.seed}))
    for name, doc in files:
        try:
            write_text_atomic(res.run_dir / name, json.dumps(doc, indent=1) + "\n")
        except OSError as exc:
            log(f"error: {exc}")
            res.faults.untrusted.append(f"launcher: {exc}")


LATENCY_HELP = ("with --mode free: publish each pose target MS later, as a real robot's link would (what timing "
                "costs: docs/graph.md); default 0")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="skillgraph", description="skillgraph: run the ROS 2 skill graph.",
                                formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run", help="run a task on the node graph", description=__doc__,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    r.add_argument("--task", default=None, help="skills in order, e.g. ABCD or AB'C (default ABCD); kitchen: names, "
                                                "e.g. \"microwave kettle\" (default: D4RL's microwave kettle "
                                                "bottom_burner light_switch)")
    r.add_argument("--seed", type=int, default=0, help="start pose and scene seed (default 0)")
    r.add_argument("--record", action="store_true", help="record every topic to a rosbag2 MCAP bag")
    r.add_argument("--foxglove", type=int, nargs="?", const=8765, default=None, metavar="PORT",
                   help="tabletop: run a Foxglove WebSocket server beside the graph (cameras, EE pose, targets, "
                        "/tf, the robot description): open ws://localhost:PORT in Foxglove (default port 8765)")
    r.add_argument("--report", action="store_true",
                   help="with --record: write the run's HTML report (skillgraph-bag report) next to the bag")
    r.add_argument("--scene", default="tabletop", choices=("tabletop", "kitchen", "stack", "assembly"),
                   help="tabletop: a skill task (default); kitchen: Franka Kitchen (see docs/kitchen.md); stack: "
                        "box stacking with SAC-Q; assembly: the gear assembly with SAC-Q")
    r.add_argument("--policy", default=None, choices=("n-gmm", "sac-n-gmm", "sac-q", "expert"),
                   help="tabletop: n-gmm (raw GMM skills) or sac-n-gmm (refined by the trained SAC refiner; the "
                        f"default when {DEFAULT_AGENT} exists); stack: sac-q (the default there) or expert "
                        "(the scripted expert, epsilon-soft: record demonstrations for skillgraph-train sac-q "
                        "--from-bags)")
    r.add_argument("--epsilon", type=float, default=0.2,
                   help="stack, --policy expert: probability of a uniform action instead of the expert's, "
                        "recorded with each action's probability (default 0.2)")
    r.add_argument("--order", default="", help="assembly, --policy expert: the expert's valid order: forward "
                                               "(shafts a, b, c), reverse or spacers-first (default forward)")
    r.add_argument("--episodes", type=int, default=10, help="stack, assembly: episodes to run (default 10)")
    r.add_argument("--checkpoint", default=None,
                   help="stack, assembly: SAC-Q agent folder (default: the scene's shipped agent, "
                        "policies/sac_q/agent or policies/sac_q_assembly/agent)")
    r.add_argument("--scheduler", default="main", choices=("main", "checkpoint", "uniform"),
                   help="stack: main = always the stack intention (evaluation, default); checkpoint = the "
                        "trained Boltzmann scheduler; uniform = SAC-U's")
    acting = r.add_mutually_exclusive_group()
    acting.add_argument("--sample", action="store_true", default=None,
                        help="stack, assembly: sample the SAC-Q policy's actions (the assembly's default: its "
                             "greedy head can loop between two cells where its policy is unsure)")
    acting.add_argument("--greedy", dest="sample", action="store_false",
                        help="stack, assembly: the most probable action every step (the stacking default)")
    r.add_argument("--camera-every", type=int, default=0, metavar="N",
                   help="publish (and with --record, record) the static camera every N actions (stack, "
                        "assembly; default 0: no camera) or control steps (tabletop; default 30), for a video "
                        "of the run: skillgraph-bag video BAG")
    r.add_argument("--refiner", default="none", help="run the refiner node with this policy: zero or a policy file")
    r.add_argument("--mode", default="lockstep", choices=("lockstep", "free"), help="sim stepping (default lockstep)")
    r.add_argument("--latency-ms", type=float, default=0.0, metavar="MS", help=LATENCY_HELP)
    r.add_argument("--entry", default="auto", choices=ENTRY_MODES,
                   help="tabletop: entry moves -- a skill that starts outside the SSP box transits there first "
                        "(auto, the default), always, or never (the skills as fitted)")
    r.add_argument("--skills-dir", default=str(SKILLS_DIR),
                   help="skill files (default: the shipped ones, policies/skills)")
    r.add_argument("--out", type=Path, default=Path("recordings/runs"), help="run folders go here")
    r.add_argument("--domain-id", type=_domain_id_arg, default=None,
                   help=f"ROS_DOMAIN_ID 0-{MAX_DOMAIN_ID}, digits only (' 5' or '+5' is refused, as ROS itself would "
                        "read them differently), used as is (default: a free one in 1-100, reserved for the run)")
    r.add_argument("--nodes", nargs="+", default=None, metavar="NAME",
                   help="tabletop: start only these nodes (e.g. sim_bridge) and join the rest, started by another "
                        "launcher here or on another host, in the domain of --join-domain")
    r.add_argument("--join-domain", type=_domain_id_arg, default=None, metavar="ID",
                   help="with --nodes: the ROS_DOMAIN_ID the graph's parts share (joined on purpose; whole-graph "
                        "runs reserve their own and refuse a joined one)")
    r.add_argument("--no-images", action="store_true", help="do not render or publish camera images")
    r.add_argument("--record-max-mb", type=float, default=None, metavar="MB",
                   help="with --record: start a new .mcap file at this size (recorder max_bag_size_mb)")
    r.add_argument("--record-max-s", type=float, default=None, metavar="S",
                   help="with --record: start a new .mcap file after this many seconds (max_duration_s)")
    r.add_argument("--record-topics", nargs="+", default=None, metavar="REGEX",
                   help="with --record: record only topics matching these regexes (recorder include)")
    r.add_argument("--wait-for-recorder", action="store_true",
                   help="publish nothing until a recorder you start yourself (skillgraph-record, node name "
                        "'recorder') subscribes to every topic; the run prints the command for its domain")
    r.add_argument("--use-sim-time", action="store_true",
                   help="every node on the sim's /clock (use_sim_time:=true); the bag's log times are then "
                        "simulated time")
    r.add_argument("--timeout", type=float, default=600.0, help="wall seconds before the run is abandoned")
    _add_graph_commands(sub)
    return p


def _add_graph_commands(sub: argparse._SubParsersAction) -> None:
    """``serve`` and ``teleop``: graphs that stay up for goals (their modules import this one)."""
    from ros_nodes.launch.serve import add_serve_parser
    from ros_nodes.launch.teleop import add_teleop_parser

    add_serve_parser(sub)
    add_teleop_parser(sub)


def _domain_id_arg(text: str) -> int:
    """A domain id as ROS_DOMAIN_ID spells it: digits only. int() would take ' 5', '+5' and '5_0'."""
    if not text.isascii() or not text.isdigit():
        raise argparse.ArgumentTypeError(f"{text!r} is not a ROS domain id: digits only, 0-{MAX_DOMAIN_ID}")
    return int(text)


def _run_kitchen(args: argparse.Namespace) -> RunResult:
    from ros_nodes.launch.kitchen import KitchenRunSpec, agent_ships, run_kitchen

    if args.nodes or args.join_domain is not None or args.foxglove is not None:
        raise LaunchError("--nodes / --join-domain / --foxglove are for the tabletop graph; not --scene kitchen")
    policy = args.policy or ("sac-n-gmm" if agent_ships() else "n-gmm")
    spec = KitchenRunSpec(task=args.task or KITCHEN_D4RL_TASK, seed=args.seed, policy=policy,
                          refiner=args.refiner, mode=args.mode, skills_dir=args.skills_dir
                          if args.skills_dir != str(SKILLS_DIR) else "", record=args.record,
                          recorder=_recorder_options(args), static_every=args.camera_every or 10, out=args.out,
                          domain_id=args.domain_id, timeout_s=args.timeout)
    return run_kitchen(spec)


def _recorder_options(args: argparse.Namespace) -> dict:
    opts = {"max_bag_size_mb": args.record_max_mb, "max_duration_s": args.record_max_s,
            "include": args.record_topics}
    return {k: v for k, v in opts.items() if v is not None}


def _sigterm_as_interrupt(signum, frame) -> None:
    # SIGTERM (systemd, a CI timeout, kill) stops the graph the way Ctrl-C does.
    raise KeyboardInterrupt


def _serve(args: argparse.Namespace) -> int:
    """``skillgraph serve`` and ``skillgraph teleop``: a graph that serves goals until it ends."""
    from ros_nodes.launch.serve import serve_main
    from ros_nodes.launch.teleop import teleop_main

    previous = signal.signal(signal.SIGTERM, _sigterm_as_interrupt)
    try:
        res = serve_main(args) if args.command == "serve" else teleop_main(args)
    except SkillgraphError as exc:
        print(f"skillgraph {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    finally:
        signal.signal(signal.SIGTERM, previous)
    if args.command == "teleop":
        print(res.table())
    print(res.faults.table())
    print(f"run folder: {res.run_dir}")
    if res.died:
        print(f"FAILED: {', '.join(res.died)}", file=sys.stderr)
        return 1
    if args.command == "teleop" and res.result is None:
        return 1
    return 0 if res.faults.trusted else EXIT_UNTRUSTED


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.command in ("serve", "teleop"):
        return _serve(args)
    previous = signal.signal(signal.SIGTERM, _sigterm_as_interrupt)
    try:
        if args.report and not args.record:
            raise LaunchError("--report reads the run's bag: give --record too")
        if args.scene == "kitchen":
            res = _run_kitchen(args)
        elif args.scene in ("stack", "assembly"):
            if args.nodes or args.join_domain is not None or args.foxglove is not None:
                raise LaunchError("--nodes / --join-domain / --foxglove are for the tabletop graph; not --scene "
                                  + args.scene)
            if args.policy not in (None, "sac-q", "expert"):
                raise LaunchError(f"--scene {args.scene} runs --policy sac-q or expert, not {args.policy}")
            res = run_stack(args.episodes, args.seed, args.record,
                            args.checkpoint or DEFAULT_SACQ_AGENTS[args.scene], args.scheduler,
                            greedy=acts_greedily(args.scene, args.sample), out=args.out, domain_id=args.domain_id,
                            timeout_s=args.timeout,
                            external_recorder=args.wait_for_recorder, policy=args.policy or "sac-q",
                            epsilon=args.epsilon, static_every=args.camera_every, scene=args.scene,
                            order=args.order)
        else:
            if args.policy in ("sac-q", "expert"):
                raise LaunchError(f"--policy {args.policy} is for --scene stack or assembly")
            from ros_nodes.launch.client import run_if_served  # the task as a goal to a server there

            served = run_if_served(args)
            if served is not None:
                return served
            # The shipped SAC-N-GMM agent refines the skills when it is there (the main job).
            policy = args.policy or ("sac-n-gmm" if (DEFAULT_AGENT / "agent.json").is_file() else "n-gmm")
            if args.policy is None:
                print(f"policy {policy}" + (" (the shipped agent policies/sac_n_gmm/agent)" if policy == "sac-n-gmm"
                                            else " (no trained agent ships: raw skills)"))
            res = run_task(args.task or "ABCD", args.seed, args.record, policy, args.refiner, args.mode,
                           args.skills_dir, args.out, args.domain_id, timeout_s=args.timeout,
                           images=not args.no_images, sim_time=args.use_sim_time,
                           recorder=_recorder_options(args), external_recorder=args.wait_for_recorder,
                           only=args.nodes, join_domain=args.join_domain, static_every=args.camera_every or None,
                           foxglove_port=args.foxglove, entry=args.entry, latency_ms=args.latency_ms)
    except SkillgraphError as exc:
        print(f"skillgraph run: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # before the graph was up (once it is, run_task stops it and returns)
        return 130
    finally:
        signal.signal(signal.SIGTERM, previous)
    print()
    print(res.table())
    print(res.faults.table())
    if res.bag is not None:
        print(f"\nbag: {res.bag}   (look at it: skillgraph-bag info {res.bag})")
        if args.report and (res.bag / "metadata.yaml").is_file():
            from skillgraph.views.report import write_report

            try:
                print(f"report: {write_report(res.bag, res.run_dir / 'report').path}")
            except SkillgraphError as exc:  # e.g. --no-images: no video to show
                print(f"no report: {exc}", file=sys.stderr)
    print(f"run folder: {res.run_dir}")
    if res.died:
        print(f"FAILED: {', '.join(res.died)}", file=sys.stderr)
        return 1
    if res.interrupted:
        return 130
    if res.result is None:
        return 1
    if not res.faults.trusted:
        print("the result above cannot be trusted: " + "; ".join(res.faults.untrusted), file=sys.stderr)
        return EXIT_UNTRUSTED
    return 0


if __name__ == "__main__":
    sys.exit(main())
