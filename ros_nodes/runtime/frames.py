"""A sim bridge's frames and cameras: ``/tf``, ``/tf_static``, each camera's image with its CameraInfo.

The transforms come from the URDF the bridge publishes on ``/robot_description``, through
:class:`skillgraph.bags.tf.UrdfKinematics`, split as robot_state_publisher splits them: the
moving joints on ``/tf`` every control step, stamped as that step's ``/joint_states`` and from
the same positions; the fixed joints (the cameras' links among them) once on ``/tf_static``,
latched. ``skillgraph-bag tf`` computes the same from a bag's ``/joint_states``. Each image
goes out in its camera's REP 103 optical frame with a ``sensor_msgs/CameraInfo`` of the same
stamp and frame right after it (K and P from the renderer's field of view and size). A camera
that is no link of the URDF (the kitchen's gripper camera, a free camera on the hand) gives its
optical frame's pose with each image, and it goes out on ``/tf`` beside the image, same stamp.

Everything but the images is packed as CDR bytes (:mod:`msgs_py.frames_cdr`): on the lockstep
loop, nine TransformStamped as rclpy objects would cost ~10x more.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from sensor_msgs.msg import CameraInfo
from std_msgs.msg import String
from tf2_msgs.msg import TFMessage

from msgs_py import convert
from msgs_py import topics as T
from msgs_py.frames_cdr import CameraInfoPacker, TfPacker
from ros_nodes.runtime.publishers import CountingPublishers
from sim_bridge.robot.description import CAMERAS, panda_urdf
from sim_bridge.robot.panda import JOINT_NAMES
from sim_bridge.tabletop.world import TabletopWorld
from skillgraph.bags.tf import UrdfKinematics
from skillgraph.wire.topics import BASE_FRAME, GRIPPER_CAMERA_FRAME, STATIC_CAMERA_FRAME

__all__ = ["FRAME_TOPICS", "CameraFeed", "SimFrames", "tabletop_frames"]

# What this publishes beside the images (the topics of the sim bridge's publishers too).
FRAME_TOPICS = {T.ROBOT_DESCRIPTION: String, T.TF_STATIC: TFMessage, T.TF: TFMessage,
                T.GRIPPER_CAMERA_INFO: CameraInfo, T.STATIC_CAMERA_INFO: CameraInfo}
_INFO_TOPICS = {GRIPPER_CAMERA_FRAME: T.GRIPPER_CAMERA_INFO, STATIC_CAMERA_FRAME: T.STATIC_CAMERA_INFO}


@dataclass(frozen=True)
class CameraFeed:
    """One camera the bridge publishes: its image topic every ``every`` control steps (0: never),
    rendered by ``render``, in ``optical_frame``, with its CameraInfo on ``info_topic``."""

    image_topic: str
    info_topic: str
    optical_frame: str
    every: int
    render: Callable[[], np.ndarray]
    info: CameraInfoPacker
    pose: Callable[[], tuple[np.ndarray, np.ndarray]] | None = None  # in BASE_FRAME, when no URDF link holds it


class SimFrames:
    """Publishes a world's robot description (``urdf``), frames and camera images through ``pubs``
    (which has :data:`FRAME_TOPICS` and the image topics); the description (not counted: no
    loop message) and ``/tf_static`` once, now, stamped ``stamp_ns``. ``joint_names`` name the
    positions :meth:`tf` gets, as ``/joint_states`` does."""

    def __init__(self, pubs: CountingPublishers, stamp_ns: int, urdf: str, joint_names: Sequence[str],
                 cameras: Sequence[CameraFeed]) -> None:
        self._pubs, self._joint_names = pubs, tuple(joint_names)
        self._feeds = {c.image_topic: c for c in cameras}
        self._camera_tf = {c.image_topic: TfPacker([(BASE_FRAME, c.optical_frame)]) for c in cameras if c.pose}
        pubs[T.ROBOT_DESCRIPTION].publish(String(data=urdf))
        self.kinematics = kin = UrdfKinematics(urdf)
        self._tf = TfPacker([(j.parent, j.child) for j in kin.moving])
        static = kin.static_transforms()
        pubs.publish(T.TF_STATIC, TfPacker([(t.parent, t.child) for t in static]).pack(
            stamp_ns, [(*t.translation, *t.rotation_xyzw) for t in static]))

    def image(self, topic: str, step: int, stamp_ns: int) -> None:
        """Camera ``topic``'s image of control step ``step`` and its CameraInfo, if the step is one it is due."""
        feed = self._feeds.get(topic)
        if feed is None or not feed.every or step % feed.every:
            return
        self._pubs.publish(topic, convert.image_to_msg(feed.render(), stamp_ns, feed.optical_frame))
        self._pubs.publish(feed.info_topic, feed.info.pack(stamp_ns))
        if feed.pose is not None:
            pos, quat = feed.pose()
            self._pubs.publish(T.TF, self._camera_tf[topic].pack(stamp_ns, [(*pos, *quat)]))

    def tf(self, stamp_ns: int, positions: np.ndarray) -> None:
        """``/tf`` of the robot's joint positions (``joint_names`` order), as on ``/joint_states`` at ``stamp_ns``."""
        self._pubs.publish(T.TF, self._tf.pack(stamp_ns, self.kinematics.moving_values(self._joint_names, positions)))


def tabletop_frames(pubs: CountingPublishers, world: TabletopWorld, image_every: int, static_every: int) -> SimFrames:
    """The tabletop's: the Panda's URDF with its two cameras' links, the gripper and the static camera."""
    renders = {GRIPPER_CAMERA_FRAME: world.gripper_image, STATIC_CAMERA_FRAME: world.static_image}
    every = {GRIPPER_CAMERA_FRAME: image_every, STATIC_CAMERA_FRAME: static_every}
    images = {GRIPPER_CAMERA_FRAME: T.GRIPPER_IMAGE, STATIC_CAMERA_FRAME: T.STATIC_IMAGE}
    feeds = [CameraFeed(images[c.optical_frame], _INFO_TOPICS[c.optical_frame], c.optical_frame,
                        every[c.optical_frame], renders[c.optical_frame],
                        CameraInfoPacker(c.optical_frame, c.spec.width, c.spec.height, *c.spec.pinhole()))
             for c in CAMERAS]
    return SimFrames(pubs, world.sim_time_ns, panda_urdf(), JOINT_NAMES, feeds)
