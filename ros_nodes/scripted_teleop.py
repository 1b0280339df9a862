"""skillgraph-scripted-teleop: a scripted person at the joystick, driving a teleop session by Twist.

    skillgraph teleop --skill D --trusted-publisher /scripted_person --record &
    skillgraph-scripted-teleop --skill D --domain-id N      # N: the domain the session printed

It watches what a person at a screen sees -- the arm's pose, the commanded target, the scene
and which skill the session asks for -- and, for each episode, follows the project's scripted
expert for that skill (``sim_bridge.tabletop.experts``) by sending the velocity that takes the
commanded target to the expert's next one in one control step. ``--name`` is its node name:
what ``skillgraph teleop --trusted-publisher`` names. ``--intruder`` instead sends a wild
velocity 50 times a second, whatever it sees: a stranger on the domain.
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np
import rclpy
from geometry_msgs.msg import PoseStamped, Twist
from rclpy.executors import ExternalShutdownException
from rclpy.qos import QoSProfile
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from msgs_py import qos
from msgs_py import topics as T
from ros_nodes.runtime.domains import client_domain
from sim_bridge.robot.timing import CONTROL_DT_S
from sim_bridge.tabletop.experts import ScriptedExpert
from sim_bridge.tabletop.scene_state import scene_from_arrays
from skillgraph.seeding import make_rng
from skillgraph.skills.manifold import log_map, multiply

TWIST = "/teleop/cmd_vel"
GAIN = 0.2


def _turn(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The base-frame rotation vector taking ``a`` to ``b``: 2 log(b a^-1)."""
    inverse = a * np.array([-1.0, -1.0, -1.0, 1.0])
    return 2.0 * log_map(np.array([0.0, 0.0, 0.0, 1.0]), multiply(b, inverse))


def _xyz(p) -> np.ndarray:
    return np.array([p.x, p.y, p.z])


def _xyzw(q) -> np.ndarray:
    return np.array([q.x, q.y, q.z, q.w])


class Person:
    def __init__(self, node, skill: str, seed: int) -> None:
        self.node, self.skill, self.rng = node, skill, make_rng(seed)
        self.pub = node.create_publisher(Twist, TWIST, QoSProfile(depth=10))
        self.expert: ScriptedExpert | None = None
        self.commanded: tuple[np.ndarray, np.ndarray] | None = None
        self.last_goal: tuple[np.ndarray, np.ndarray] | None = None
        self.joints: tuple[list[str], np.ndarray] | None = None
        self.lights: dict[str, bool] = {}
        self.active = ""
        node.create_subscription(PoseStamped, T.EE_POSE, self.on_pose, qos.reader_qos(T.EE_POSE))
        node.create_subscription(PoseStamped, T.POSE_TARGET, self.on_target, qos.reader_qos(T.POSE_TARGET))
        node.create_subscription(String, T.SKILL_ACTIVE, self.on_active, qos.reader_qos(T.SKILL_ACTIVE))
        node.create_subscription(JointState, T.SCENE_JOINTS, self.on_joints, qos.reader_qos(T.SCENE_JOINTS))
        node.create_subscription(JointState, T.SCENE_LIGHTS, self.on_lights, qos.reader_qos(T.SCENE_LIGHTS))

    def on_joints(self, msg: JointState) -> None:
        self.joints = (list(msg.name), np.asarray(msg.position))

    def on_lights(self, msg: JointState) -> None:
        self.lights = {n: bool(v > 0.5) for n, v in zip(msg.name, msg.position, strict=True)}

    def on_target(self, msg: PoseStamped) -> None:
        self.commanded = (_xyz(msg.pose.position), _xyzw(msg.pose.orientation))

    def on_active(self, msg: String) -> None:
        self.active = msg.data
        self.expert = None  # a new episode: plan afresh from the pose and scene seen next

    def on_pose(self, msg: PoseStamped) -> None:
        pos, quat = _xyz(msg.pose.position), _xyzw(msg.pose.orientation)
        twist = Twist()
        if self.active == self.skill and self.joints is not None:
            if self.expert is None:
                scene = scene_from_arrays(*self.joints, self.lights)
                self.expert = ScriptedExpert(self.skill, scene, self.rng, pos, quat)
                self.commanded = self.last_goal = None
            goal_pos, goal_quat, _ = self.expert.act(pos)
            last_pos, last_quat = self.last_goal or (pos, quat)
            self.last_goal = (goal_pos, goal_quat)
            cmd_pos, cmd_quat = self.commanded or (pos, quat)
            # The expert's own velocity, and a fifth of the gap to the target seen: the command it
            # answers arrives a step late, and a full correction would then overshoot.
            v = (goal_pos - last_pos + GAIN * (goal_pos - cmd_pos)) / CONTROL_DT_S
            w = (_turn(last_quat, goal_quat) + GAIN * _turn(cmd_quat, goal_quat)) / CONTROL_DT_S
            twist.linear.x, twist.linear.y, twist.linear.z = (float(x) for x in v)
            twist.angular.x, twist.angular.y, twist.angular.z = (float(x) for x in w)
        self.pub.publish(twist)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--skill", default="D", help="the skill whose scripted expert it follows (default D)")
    ap.add_argument("--name", default="scripted_person", help="its node name: what --trusted-publisher names")
    ap.add_argument("--seed", type=int, default=0, help="seed of the expert's noise (default 0)")
    ap.add_argument("--intruder", action="store_true", help="send a wild velocity at 50 Hz instead (a stranger)")
    ap.add_argument("--domain-id", type=int, default=None, help="the session's ROS domain (default: ROS_DOMAIN_ID)")
    args = ap.parse_args(argv)
    os.environ["ROS_DOMAIN_ID"] = str(client_domain(args.domain_id))  # with the graph's discovery: before init
    rclpy.init()
    node = rclpy.create_node(args.name)
    if args.intruder:
        pub = node.create_publisher(Twist, TWIST, QoSProfile(depth=10))
        wild = Twist()
        wild.linear.z, wild.angular.x = 3.0, 4.0
        node.create_timer(0.02, lambda: pub.publish(wild))
    else:
        Person(node, args.skill, args.seed)
    print("ready", flush=True)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
