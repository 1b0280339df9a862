"""stack_bridge / assembly_bridge: the sim bridge of a SAC-Q scene, in lockstep with its actor.

Runs the scene's env (``sim_bridge.sacq_scenes``: ``stack``, the box-stacking
``StackEnv``; ``assembly``, the gear-assembly ``AssemblyEnv``) and publishes, per step T of episode E (the
records of ``skillgraph.wire.sacq``): ``/sacq/observation`` (E, T); then waits for
``/sacq/action`` (E, T), executes it and publishes ``/sacq/rewards`` (E, T) -- one reward
per intention, with terminated/truncated -- and the next observation. Episode E starts
from seed ``seed + E``. After ``episodes`` episodes it prints a per-episode table, writes
``result_path`` (JSON) and exits 0.

A malformed action (bad layout, NaN, unknown index) or one for another step is logged,
counted and ignored: the bridge keeps waiting on its last good state. Without an action
for ``action_timeout_s`` it publishes the observation again (a lost message never
stalls the loop); the actor's second answer to it, and its answer to an episode's final
observation, are ``stale`` and harmless; any other
action for a step already taken is ``unexpected_actions``, a fault, and so is a second
publisher on ``/sacq/action`` (``ros_nodes.runtime.sources``).

    skillgraph-stack-bridge --ros-args -p episodes:=5 -p seed:=0
    skillgraph-assembly-bridge --ros-args -p episodes:=5 -p seed:=0
"""

from __future__ import annotations

import sys
import time

import numpy as np
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Image
from std_msgs.msg import Float64MultiArray

from msgs_py import cdr, convert, qos, sacq_msgs
from msgs_py import topics as T
from ros_nodes.runtime.graph_wait import StartupWait, recorder_listens
from ros_nodes.runtime.node_main import (
    Param,
    ParameterError,
    declare_params,
    finish_run,
    parse_cli,
    run_node,
    steady_timer,
)
from ros_nodes.runtime.sources import SourceWatch
from sim_bridge.sacq_scenes import scene as sacq_scene
from skillgraph.errors import SkillgraphError
from skillgraph.sacq.intentions import action_index

ACTION_DT_NS = round(1e9 / 15)  # SUBSTEPS_PER_ACTION (16) physics steps at 240 Hz

PARAMS = (
    Param("seed", 0, "episode E starts from seed + E"),
    Param("episodes", 10, "episodes to run before exiting"),
    Param("max_steps", 0, "actions per episode (truncated there); 0 = the scene's (stack 120, assembly 300)"),
    Param("wait_for_subscribers", 2, "publish nothing until /sacq/observation has this many subscribers "
          "(scheduler, actor, + recorder)"),
    Param("wait_for_recorder", False, "also wait until the recorder subscribes to every /sacq topic"),
    Param("action_timeout_s", 5.0, "republish the observation when no action came for this long"),
    Param("result_path", "", "also write the result JSON to this file"),
    Param("linger_s", 0.5, "seconds to stay up after the last episode"),
    Param("static_every", 0, "publish the static camera (/static_camera/image_raw) every N actions, for videos "
          "of a run; 0 = never (rendering costs more than a step)"),
)


