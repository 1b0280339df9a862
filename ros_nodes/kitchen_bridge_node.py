"""kitchen_bridge: Gymnasium-Robotics' Franka Kitchen (MuJoCo) on the graph, with the tabletop bridge's contract.

Publishes, for every 12.5 Hz control step, ``/scene/joint_states`` (the object joints:
``sim_bridge.kitchen.scene.OBJECT_JOINTS``), ``/scene/lights`` (one flag per subtask: the env's
own completion test of the step's state), ``/ee_pose`` (the ``end_effector`` site in the base
frame), ``/clock``, ``/joint_states`` (the nine robot joints), ``/tf``; the static camera every
``static_every`` steps and the gripper camera (a free camera on the hand, its optical frame on
``/tf`` with each image: what the SAC-N-GMM refiner sees) every ``image_every``, each with its
CameraInfo; ``/robot_description`` (read off the env's MJCF: ``sim_bridge.kitchen.description``)
and ``/tf_static`` once, latched. Subscribes to
``/skill/pose_target`` and ``/gripper/command``: the world's controller turns each pose target into
the env's joint-velocity action (``sim_bridge.kitchen.world``). Stamps are simulated time (control
steps x 80 ms since the reset). Modes, the start-up wait and the handling of hostile commands are
the tabletop bridge's (``ros_nodes.runtime.stepped_bridge``, ``skillgraph.sim_stepper``). Managed
(``ros_nodes.runtime.lifecycle``).

    skillgraph-kitchen-bridge --ros-args -p seed:=3 -p mode:=free
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass

from geometry_msgs.msg import PoseStamped
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Image, JointState

from msgs_py import cdr
from msgs_py import topics as T
from msgs_py.frames_cdr import CameraInfoPacker
from ros_nodes.runtime.frames import FRAME_TOPICS, CameraFeed, SimFrames
from ros_nodes.runtime.lifecycle import ManagedNode
from ros_nodes.runtime.node_main import param, params_of, parse_cli, read_params, run_node
from ros_nodes.runtime.publishers import CountingPublishers
from ros_nodes.runtime.stepped_bridge import SteppedBridge
from sim_bridge.kitchen import frames as kf
from sim_bridge.kitchen.description import JOINT_NAMES, kitchen_urdf
from sim_bridge.kitchen.scene import CONTROL_DT_S, FLAG_NAMES, OBJECT_JOINTS
from sim_bridge.kitchen.world import ARM_START_RANGE_RAD, GRIPPER_SIZE, STATIC_SIZE, KitchenWorld
from skillgraph.seeding import check_seed
from skillgraph.sim_stepper import SimStepper
from skillgraph.wire.faults import RejectLog
from skillgraph.wire.topics import BASE_FRAME, GRIPPER_CAMERA_FRAME, STATIC_CAMERA_FRAME


@dataclass(frozen=True)
class Params:
    seed: int = param(0, "seed of the env's reset and of the arm's random start")
    arm_range_rad: float = param(ARM_START_RANGE_RAD, "each arm joint starts uniformly within this of the env's "
                                                      "initial pose (rad)", at_least=0)
    mode: str = param("lockstep", "lockstep (step when the command for the step arrived) or free (timer)",
                      one_of=("lockstep", "free"))
    real_time_factor: float = param(1.0, "free mode: control steps at this multiple of 12.5 Hz", above=0)
    lockstep_timeout_s: float = param(10.0, "lockstep: wall seconds to wait for a step's command before holding "
                                      "the last target", above=0)
    static_every: int = param(10, "publish the static camera every N control steps (0 = never)", at_least=0)
    image_every: int = param(0, "publish the gripper camera every N control steps (0 = never; a SAC-N-GMM "
                                "refiner needs 1)", at_least=0)
    wait_for_subscribers: int = param(0, "publish nothing until /ee_pose has this many subscribers; 0 = at once")
    wait_for_recorder: bool = param(False, "also wait until the recorder subscribes to every topic this node publishes")
    recorder_include: list[str] = param([], "the recorder's include regexes: wait only for those topics (empty: all)")
    wait_for_nodes: list[str] = param([], "publish nothing until each of these nodes subscribes to /ee_pose")


PARAMS = params_of(Params)
PUBLISHED = {T.CLOCK: Clock, T.JOINT_STATES: JointState, T.EE_POSE: PoseStamped, T.SCENE_JOINTS: JointState,
             T.SCENE_LIGHTS: JointState, T.STATIC_IMAGE: Image, T.GRIPPER_IMAGE: Image, **FRAME_TOPICS}


class KitchenBridge(SteppedBridge, ManagedNode, name="kitchen_bridge"):
    def configure(self) -> None:
        self.p = p = read_params(self, Params)
        seed = check_seed(p.seed, "parameter 'seed'")
        self.world = KitchenWorld(*STATIC_SIZE)
        self.world.reset(seed, p.arm_range_rad)
        self.rejects = RejectLog(self.get_logger().warning)
        # The kitchen's skills command the gripper every step: a step waits for both commands.
        self.stepper = SimStepper(self.world, self.world.ee_pose(), self.rejects, free=p.mode == "free",
                                  timeout_s=p.lockstep_timeout_s, log=self.get_logger().warning, pair_gripper=True)
        self.stepper.gripper_m = self.world.gripper_opening_m()  # held as it is until commanded
        self.counters = self.stepper.counters
        self.get_logger().info(f"kitchen: {p.mode} mode, seed {seed}, arm start within {p.arm_range_rad} rad")

    def activate(self) -> None:
        p = self.p
        self.pubs = CountingPublishers(self, PUBLISHED)
        w = self.world
        camera = kf.world_to_base(w.base_pose_world(), *w.static_camera_pose_world())
        feeds = [CameraFeed(T.STATIC_IMAGE, T.STATIC_CAMERA_INFO, STATIC_CAMERA_FRAME, p.static_every, w.static_image,
                            _pinhole(STATIC_CAMERA_FRAME, STATIC_SIZE, w.static_fovy_deg)),
                 CameraFeed(T.GRIPPER_IMAGE, T.GRIPPER_CAMERA_INFO, GRIPPER_CAMERA_FRAME, p.image_every,
                            w.gripper_image, _pinhole(GRIPPER_CAMERA_FRAME, GRIPPER_SIZE, w.static_fovy_deg),
                            lambda: kf.world_to_base(w.base_pose_world(), *w.gripper_camera_pose_world()))]
        self.frames = SimFrames(self.pubs, w.sim_time_ns, kitchen_urdf(w.model, camera), JOINT_NAMES, feeds)
        self.take_commands(tuple(PUBLISHED))
        self.start_stepping(CONTROL_DT_S)

    def publish_state(self) -> None:
        w, t, step = self.world, self.world.sim_time_ns, self.world.control_steps
        publish = self.pubs.publish
        # What the loop waits on first: the scene (the sequencer), then the pose (the executor).
        publish(T.SCENE_JOINTS, cdr.joint_state_cdr(OBJECT_JOINTS, w.object_joints(), stamp_ns=t))
        publish(T.SCENE_LIGHTS, cdr.joint_state_cdr(FLAG_NAMES, [1.0 if f else 0.0 for f in w.flags()], stamp_ns=t))
        ee_pos, ee_quat = w.ee_pose()
        publish(T.EE_POSE, cdr.pose_cdr(ee_pos, ee_quat, t, BASE_FRAME))
        publish(T.CLOCK, cdr.clock_cdr(t))
        q, dq = w.arm_joints()
        publish(T.JOINT_STATES, cdr.joint_state_cdr(JOINT_NAMES, q, dq, stamp_ns=t))
        self.frames.image(T.STATIC_IMAGE, step, t)
        self.frames.image(T.GRIPPER_IMAGE, step, t)
        self.frames.tf(t, q)
        self.stepper.published()

    def release(self) -> None:
        self.get_logger().info(f"kitchen_bridge stopping: {self.counters}; " + (
            self.pubs.log_line() if hasattr(self, "pubs") else "never active"))
        self.world.close()


def _pinhole(frame: str, size: tuple[int, int], fovy_deg: float) -> CameraInfoPacker:
    """A MuJoCo camera's CameraInfo: the vertical field of view over the image's height."""
    width, height = size
    f = height / 2.0 / math.tan(math.radians(fovy_deg) / 2.0)
    return CameraInfoPacker(frame, width, height, f, f, width / 2.0, height / 2.0)


def main(args: list[str] | None = None) -> int:
    argv = sys.argv if args is None else args
    parse_cli(argv, __doc__, PARAMS, prog="skillgraph-kitchen-bridge")
    return run_node(KitchenBridge, argv, direct=True)


if __name__ == "__main__":
    sys.exit(main())
