"""sim_bridge: the PyBullet tabletop on the graph.

Publishes, for every 30 Hz control step, ``/scene/joint_states``, ``/scene/lights``
(latched), ``/ee_pose``, ``/clock`` and ``/joint_states`` (what the loop waits on first);
the gripper camera every ``image_every`` steps and the static camera every
``static_every`` steps. All
stamps are simulated time (control steps x 1/30 s since the reset). Subscribes to
``/skill/pose_target`` and ``/gripper/command``.

Modes:
  lockstep  after publishing the state of step t, wait for the pose target stamped t
            (computed from that state), then step. A target that does not come within
            ``lockstep_timeout_s`` is replaced by the last good one (counted, logged), so
            a dead executor cannot hang the sim. Results do not depend on DDS timing.
  free      step at real_time_factor x 30 Hz with the latest target, whatever its stamp.

Hostile input. A target is checked before it may take a step: NaN/inf, a zero or
non-unit quaternion, or a ``frame_id`` other than the robot's base frame make it malformed
-- counted (``malformed_targets``), logged at a limited rate, and the step still waits for a
good target (after ``lockstep_timeout_s`` it holds the last good one, counted as a
timeout). A second target for a step already taken is a counted duplicate
(``duplicate_targets``), an answer to an older state a stale one. A second publisher on
``/skill/pose_target`` or ``/gripper/command`` is a foreign one
(``ros_nodes.runtime.sources``). Every fault ends up in the node's fault report, which
the launcher sums (``skillgraph.wire.faults``).

    skillgraph-sim-bridge --ros-args -p task:=ABCD -p seed:=3
    skillgraph-sim-bridge --ros-args -p mode:=free -p real_time_factor:=2.0
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np
from geometry_msgs.msg import PoseStamped
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Image, JointState
from std_msgs.msg import Float64, String

from msgs_py import cdr, convert, qos
from msgs_py import topics as T
from ros_nodes.runtime.graph_wait import StartupWait, nodes_listen, recorder_listens
from ros_nodes.runtime.node_main import Param, ParameterError, declare_params, parse_cli, run_node, steady_timer
from ros_nodes.runtime.sources import SourceWatch
from sim_bridge.robot.description import panda_urdf
from sim_bridge.robot.panda import JOINT_NAMES
from sim_bridge.tabletop.layout import CONTROL_DT_S, SCENE_JOINTS
from sim_bridge.tabletop.skill_rollout import reset_for
from sim_bridge.tabletop.skills import SSP_REGION, random_scene
from sim_bridge.tabletop.world import TabletopWorld
from skillgraph.errors import SkillgraphError
from skillgraph.seeding import check_seed, make_rng
from skillgraph.skill_ids import parse_task
from skillgraph.wire.faults import RejectLog
from skillgraph.wire.topics import BASE_FRAME

PARAMS = (
    Param("task", "", "task whose skills' preconditions the scene starts in (e.g. ABCD); empty: random scene"),
    Param("seed", 0, "seed of the start pose and scene (same seed + task = same start as skillgraph-eval)"),
    Param("mode", "lockstep", "lockstep (step when the command for the step arrived) or free (timer)"),
    Param("real_time_factor", 1.0, "free mode: control steps at this multiple of 30 Hz"),
    Param("lockstep_timeout_s", 10.0, "lockstep: wall seconds to wait for a step's command before holding the "
          "last target (a safety net for a dead executor: any timeout makes the run depend on timing)"),
    Param("image_every", 16, "publish the gripper camera every N control steps (0 = never)"),
    Param("static_every", 30, "publish the static camera every N control steps (0 = never)"),
    Param("gui", False, "open the PyBullet GUI (needs a display)"),
    Param("wait_for_subscribers", 0, "publish nothing until /ee_pose has this many subscribers (executor, "
          "refiner, recorder), so a recorder sees the very first state; 0 = start at once"),
    Param("wait_for_recorder", False, "also wait until the recorder subscribes to every topic this node publishes"),
    Param("recorder_include", [], "the recorder's include regexes: wait only for those topics (empty: all)"),
    Param("wait_for_nodes", [], "publish nothing until each of these nodes subscribes to /ee_pose (the launcher "
          "names the graph's nodes: a count would be filled by any viewer)"),
)


class SimBridge(Node):
    def __init__(self) -> None:
        super().__init__("sim_bridge")
        p = declare_params(self, PARAMS)
        if p["mode"] not in ("lockstep", "free"):
            raise ParameterError(f"parameter 'mode' must be 'lockstep' or 'free', got {p['mode']!r}")
        if p["real_time_factor"] <= 0 or p["lockstep_timeout_s"] <= 0:
            raise ParameterError("parameters 'real_time_factor' and 'lockstep_timeout_s' must be > 0")
        if p["image_every"] < 0 or p["static_every"] < 0:
            raise ParameterError("parameters 'image_every' and 'static_every' must be >= 0")
        self.p = p
        seed = check_seed(p["seed"], "parameter 'seed'")
        self.world = TabletopWorld(gui=p["gui"])
        if p["task"]:
            reset_for(self.world, parse_task(p["task"]), seed)
        else:
            rng = make_rng(seed)
            pos, quat = SSP_REGION.sample(rng)
            self.world.reset(pos, quat, scene=random_scene(rng))
        pos, quat = self.world.ee_pose()
        self._target = (pos, quat)  # last good target: hold the start pose
        self._gripper_m = 0.0
        self.counters = {"steps": 0, "malformed_targets": 0, "stale_targets": 0, "duplicate_targets": 0,
                         "timeouts": 0}
        self.rejects = RejectLog(self.get_logger().warning)
        self._last_stepped = -1  # stamp of the state whose target took the last step
        self._got_first_command = False
        self._published_at = time.monotonic()

        self.published: dict[str, int] = {}  # per topic, logged at shutdown (drop accounting)
        self.pub_clock = self.create_publisher(Clock, T.relative(T.CLOCK), qos.qos_for(T.CLOCK))
        self.pub_joints = self.create_publisher(JointState, T.relative(T.JOINT_STATES), qos.qos_for(T.JOINT_STATES))
        self.pub_ee = self.create_publisher(PoseStamped, T.relative(T.EE_POSE), qos.qos_for(T.EE_POSE))
        self.pub_scene = self.create_publisher(JointState, T.relative(T.SCENE_JOINTS), qos.qos_for(T.SCENE_JOINTS))
        self.pub_lights = self.create_publisher(JointState, T.relative(T.SCENE_LIGHTS), qos.qos_for(T.SCENE_LIGHTS))
        self.pub_image = self.create_publisher(Image, T.relative(T.GRIPPER_IMAGE), qos.qos_for(T.GRIPPER_IMAGE))
        self.pub_static = self.create_publisher(Image, T.relative(T.STATIC_IMAGE), qos.qos_for(T.STATIC_IMAGE))
        # Latched, once: with /joint_states what RViz/Foxglove (via robot_state_publisher) draw.
        self.pub_description = self.create_publisher(String, T.relative(T.ROBOT_DESCRIPTION),
                                                      qos.qos_for(T.ROBOT_DESCRIPTION))
        self.pub_description.publish(String(data=panda_urdf()))
        # Raw (CDR bytes, msgs_py.cdr) on the lockstep path: no message objects. The gripper
        # subscription comes first: when both commands of a step are waiting, the direct
        # spinner drains subscriptions in creation order, so the gripper value of step t
        # is set before the target of step t steps the sim.
        self.create_subscription(Float64, T.relative(T.GRIPPER_COMMAND), self._on_gripper,
                                 qos.reader_qos(T.GRIPPER_COMMAND), raw=True)
        self.create_subscription(PoseStamped, T.relative(T.POSE_TARGET), self._on_target,
                                 qos.reader_qos(T.POSE_TARGET), raw=True)
        self.sources = SourceWatch(self, (T.POSE_TARGET, T.GRIPPER_COMMAND), self.counters)
        self._contract_topics = (T.CLOCK, T.JOINT_STATES, T.EE_POSE, T.SCENE_JOINTS, T.SCENE_LIGHTS, T.GRIPPER_IMAGE,
                                 T.STATIC_IMAGE, T.ROBOT_DESCRIPTION)  # what it publishes, for the recorder wait
        if p["mode"] == "free":
            steady_timer(self, CONTROL_DT_S / p["real_time_factor"], self._free_tick)
        else:
            steady_timer(self, 0.05, self._lockstep_watchdog)
        self._started = p["wait_for_subscribers"] <= 0 and not p["wait_for_recorder"] and not p["wait_for_nodes"]
        if self._started:
            self.publish_state()
        else:
            self._startup = StartupWait(self)
            steady_timer(self, 0.05, self._wait_for_subscribers)
        self.get_logger().info(
            f"tabletop ready: {p['mode']} mode, task {p['task'] or '(random scene)'}, seed {seed}, "
            f"scene {self.world.scene_state().as_dict()}")

    # -- publishing ------------------------------------------------------------------------
    def publish_state(self) -> None:
        w = self.world
        t = w.sim_time_ns
        step = w.control_steps
        pos, quat = w.ee_pose()
        scene = w.scene_state()
        # What the loop waits on goes first: the scene (the sequencer judges it and answers
        # with /sequencer/progress, which the executor needs), then the pose (the executor,
        # the refiner), then the gripper image (the refiner, at macro-steps). The rest of
        # the step is published while they already work. Messages are CDR bytes built
        # directly (msgs_py.cdr): the same bytes, without rclpy message objects.
        self._publish(self.pub_scene, T.SCENE_JOINTS,
                      cdr.joint_state_cdr(SCENE_JOINTS, scene.joint_positions(), stamp_ns=t))
        # Every step, stamped: the sequencer pairs lights(t) with the joints of step t.
        self._publish(self.pub_lights, T.SCENE_LIGHTS,
                      cdr.joint_state_cdr(T.LIGHT_NAMES, [1.0 if scene.lightbulb else 0.0, 1.0 if scene.led else 0.0],
                                          stamp_ns=t))
        self._publish(self.pub_ee, T.EE_POSE, cdr.pose_cdr(pos, quat, t, BASE_FRAME))
        if self.p["image_every"] and step % self.p["image_every"] == 0:
            self._publish(self.pub_image, T.GRIPPER_IMAGE, convert.image_to_msg(w.gripper_image(), t, "gripper_camera"))
        self._publish(self.pub_clock, T.CLOCK, cdr.clock_cdr(t))
        q, dq, tau = w.joint_state()
        self._publish(self.pub_joints, T.JOINT_STATES, cdr.joint_state_cdr(JOINT_NAMES, q, dq, tau, stamp_ns=t))
        if self.p["static_every"] and step % self.p["static_every"] == 0:
            self._publish(self.pub_static, T.STATIC_IMAGE, convert.image_to_msg(w.static_image(), t, "static_camera"))
        self._published_at = time.monotonic()

    def _publish(self, pub, topic: str, msg) -> None:
        pub.publish(msg)
        self.published[topic] = self.published.get(topic, 0) + 1

    def _step(self, target_pos: np.ndarray, target_quat: np.ndarray) -> None:
        self._last_stepped = self.world.sim_time_ns
        try:
            self.world.step(target_pos, target_quat, self._gripper_m)
            self._target = (target_pos, target_quat)
        except SkillgraphError as exc:  # checked on arrival already; the world's own check is the last line
            self.counters["malformed_targets"] += 1
            self.rejects.warn("malformed target", f"pose target refused by the world ({exc}); holding the last "
                                                  "good target")
            self.world.step(*self._target, self._gripper_m)
        self.counters["steps"] += 1
        self.publish_state()

    # -- callbacks -------------------------------------------------------------------------
    def _on_target(self, data: bytes) -> None:
        # Checked before it may take the step: a bad target never uses up a step.
        try:
            stamp, frame, pos, quat = cdr.parse_pose_cdr(data)
            cdr.check_pose(pos, quat)
            if frame != BASE_FRAME:
                raise ValueError(f"frame_id {frame!r}, expected {BASE_FRAME!r}")
        except (ValueError, AttributeError, SkillgraphError) as exc:
            self.counters["malformed_targets"] += 1
            self.rejects.warn("malformed target", f"malformed pose target ignored ({exc}); "
                                                  f"{self.counters['malformed_targets']} so far")
            return
        self._got_first_command = True
        if self.p["mode"] == "free":
            self._pending = (pos, quat)
            return
        now = self.world.sim_time_ns
        if stamp == self._last_stepped:
            self.counters["duplicate_targets"] += 1  # this step was taken already: a second source
            self.rejects.warn("duplicate target", f"a second pose target for step stamp {stamp} ignored "
                                                  "(two publishers on the topic?)")
            return
        if stamp != now:
            self.counters["stale_targets"] += 1  # an answer to an older state (e.g. a republished one)
            return
        self._step(pos, quat)

    def _on_gripper(self, data: bytes) -> None:
        try:
            value = cdr.parse_float64_cdr(data)
            if not np.isfinite(value):
                raise ValueError(f"value {value!r}")
        except ValueError as exc:
            self.counters["malformed_targets"] += 1
            self.rejects.warn("malformed gripper", f"malformed gripper command ignored: {exc}")
            return
        self._gripper_m = value

    def _free_tick(self) -> None:
        if not self._started:
            return
        pending = getattr(self, "_pending", None)
        self._step(*(pending if pending is not None else self._target))

    def _wait_for_subscribers(self) -> None:
        if self._started:
            return
        if self.pub_ee.get_subscription_count() < self.p["wait_for_subscribers"]:
            self._startup.waiting_for(f"{self.p['wait_for_subscribers']} subscribers of {T.EE_POSE} "
                                      f"({self.pub_ee.get_subscription_count()} so far)")
            return
        if not nodes_listen(self, T.EE_POSE, self.p["wait_for_nodes"]):
            self._startup.waiting_for(f"the nodes {self.p['wait_for_nodes']} to subscribe to {T.EE_POSE}")
            return
        if self.p["wait_for_recorder"] and not recorder_listens(self, self._contract_topics,
                                                                include=self.p["recorder_include"]):
            self._startup.waiting_for("the recorder to subscribe to every topic")
            return
        if not self._startup.matched_or_wait():
            return
        self._started = True
        self.publish_state()

    def _lockstep_watchdog(self) -> None:
        if not self._started:
            return
        waited = time.monotonic() - self._published_at
        if not self._got_first_command:
            if waited > 0.5:  # nobody answered yet: say the state again for late joiners
                self.publish_state()
            return
        if waited > self.p["lockstep_timeout_s"]:
            self.counters["timeouts"] += 1
            self.get_logger().warning(
                f"no pose target for step {self.world.control_steps} within {self.p['lockstep_timeout_s']} s; "
                f"holding the last target ({self.counters['timeouts']} timeouts)")
            self._step(*self._target)

    def destroy_node(self) -> bool:
        self.get_logger().info(f"sim_bridge stopping: {self.counters}")
        self.get_logger().info("published " + json.dumps(self.published, sort_keys=True))
        self.world.close()
        return super().destroy_node()


def main(args: list[str] | None = None) -> int:
    argv = sys.argv if args is None else args
    parse_cli(argv, __doc__, PARAMS, prog="skillgraph-sim-bridge")
    return run_node(SimBridge, argv, direct=True)


if __name__ == "__main__":
    sys.exit(main())