class SacqBridge(Node):
    """The bridge of one scene; its node name is ``<scene>_bridge``."""

    scene_name = "stack"

    def __init__(self) -> None:
        super().__init__(f"{self.scene_name}_bridge")
        p = declare_params(self, PARAMS)
        if p["episodes"] < 1 or p["max_steps"] < 0:
            raise ParameterError("parameter 'episodes' must be >= 1 and 'max_steps' >= 0")
        if p["static_every"] < 0:
            raise ParameterError("parameter 'static_every' must be >= 0")
        self.p = p
        self.scene = sacq_scene(self.scene_name)
        self.env = self.scene.make_env(max_steps=p["max_steps"] or None)
        self.intentions = tuple(self.env.intentions)
        self.pub_obs = self.create_publisher(Float64MultiArray, T.relative(T.SACQ_OBSERVATION),
                                             qos.qos_for(T.SACQ_OBSERVATION))
        self.pub_rew = self.create_publisher(Float64MultiArray, T.relative(T.SACQ_REWARDS), qos.qos_for(T.SACQ_REWARDS))
        # Simulated time, for nodes and recorders on use_sim_time: 1/15 s per action, never reset.
        self.pub_clock = self.create_publisher(Clock, T.relative(T.CLOCK), qos.qos_for(T.CLOCK))
        self.pub_static = (self.create_publisher(Image, T.relative(T.STATIC_IMAGE), qos.qos_for(T.STATIC_IMAGE))
                           if p["static_every"] else None)
        self.sim_time_ns = 0
        self.create_subscription(Float64MultiArray, T.relative(T.SACQ_ACTION), self._on_action,
                                 qos.reader_qos(T.SACQ_ACTION))
        self.counters = {"steps": 0, "malformed": 0, "stale": 0, "unexpected_actions": 0, "republished": 0}
        self.sources = SourceWatch(self, (T.SACQ_ACTION,), self.counters)
        self._startup = StartupWait(self)
        # Steps whose observation may be answered beyond the one action taken: republished ones,
        # and each episode's final observation (the actor answers it; nobody takes that action).
        self._extra_answers: set[tuple[int, int]] = set()
        self.episode, self.step = 0, 0
        self.results: list[dict] = []
        self._fired = np.zeros(len(self.intentions), bool)
        self._obs: np.ndarray | None = None
        self._started = False
        self._done = False
        self._last_publish = time.monotonic()
        self.exit_code: int | None = None
        steady_timer(self, 0.05, self._tick)

    # -- start-up and watchdog ------------------------------------------------------------
    def _tick(self) -> None:
        if self._done:
            return
        if not self._started:
            have = self.pub_obs.get_subscription_count()
            if have < self.p["wait_for_subscribers"]:
                self._startup.waiting_for(f"{self.p['wait_for_subscribers']} subscribers of {T.SACQ_OBSERVATION} "
                                          f"({have} so far)")
                return
            if not self._startup.matched_or_wait():
                return
            # Every /sacq topic, the actor's and scheduler's too: a bag without the first actions
            # would lose whole episodes for a learner (their behaviour probabilities).
            wanted = T.SACQ_TOPICS + ((T.STATIC_IMAGE,) if self.pub_static is not None else ())
            if self.p["wait_for_recorder"] and not recorder_listens(self, wanted):
                self._startup.waiting_for("the recorder to subscribe to every /sacq topic")
                return
            self._started = True
            self.get_logger().info(f"starting {self.p['episodes']} {self.scene_name} episodes of "
                                   f"{self.env.max_steps} steps")
            self._reset()
            return
        waited = time.monotonic() - self._last_publish
        if waited > self.p["action_timeout_s"]:
            self.counters["republished"] += 1
            self._extra_answers.add((self.episode, self.step))
            self.get_logger().warning(f"no action for episode {self.episode} step {self.step} in {waited:.1f} s: "
                                      "observation published again")
            self._publish_obs()

    def _reset(self) -> None:
        obs, _ = self.env.reset(seed=self.p["seed"] + self.episode)
        self.step = 0
        self._fired[:] = False
        self._obs = obs
        self._publish_obs()

    def _publish_obs(self) -> None:
        self.pub_clock.publish(cdr.clock_cdr(self.sim_time_ns))
        if self.pub_static is not None and self.step % self.p["static_every"] == 0:
            self.pub_static.publish(convert.image_to_msg(self.env.world.static_image(), self.sim_time_ns,
                                                         "static_camera"))
        assert self._obs is not None  # published from the first reset on
        self.pub_obs.publish(sacq_msgs.observation_to_msg(self._obs, self.episode, self.step, self.sim_time_ns,
                                                          seed=self.p["seed"] + self.episode))
        self._last_publish = time.monotonic()

    # -- the loop -----------------------------------------------------------------------------
    def _on_action(self, msg: Float64MultiArray) -> None:
        if not self._started or self._done:
            return
        try:
            values, data = sacq_msgs.parse_record(msg, "action", 2)
            action = action_index(data[0])
        except SkillgraphError as exc:
            self.counters["malformed"] += 1
            self.get_logger().warning(f"malformed action ignored ({self.counters['malformed']} so far): {exc}")
            return
        key = (values["episode"], values["step"])
        if key != (self.episode, self.step):
            # The actor answers a republished observation again: that repeat is harmless. Any
            # other action for a step taken or not yet observed is a second source's.
            counter = "stale" if key in self._extra_answers else "unexpected_actions"
            self.counters[counter] += 1
            if counter == "unexpected_actions":
                self.get_logger().warning(f"action for episode {key[0]} step {key[1]} while at episode "
                                          f"{self.episode} step {self.step}, and never asked again: ignored "
                                          "(a second publisher?)", throttle_duration_sec=5.0)
            return
        obs, _, terminated, truncated, info = self.env.step(action)
        self.sim_time_ns += ACTION_DT_NS
        self.counters["steps"] += 1
        rewards = info["rewards"]
        self._fired |= rewards > 0
        self.pub_rew.publish(sacq_msgs.rewards_to_msg(rewards, self.episode, self.step, terminated, truncated,
                                                     self.sim_time_ns, self.intentions))
        self.step += 1
        self._obs = obs
        self._publish_obs()  # the final observation too: a learner's next_obs of the last step
        if terminated or truncated:
            self._extra_answers.add((self.episode, self.step))
            self._end_episode(bool(info["success"]), list(info.get("placed", [])))

    def _end_episode(self, success: bool, placed: list[str]) -> None:
        noun = self.scene.noun
        row = {"episode": self.episode, "seed": self.p["seed"] + self.episode, "steps": self.step,
               f"{noun}_at_end": success,
               **{f"{k}_fired": bool(f) for k, f in zip(self.intentions, self._fired, strict=True)}}
        if self.scene_name == "assembly":
            row["placed_at_end"] = placed
        self.results.append(row)
        fired = [k for k, f in zip(self.intentions, self._fired, strict=True) if f]
        self.get_logger().info(f"episode {self.episode}: {noun.upper() if success else 'not ' + noun} "
                               + (f"(placed: {placed})" if self.scene_name == "assembly" else f"(fired: {fired})"))
        self.episode += 1
        if self.episode < self.p["episodes"]:
            self._reset()
            return
        self._done = True
        result = {"scene": self.scene_name, "intentions": list(self.intentions), "episodes": self.results,
                  "counters": self.counters,
                  f"{self.scene_name}_success_rate": float(np.mean([r[f"{noun}_at_end"] for r in self.results]))}
        finish_run(self, result, self.p["result_path"], format_result(result), self.p["linger_s"])

    def destroy_node(self) -> bool:
        self.get_logger().info(f"{self.scene_name}_bridge stopping: {self.counters}")
        self.env.close()
        return super().destroy_node()


