"""sacq_scheduler: the SAC-Q scheduler on the graph -- picks the intention every xi steps.

Subscribes ``/sacq/observation``; at steps 0, xi, 2 xi, ... of each episode it chooses an
intention and publishes ``/sacq/intention`` (typed ``SacqIntention``: name, episode, step,
the scheduler's probabilities over the intentions, stamped with the observation's
simulated time). A malformed observation is logged and counted and decides nothing.
Modes: ``main`` (always the main task, stack: how a trained agent is evaluated),
``checkpoint`` (the Boltzmann table learned in training, from ``checkpoint``'s
``scheduler.json``), ``uniform`` (SAC-U). Choices come from a numpy generator seeded with
``seed``, so a lockstep run repeats exactly.

    skillgraph-scheduler --ros-args -p mode:=main -p xi:=40
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from skillgraph_interfaces.msg import SacqIntention, SacqObservation

from msgs_py import qos, sacq_msgs
from msgs_py import topics as T
from ros_nodes.runtime.lifecycle import ManagedNode
from ros_nodes.runtime.node_main import ParameterError, param, params_of, parse_cli, read_params, run_node
from ros_nodes.runtime.sources import SourceWatch
from sim_bridge.sacq_scenes import scene as sacq_scene
from skillgraph.errors import SkillgraphError
from skillgraph.seeding import make_rng

if TYPE_CHECKING:
    from skillgraph.sacq.scheduler import Scheduler

@dataclass(frozen=True)
class Params:
    mode: str = param("main", "main (always the main task), checkpoint (the trained Boltzmann scheduler) or uniform",
                      one_of=("main", "checkpoint", "uniform"))
    scene: str = param("stack", "the scene (stack or assembly): its intentions and main task")
    checkpoint: str = param("", "SAC-Q agent folder whose scheduler.json mode:=checkpoint uses")
    xi: int = param(40, "steps between scheduling decisions", at_least=1)
    seed: int = param(0, "seed of the scheduler's choices")


PARAMS = params_of(Params)


class SACQScheduler(ManagedNode, name="sacq_scheduler"):
    def configure(self) -> None:
        self.p = p = read_params(self, Params)
        self.scheduler: Scheduler | None = None  # mode:=checkpoint's
        try:
            self.intentions = sacq_scene(p.scene).intentions()
        except SkillgraphError as exc:
            raise ParameterError(f"parameter 'scene': {exc}") from exc
        self.main_index = len(self.intentions) - 1  # every scene lists its main task last
        if p.mode == "checkpoint":
            from skillgraph.jsonfile import read_json
            from skillgraph.sacq.scheduler import scheduler_from_state

            f = Path(p.checkpoint) / "scheduler.json"
            try:
                self.scheduler = scheduler_from_state(read_json(f, "SAC-Q scheduler", ParameterError))
            except (OSError, ValueError, KeyError) as exc:
                raise ParameterError(f"parameter 'checkpoint': cannot read the scheduler {f}: {exc}") from exc
            if self.scheduler.intentions != self.intentions:
                raise ParameterError(f"parameter 'checkpoint': {f} schedules other intentions than the "
                                     f"{p.scene} scene's")
        self.rng = make_rng(p.seed, "parameter 'seed'")
        self.history: dict[int, list[int]] = {}
        self.decided: set[tuple[int, int]] = set()
        self.counters = {"decisions": 0, "malformed": 0}

    def activate(self) -> None:
        self.pub = self.create_publisher(SacqIntention, T.relative(T.SACQ_INTENTION), qos.qos_for(T.SACQ_INTENTION))
        self.create_subscription(SacqObservation, T.relative(T.SACQ_OBSERVATION), self._on_obs,
                                 qos.reader_qos(T.SACQ_OBSERVATION))
        self.sources = SourceWatch(self, (T.SACQ_OBSERVATION,), self.counters)

    def _probabilities(self, history: list[int]) -> np.ndarray:
        k = len(self.intentions)
        if self.p.mode == "main":
            probs = np.zeros(k)
            probs[self.main_index] = 1.0
            return probs
        if self.p.mode == "uniform":
            return np.full(k, 1.0 / k)
        assert self.scheduler is not None  # mode checkpoint: loaded by configure
        return self.scheduler.probabilities(history)

    def _on_obs(self, msg: SacqObservation) -> None:
        try:
            values, _ = sacq_msgs.parse_record(msg, "observation")
        except SkillgraphError as exc:
            self.counters["malformed"] += 1
            self.get_logger().warning(f"malformed observation ignored: {exc}")
            return
        ep, step = values["episode"], values["step"]
        if step % self.p.xi or (ep, step) in self.decided:
            return  # not a scheduling point, or a republished observation already decided
        history = self.history.setdefault(ep, [])
        probs = self._probabilities(history)
        choice = min(int(np.searchsorted(np.cumsum(probs), self.rng.random(), side="right")), len(probs) - 1)
        history.append(choice)
        self.decided.add((ep, step))
        self.pub.publish(sacq_msgs.intention_to_msg(choice, probs, ep, step, values["stamp_ns"], self.intentions))
        self.counters["decisions"] += 1
        for old in [e for e in self.history if e < ep - 1]:  # keep memory bounded on long runs
            del self.history[old]
            self.decided = {d for d in self.decided if d[0] >= ep - 1}

    def release(self) -> None:
        self.get_logger().info(f"sacq_scheduler stopping: {self.counters}")


def main(args: list[str] | None = None) -> int:
    argv = sys.argv if args is None else args
    parse_cli(argv, __doc__, PARAMS, prog="skillgraph-scheduler")
    return run_node(SACQScheduler, argv)


if __name__ == "__main__":
    sys.exit(main())
