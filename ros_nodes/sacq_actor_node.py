"""sacq_actor: runs a trained SAC-Q policy (or the scripted expert) on the graph -- one action per observation.

Subscribes ``/sacq/observation`` and ``/sacq/intention``; for observation (E, T) it waits
for the intention scheduled at (E, T - T % xi), then publishes ``/sacq/action`` (E, T):
the action index and its behaviour probability b(a|s) under the intention's policy head
(1 for ``greedy:=true``, a deterministic policy) -- what Retrace needs to learn from the
bag later -- stamped with the observation's simulated time (typed ``skillgraph_interfaces``
records, ``skillgraph.wire.sacq``). A malformed observation or intention is logged and
counted and takes no step. A policy that returns NaN is an error logged and counted; the step is
answered with the last good action's index so the loop never stalls.

``policy:=expert`` acts with the scene's scripted expert (``scene:=stack`` or ``assembly``,
``order:=`` for the assembly's) made epsilon-soft
(``sim_bridge.stacking.expert.EpsilonSoftExpert``): the expert's action with probability
1 - ``epsilon``, a uniform one otherwise, and b(a|s) = (1 - epsilon) [a = expert] +
epsilon / 8 published with it, so its bags are demonstrations SAC-Q can learn from exactly.

    skillgraph-actor --ros-args -p checkpoint:=policies/sac_q/agent -p xi:=40
    skillgraph-actor --ros-args -p policy:=expert -p epsilon:=0.2
    skillgraph-actor --ros-args -p policy:=expert -p scene:=assembly -p order:=reverse
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from skillgraph_interfaces.msg import SacqAction, SacqIntention, SacqObservation

from msgs_py import qos, sacq_msgs
from msgs_py import topics as T
from policies import SAC_Q_AGENT
from ros_nodes.runtime.lifecycle import ManagedNode
from ros_nodes.runtime.node_main import ParameterError, param, params_of, parse_cli, read_params, run_node
from ros_nodes.runtime.sources import SourceWatch
from sim_bridge.sacq_scenes import agent_observation
from sim_bridge.sacq_scenes import scene as sacq_scene
from skillgraph.errors import SkillgraphError
from skillgraph.seeding import make_rng
from skillgraph.wire.intentions import intention_index

if TYPE_CHECKING:
    from skillgraph.sacq.agent import SACQAgent

@dataclass(frozen=True)
class Params:
    policy: str = param("sac-q", "sac-q (the agent in checkpoint) or expert (the scripted expert, epsilon-soft)",
                        one_of=("sac-q", "expert"))
    epsilon: float = param(0.2, "policy:=expert: probability of a uniform action instead of the expert's (0..1)")
    scene: str = param("stack", "the scene (stack or assembly): its expert, observation size and intentions")
    order: str = param("", "policy:=expert, scene:=assembly: forward, reverse or spacers-first (default forward)")
    checkpoint: str = param("", "SAC-Q agent folder, skillgraph-train sac-q output's agent/ (default: the shipped "
                                "policies/sac_q/agent)")
    xi: int = param(40, "steps between scheduling decisions (the scheduler's xi)", at_least=1)
    greedy: bool = param(False, "take the most probable action instead of sampling")
    seed: int = param(0, "seed of the action sampling")


PARAMS = params_of(Params)


class _ExpertPolicy:
    """The scene's scripted expert behind the agent's ``act`` interface (the intention is ignored:
    it does the main task)."""

    def __init__(self, scene_name: str, epsilon: float, order: str = "") -> None:
        from types import SimpleNamespace

        from sim_bridge.stacking.expert import EpsilonSoftExpert

        scene = sacq_scene(scene_name)
        self.policy = EpsilonSoftExpert(scene.make_expert(order=order), epsilon)
        self.cfg = SimpleNamespace(obs_dim=scene.state_size(), method=f"expert (epsilon {epsilon:g})",
                                   intentions=scene.intentions())

    def act(self, obs, intention: int, rng, greedy: bool = False) -> tuple[int, float]:
        return self.policy.act(obs, rng)


class SACQActor(ManagedNode, name="sacq_actor"):
    def configure(self) -> None:
        self.p = p = read_params(self, Params)
        try:
            scene = sacq_scene(p.scene)
        except SkillgraphError as exc:
            raise ParameterError(f"parameter 'scene': {exc}") from exc
        self.agent: _ExpertPolicy | SACQAgent
        if p.policy == "expert":
            if not 0.0 <= p.epsilon <= 1.0:
                raise ParameterError(f"parameter 'epsilon' must be in [0, 1], got {p.epsilon}")
            try:
                self.agent = _ExpertPolicy(p.scene, p.epsilon, p.order)
            except (SkillgraphError, ValueError) as exc:
                raise ParameterError(f"parameter 'order': {exc}") from exc
        else:  # sac-q (Params.policy is one of the two)
            import torch

            from skillgraph.sacq.agent import SACQAgent

            torch.set_num_threads(1)
            try:
                self.agent = SACQAgent.load(p.checkpoint or SAC_Q_AGENT)
            except (SkillgraphError, OSError) as exc:
                raise ParameterError(f"parameter 'checkpoint': {exc}") from exc
            if tuple(self.agent.cfg.intentions) != scene.intentions():
                raise ParameterError(f"parameter 'checkpoint': the agent was trained with the intentions "
                                     f"{','.join(self.agent.cfg.intentions)}, not the {p.scene} scene's")
        try:  # the scene's observation as the agent takes it (e.g. with the assembly's cues)
            self.to_agent_obs = agent_observation(p.scene, self.agent.cfg.obs_dim,
                                                  getattr(self.agent.cfg, "extra", {}).get("env_id"))
        except SkillgraphError as exc:
            raise ParameterError(f"parameter 'checkpoint': {exc}") from exc
        self.obs_size = scene.state_size()
        self.intention_names = tuple(self.agent.cfg.intentions)
        self.rng = make_rng(p.seed, "parameter 'seed'")
        self.intentions: dict[tuple[int, int], int] = {}
        self.pending: dict[tuple[int, int], tuple[np.ndarray, int]] = {}  # (observation, its stamp_ns)
        self.answered: set[tuple[int, int]] = set()
        self.counters = {"actions": 0, "malformed": 0, "policy_errors": 0, "duplicate_intentions": 0}
        self._last_action = 0

    def activate(self) -> None:
        p = self.p
        self.pub = self.create_publisher(SacqAction, T.relative(T.SACQ_ACTION), qos.qos_for(T.SACQ_ACTION))
        self.create_subscription(SacqObservation, T.relative(T.SACQ_OBSERVATION), self._on_obs,
                                 qos.reader_qos(T.SACQ_OBSERVATION))
        self.create_subscription(SacqIntention, T.relative(T.SACQ_INTENTION), self._on_intention,
                                 qos.reader_qos(T.SACQ_INTENTION))
        self.sources = SourceWatch(self, (T.SACQ_OBSERVATION, T.SACQ_INTENTION), self.counters)
        if p.policy == "expert":
            self.get_logger().info(f"scripted expert, epsilon-soft with epsilon {p.epsilon:g}")
        else:
            self.get_logger().info(f"SAC-Q policy {p.checkpoint} ({self.agent.cfg.method}), "
                                   f"{'greedy' if p.greedy else 'sampled'} actions")

    def _on_obs(self, msg: SacqObservation) -> None:
        try:
            values, data = sacq_msgs.parse_record(msg, "observation", self.obs_size)
        except SkillgraphError as exc:
            self.counters["malformed"] += 1
            self.get_logger().warning(f"malformed observation ignored: {exc}")
            return
        key = (values["episode"], values["step"])
        self.answered.discard(key)  # a republished observation: the bridge lost our action, answer again
        self.pending[key] = (self.to_agent_obs(data), values["stamp_ns"])
        self._act()

    def _on_intention(self, msg: SacqIntention) -> None:
        try:
            values, _ = sacq_msgs.parse_record(msg, "intention")
            idx = intention_index(values["name"], self.intention_names)
        except SkillgraphError as exc:
            self.counters["malformed"] += 1
            self.get_logger().warning(f"malformed intention ignored: {exc}")
            return
        # The scheduler sends one intention a segment: the first counts, a differing second is counted.
        slot = (values["episode"], values["step"])
        if self.intentions.setdefault(slot, idx) != idx:
            self.counters["duplicate_intentions"] += 1
            self.get_logger().warning(f"a second, different intention for episode {slot[0]} step {slot[1]} "
                                      "ignored (a second publisher?)", throttle_duration_sec=5.0)
        self._act()

    def _act(self) -> None:
        for key in sorted(self.pending):
            ep, step = key
            slot = (ep, step - step % self.p.xi)
            if slot not in self.intentions:
                break  # wait for the scheduler's choice of this segment
            obs, stamp = self.pending.pop(key)
            intention = self.intentions[slot]
            try:
                action, prob = self.agent.act(obs, intention, self.rng, greedy=self.p.greedy)
                self._last_action = action
            except SkillgraphError as exc:
                self.counters["policy_errors"] += 1
                self.get_logger().error(f"policy failed at episode {ep} step {step}: {exc}; last action repeated")
                action, prob = self._last_action, 1.0
            self.pub.publish(sacq_msgs.action_to_msg(action, prob, intention, ep, step, stamp, self.intention_names))
            self.answered.add(key)
            self.counters["actions"] += 1
            # Memory stays bounded on long runs: older episodes are over.
            self.intentions = {k: v for k, v in self.intentions.items() if k[0] >= ep - 1}
            self.answered = {k for k in self.answered if k[0] >= ep - 1}

    def release(self) -> None:
        self.get_logger().info(f"sacq_actor stopping: {self.counters}")


def main(args: list[str] | None = None) -> int:
    argv = sys.argv if args is None else args
    parse_cli(argv, __doc__, PARAMS, prog="skillgraph-actor")
    return run_node(SACQActor, argv)


if __name__ == "__main__":
    sys.exit(main())