class AssemblyBridge(SacqBridge):
    scene_name = "assembly"


def format_result(result: dict) -> str:
    """The per-episode table a person reads at the end of a stacking or assembly run."""
    eps = result["episodes"]
    if result.get("scene") == "assembly":
        lines = [f"assembly: {sum(r['assembled_at_end'] for r in eps)}/{len(eps)} episodes assembled at the end",
                 f"{'ep':<4} {'seed':<8} {'assembled':<10} {'placed':<7} parts placed at the end"]
        for r in eps:
            lines.append(f"{r['episode']:<4} {r['seed']:<8} {'yes' if r['assembled_at_end'] else 'no':<10} "
                         f"{len(r['placed_at_end'])}/6     {' '.join(r['placed_at_end']) or '-'}")
        return "\n".join(lines)
    # Results written before the intentions were saved with them: the names from the columns.
    names = result.get("intentions") or ([k[:-len("_fired")] for k in eps[0] if k.endswith("_fired")] if eps else [])
    lines = [f"stacking: {sum(r['stacked_at_end'] for r in eps)}/{len(eps)} episodes stacked at the end",
             f"{'ep':<4} {'seed':<6} {'stacked':<8} " + " ".join(f"{k:<6}" for k in names)]
    for r in eps:
        lines.append(f"{r['episode']:<4} {r['seed']:<6} {'yes' if r['stacked_at_end'] else 'no':<8} "
                     + " ".join(f"{'x' if r[f'{k}_fired'] else '.':<6}" for k in names))
    return "\n".join(lines)


def main(args: list[str] | None = None, node_class: type[SacqBridge] = SacqBridge) -> int:
    argv = sys.argv if args is None else args
    parse_cli(argv, __doc__, PARAMS, prog=f"skillgraph-{node_class.scene_name}-bridge")
    return run_node(node_class, argv)


def main_assembly(args: list[str] | None = None) -> int:
    return main(args, AssemblyBridge)


if __name__ == "__main__":
    sys.exit(main())
