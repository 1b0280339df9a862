"""stack_bridge / assembly_bridge: the sim bridge of a SAC-Q scene, in lockstep with its actor.

Runs the scene's env (``sim_bridge.sacq_scenes``: ``stack``, the box-stacking ``StackEnv``;
``assembly``, the gear-assembly ``AssemblyEnv``) and publishes, per step T of episode E (the
records of ``skillgraph.wire.sacq``): ``/sacq/observation`` (E, T); then waits for
``/sacq/action`` (E, T), executes it and publishes ``/sacq/rewards`` (E, T) -- one reward per
intention, with terminated/truncated -- and the next observation. Episode E starts from seed
``seed + E``. The records are the typed ``skillgraph_interfaces/msg/Sacq*`` messages, each
stamped with the simulated time (1/15 s per action, also on ``/clock``). After ``episodes``
episodes it prints a per-episode table, writes ``result_path`` (JSON) and exits 0.

A malformed action (NaN probability, bad stamp, unknown index) or one for another step is logged, counted
and ignored: the bridge keeps waiting on its last good state. Without an action for
``action_timeout_s`` it publishes the observation again (a lost message never stalls the loop);
the actor's second answer to it, and its answer to an episode's final observation, are
``stale`` and harmless; any other action for a step already taken is ``unexpected_actions``, a
fault, and so is a second publisher on ``/sacq/action`` (``ros_nodes.runtime.sources``). The
episode bookkeeping and the result table are the core's (``skillgraph.wire.sacq_episodes``).

    skillgraph-stack-bridge --ros-args -p episodes:=5 -p seed:=0
    skillgraph-assembly-bridge --ros-args -p episodes:=5 -p seed:=0
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass

import numpy as np
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Image
from skillgraph_interfaces.msg import SacqAction, SacqObservation, SacqRewards

from msgs_py import cdr, convert, qos, sacq_msgs
from msgs_py import topics as T
from ros_nodes.runtime.graph_wait import StartupGate
from ros_nodes.runtime.lifecycle import ManagedNode
from ros_nodes.runtime.node_main import finish_run, param, params_of, parse_cli, read_params, run_node, steady_timer
from ros_nodes.runtime.sources import SourceWatch
from sim_bridge.sacq_scenes import scene as sacq_scene
from skillgraph.errors import SkillgraphError
from skillgraph.wire.intentions import action_index
from skillgraph.wire.sacq_episodes import SacqEpisodes, format_result

__all__ = ["AssemblyBridge", "SacqBridge", "format_result", "main", "main_assembly"]

ACTION_DT_NS = round(1e9 / 15)  # SUBSTEPS_PER_ACTION (16) physics steps at 240 Hz

@dataclass(frozen=True)
class Params:
    seed: int = param(0, "episode E starts from seed + E")
    episodes: int = param(10, "episodes to run before exiting", at_least=1)
    max_steps: int = param(0, "actions per episode (truncated there); 0 = the scene's (stack 120, assembly 300)",
                           at_least=0)
    wait_for_subscribers: int = param(2, "publish nothing until /sacq/observation has this many subscribers "
                                      "(scheduler, actor, + recorder)")
    wait_for_recorder: bool = param(False, "also wait until the recorder subscribes to every /sacq topic")
    action_timeout_s: float = param(5.0, "republish the observation when no action came for this long")
    result_path: str = param("", "also write the result JSON to this file")
    linger_s: float = param(0.5, "seconds to stay up after the last episode")
    static_every: int = param(0, "publish the static camera (/static_camera/image_raw) every N actions, for "
                              "videos of a run; 0 = never (rendering costs more than a step)", at_least=0)


PARAMS = params_of(Params)


class SacqBridge(ManagedNode):
    """The bridge of one scene; its node name is ``<scene>_bridge``."""

    scene_name = "stack"

    def __init__(self) -> None:
        super().__init__(f"{self.scene_name}_bridge")

    def configure(self) -> None:
        self.p = p = read_params(self, Params)
        self.scene = sacq_scene(self.scene_name)
        self.env = self.scene.make_env(max_steps=p.max_steps or None)
        self.intentions = tuple(self.env.intentions)
        self.episodes = SacqEpisodes(self.scene_name, self.scene.noun, self.intentions, p.seed, p.episodes)
        self.counters = self.episodes.counters  # the fault report's (SourceWatch adds foreign_publishers)
        self._obs: np.ndarray | None = None
        self._done = False
        self.exit_code: int | None = None
        self.sim_time_ns = 0  # simulated time, 1/15 s per action, never reset

    def activate(self) -> None:
        p = self.p
        self.pub_obs = self.create_publisher(SacqObservation, T.relative(T.SACQ_OBSERVATION),
                                             qos.qos_for(T.SACQ_OBSERVATION))
        self.pub_rew = self.create_publisher(SacqRewards, T.relative(T.SACQ_REWARDS), qos.qos_for(T.SACQ_REWARDS))
        # Simulated time, for nodes and recorders on use_sim_time: 1/15 s per action, never reset.
        self.pub_clock = self.create_publisher(Clock, T.relative(T.CLOCK), qos.qos_for(T.CLOCK))
        self.pub_static = (self.create_publisher(Image, T.relative(T.STATIC_IMAGE), qos.qos_for(T.STATIC_IMAGE))
                           if p.static_every else None)
        self.create_subscription(SacqAction, T.relative(T.SACQ_ACTION), self._on_action,
                                 qos.reader_qos(T.SACQ_ACTION))
        self.sources = SourceWatch(self, (T.SACQ_ACTION,), self.counters)
        # Every /sacq topic, the actor's and scheduler's too: a bag without the first actions
        # would lose whole episodes for a learner (their behaviour probabilities).
        wanted = T.SACQ_TOPICS + ((T.STATIC_IMAGE,) if self.pub_static is not None else ())
        self._gate = StartupGate(self, self.pub_obs, T.SACQ_OBSERVATION, p.wait_for_subscribers,
                                 recorder_topics=wanted if p.wait_for_recorder else None,
                                 recorder_what="every /sacq topic")
        self._last_publish = time.monotonic()
        steady_timer(self, 0.05, self._tick)

    # -- start-up and watchdog ------------------------------------------------------------
    def _tick(self) -> None:
        if self._done:
            return
        if not self._gate.opened:
            if self._gate.ready():
                self.get_logger().info(f"starting {self.p.episodes} {self.scene_name} episodes of "
                                       f"{self.env.max_steps} steps")
                self._reset()
            return
        waited = time.monotonic() - self._last_publish
        if waited > self.p.action_timeout_s:
            self.episodes.republished()
            self.get_logger().warning(f"no action for episode {self.episodes.episode} step {self.episodes.step} in "
                                      f"{waited:.1f} s: observation published again")
            self._publish_obs()

    def _reset(self) -> None:
        self._obs, _ = self.env.reset(seed=self.episodes.seed)
        self.episodes.start()
        self._publish_obs()

    def _publish_obs(self) -> None:
        self.pub_clock.publish(cdr.clock_cdr(self.sim_time_ns))
        if self.pub_static is not None and self.episodes.step % self.p.static_every == 0:
            self.pub_static.publish(convert.image_to_msg(self.env.world.static_image(), self.sim_time_ns,
                                                         "static_camera"))
        assert self._obs is not None  # published from the first reset on
        self.pub_obs.publish(sacq_msgs.observation_to_msg(self._obs, self.episodes.episode, self.episodes.step,
                                                          self.sim_time_ns, seed=self.episodes.seed))
        self._last_publish = time.monotonic()

    # -- the loop -----------------------------------------------------------------------------
    def _on_action(self, msg: SacqAction) -> None:
        if not self._gate.opened or self._done:
            return
        try:
            values, data = sacq_msgs.parse_record(msg, "action", 2)
            action = action_index(data[0])
        except SkillgraphError as exc:
            self.counters["malformed"] += 1
            self.get_logger().warning(f"malformed action ignored ({self.counters['malformed']} so far): {exc}")
            return
        ep = self.episodes
        verdict = ep.judge(values["episode"], values["step"])  # None: the action asked for
        if verdict == "unexpected_actions":
            self.get_logger().warning(f"action for episode {values['episode']} step {values['step']} while at "
                                      f"episode {ep.episode} step {ep.step}, and never asked again: ignored "
                                      "(a second publisher?)", throttle_duration_sec=5.0)
        if verdict is not None:
            return
        self._obs, _, terminated, truncated, info = self.env.step(action)
        self.sim_time_ns += ACTION_DT_NS
        self.pub_rew.publish(sacq_msgs.rewards_to_msg(info["rewards"], ep.episode, ep.step, terminated, truncated,
                                                     self.sim_time_ns, self.intentions))
        ep.stepped(info["rewards"])
        self._publish_obs()  # the final observation too: a learner's next_obs of the last step
        if not (terminated or truncated):
            return
        self.get_logger().info(ep.end(bool(info["success"]), list(info.get("placed", []))))
        if not ep.done:
            self._reset()
            return
        self._done = True
        result = ep.result()
        finish_run(self, result, self.p.result_path, format_result(result), self.p.linger_s)

    def release(self) -> None:
        self.get_logger().info(f"{self.scene_name}_bridge stopping: {self.counters}")
        self.env.close()


class AssemblyBridge(SacqBridge):
    scene_name = "assembly"


def main(args: list[str] | None = None, node_class: type[SacqBridge] = SacqBridge) -> int:
    argv = sys.argv if args is None else args
    parse_cli(argv, __doc__, PARAMS, prog=f"skillgraph-{node_class.scene_name}-bridge")
    return run_node(node_class, argv)


def main_assembly(args: list[str] | None = None) -> int:
    return main(args, AssemblyBridge)


if __name__ == "__main__":
    sys.exit(main())
