"""teleop: a person drives the arm with geometry_msgs/Twist and records demonstrations of a skill.

For every ``/ee_pose`` it publishes a ``/skill/pose_target`` (and the closed gripper's
``/gripper/command``): the commanded pose moved by the latest velocity command
(``skillgraph.teleop.TwistIntegrator``: base frame, m/s and rad/s, scaled to the limits, held
when older than ``stale_s``), through the executor's safety filter. Velocity commands on
``twist_topic`` count only from the node named by ``trusted_publisher``: each is taken with
its publisher's GID (``ros_nodes.runtime.sender_take``) and any other sender's is refused,
counted (``teleop_refused``) and named in the log and the result; a malformed pose or Twist is
counted (``malformed_inputs``), a second publisher of poses is a foreign one (untrusted run).

The episodes are goals of the sequencer's ``execute_task`` (``skillgraph teleop`` runs it as a
skill server): goal i resets the world to ``seed + i`` and judges ``skill`` there, so the bag's
``/skill/active`` marks each demonstration and ``skillgraph-fit --skill`` splits them; the
result (one outcome per episode) goes to ``result_path``, and the node exits.

    skillgraph-teleop --ros-args -p skill:=D -p trusted_publisher:=/joy_teleop -p episodes:=5
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from typing import Any

from geometry_msgs.msg import PoseStamped, Twist
from rclpy.action import ActionClient
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from skillgraph_interfaces.action import ExecuteTask
from std_msgs.msg import Float64

from msgs_py import cdr, qos
from msgs_py import topics as T
from ros_nodes.runtime.node_main import (
    ParameterError,
    finish_run,
    param,
    params_of,
    parse_cli,
    read_params,
    run_node,
    steady_timer,
)
from ros_nodes.runtime.publishers import CountingPublishers
from ros_nodes.runtime.sender_take import SenderTake
from ros_nodes.runtime.sources import SourceWatch
from ros_nodes.runtime.task_server import ACTION
from sim_bridge.robot.timing import CONTROL_DT_S
from skillgraph import teleop
from skillgraph.errors import SkillgraphError
from skillgraph.safety import LIMIT_COUNTERS, SafetyFilter
from skillgraph.skill_ids import canonical_skill_id
from skillgraph.wire.faults import RejectLog
from skillgraph.wire.topics import BASE_FRAME

TWIST_TOPIC = "/teleop/cmd_vel"


@dataclass(frozen=True)
class Params:
    skill: str = param("", "the skill demonstrated, e.g. D")
    trusted_publisher: str = param("", "the node (/ns/name) whose Twists drive the arm; all others are refused")
    twist_topic: str = param(TWIST_TOPIC, "geometry_msgs/Twist velocity commands (base frame, m/s, rad/s)")
    episodes: int = param(5, "demonstrations to record", at_least=1)
    seed: int = param(0, "world seed of the first episode; episode i uses seed + i", at_least=0)
    max_linear_m_s: float = param(teleop.TeleopLimits.max_linear_m_s, "linear speed limit (m/s)", above=0)
    max_angular_rad_s: float = param(teleop.TeleopLimits.max_angular_rad_s, "angular speed limit (rad/s)", above=0)
    stale_s: float = param(teleop.TeleopLimits.stale_s, "hold when the last trusted Twist is older (s)", above=0)
    result_path: str = param("", "write the episodes' outcomes as JSON here")
    pause_s: float = param(1.0, "seconds the arm holds between episodes", above=0)
    linger_s: float = param(0.5, "seconds to keep publishing after the last episode", at_least=0)


PARAMS = params_of(Params)


class Teleop(Node):
    def __init__(self) -> None:
        super().__init__("teleop")
        self.p = p = read_params(self, Params)
        if not p.skill:
            raise ParameterError("parameter 'skill': name the skill to demonstrate, e.g. skill:=D")
        try:
            self.skill = canonical_skill_id(p.skill)
            limits = teleop.TeleopLimits(p.max_linear_m_s, p.max_angular_rad_s, stale_s=p.stale_s)
            self.twists = SenderTake.create(self, "twist_in", Twist, p.twist_topic, TWIST_QOS)
            self.counters = {"steps": 0, "malformed_inputs": 0, "teleop_accepted": 0, "teleop_refused": 0,
                             "teleop_stale_holds": 0, "teleop_scaled": 0, **dict.fromkeys(LIMIT_COUNTERS, 0)}
            self.trust = teleop.SenderFilter(p.trusted_publisher, self.twists.publisher_node, self.counters)
        except SkillgraphError as exc:
            raise ParameterError(str(exc)) from exc
        self.exit_code: int | None = None
        self.integrator = teleop.TwistIntegrator(limits, counters=self.counters)
        self.safety = SafetyFilter(counters=self.counters)
        self.session = teleop.TeleopEpisodes(self.skill, p.episodes, p.seed)
        self.command: teleop.TwistCommand | None = None
        self.rejects = RejectLog(self.get_logger().warning)
        self.pubs = CountingPublishers(self, {T.POSE_TARGET: PoseStamped, T.GRIPPER_COMMAND: Float64}, zeros=True)
        self.create_subscription(PoseStamped, T.relative(T.EE_POSE), self._on_pose, qos.reader_qos(T.EE_POSE), raw=True)
        self.sources = SourceWatch(self, (T.EE_POSE,), self.counters)  # no executor here to watch the poses
        self.tasks, self._waited = ActionClient(self, ExecuteTask, ACTION), 0
        self._goal_timer = self._pause = steady_timer(self, 0.1, self._first_goal)
        self.get_logger().info(f"teleop of {self.skill}: {p.episodes} episode(s) from seed {p.seed}; Twist on "
                               f"{self.twists.subscription.topic_name} trusted from {self.trust.trusted_node} only")

    def _on_pose(self, data: bytes) -> None:
        try:
            stamp, pos, quat = cdr.parse_pose_in(data, BASE_FRAME)
        except (ValueError, SkillgraphError) as exc:
            return self.rejects.count(self.counters, "malformed_inputs", "malformed pose", f"malformed pose: {exc}")
        now = self.get_clock().now().nanoseconds
        self._take_twists(now)
        target, turn = self.integrator.step(self.command, now, CONTROL_DT_S, pos, quat)
        target = self.safety.filter(pos, target, stamp)
        if self.counters["steps"] % 30 == 0:  # the sim applies the gripper before the target
            self.pubs.publish(T.GRIPPER_COMMAND, cdr.float64_cdr(0.0))
        self.pubs.publish(T.POSE_TARGET, cdr.pose_cdr(target, turn, stamp, BASE_FRAME))
        self.counters["steps"] += 1

    def _take_twists(self, now_ns: int) -> None:
        for data, gid in self.twists.take():
            if not self.trust.accept(gid):  # counted there
                self.rejects.warn("refused twist", f"velocity command from {self.trust.last_refused} refused: "
                                                   f"only {self.trust.trusted_node} drives the arm")
                continue
            try:
                msg = deserialize_message(data, Twist)
                lin, ang = msg.linear, msg.angular
                self.command = teleop.twist_command((lin.x, lin.y, lin.z), (ang.x, ang.y, ang.z), now_ns)
            except Exception as exc:  # noqa: BLE001 - any bad message is counted, never a step's command
                self.rejects.count(self.counters, "malformed_inputs", "malformed twist",
                                   f"malformed velocity command ignored: {exc}")

    def _first_goal(self) -> None:
        """The first episode starts once the sequencer serves and the trusted publisher is there."""
        if not self.tasks.server_is_ready():
            return
        if self.trust.trusted_node not in self.twists.publisher_nodes():
            self._waited += 1
            if self._waited % 50 == 1:  # every 5 s
                self.get_logger().info(f"waiting for {self.trust.trusted_node} on {self.p.twist_topic}")
            return
        self._goal_timer.cancel()
        self._send_goal()

    def _next_goal(self) -> None:
        self._pause.cancel()
        self._send_goal()

    def _send_goal(self) -> None:
        seed = self.session.next_seed
        self.get_logger().info(f"episode {len(self.session.outcomes) + 1}/{self.p.episodes}: {self.skill}, seed {seed}")
        goal = ExecuteTask.Goal(skills=[self.skill], task=self.skill, seed=seed)
        self.tasks.send_goal_async(goal).add_done_callback(self._accepted)

    def _accepted(self, future: Any) -> None:
        handle = future.result()
        if not handle.accepted:
            self._episode_end(False, 0, "the sequencer rejected the goal (its log says why)")
            return
        handle.get_result_async().add_done_callback(self._episode_result)

    def _episode_result(self, future: Any) -> None:
        result = future.result().result
        outcome = result.outcomes[0] if result.outcomes else None
        self._episode_end(bool(outcome and outcome.success), int(outcome.steps) if outcome else 0, result.message)

    def _episode_end(self, success: bool, steps: int, message: str) -> None:
        self.session.ended(success, steps, "" if success else message)
        self.get_logger().info(f"episode {len(self.session.outcomes)}: {'success' if success else 'FAILED'} "
                               f"after {steps} steps")
        if not self.session.done:
            # A pause with no skill active between episodes: the bag's /skill/active then has a
            # gap between them (back to back, two episodes' stretches could meet and merge).
            self._pause = steady_timer(self, self.p.pause_s, self._next_goal)
            return
        result = self.session.result(self.counters, self.trust.refused_from)
        finish_run(self, result, self.p.result_path, teleop.format_episodes(result), self.p.linger_s)

    def destroy_node(self) -> bool:
        self.get_logger().info(self.pubs.log_line())
        self.get_logger().info(f"teleop stopping: {self.counters}")
        self.twists.close()
        return super().destroy_node()


# Best effort takes both: Foxglove's teleop panel and joystick drivers publish reliable or not.
TWIST_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)


def main(args: list[str] | None = None) -> int:
    argv = sys.argv if args is None else args
    parse_cli(argv, __doc__, PARAMS, prog="skillgraph-teleop")
    return run_node(Teleop, argv)  # an action client: the executor every spin


if __name__ == "__main__":
    sys.exit(main())
