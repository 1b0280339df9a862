"""``/tf`` for a recorded bag, computed from its ``/joint_states``: :func:`add_tf` -- no ROS used here.

The graph cannot publish ``/tf`` (the Jazzy wheels on PyPI lack ``tf2_msgs``), yet Foxglove
and RViz place a URDF's links from ``/tf``. This writes a copy of a bag with every message
as it was, plus one ``tf2_msgs/msg/TFMessage`` on ``/tf`` per ``/joint_states`` message: the
parent-to-child transform of every joint of the Panda's URDF
(:class:`sim_bridge.robot.description.PandaKinematics`), stamped with the joint state's
header stamp and logged at its log time. With the bag's ``/robot_description`` a viewer
draws the arm as it moved.
"""

from __future__ import annotations

from pathlib import Path

from rosbags.highlevel import AnyReader

from skillgraph.bags.rosbag import BagWriter, bag_custom_data
from skillgraph.bags.typestore import typestore
from skillgraph.errors import BagError, SkillgraphError
from skillgraph.wire import topics as tn

__all__ = ["TF_TYPE", "add_tf"]

TF_TYPE = "tf2_msgs/msg/TFMessage"


def _tf_message(store, transforms, stamp) -> object:
    Header = store.types["std_msgs/msg/Header"]
    Transform = store.types["geometry_msgs/msg/Transform"]
    TransformStamped = store.types["geometry_msgs/msg/TransformStamped"]
    Vector3 = store.types["geometry_msgs/msg/Vector3"]
    Quaternion = store.types["geometry_msgs/msg/Quaternion"]
    TFMessage = store.types[TF_TYPE]
    return TFMessage(transforms=[
        TransformStamped(header=Header(stamp=stamp, frame_id=t.parent), child_frame_id=t.child,
                         transform=Transform(translation=Vector3(*t.translation), rotation=Quaternion(*t.rotation_xyzw)))
        for t in transforms])


def add_tf(src: str | Path, dst: str | Path, *, overwrite: bool = False) -> int:
    """Write ``dst``: the bag ``src`` with ``/tf`` computed from its ``/joint_states``.

    Returns the number of ``/tf`` messages written. BagError names the bag when it cannot
    be read, has no ``/joint_states``, or already holds a ``/tf`` topic.
    """
    from sim_bridge.robot.description import PandaKinematics

    src, dst = Path(src), Path(dst)
    if src.resolve() == dst.resolve():
        raise BagError(f"{dst}: the output must be a new bag, not the input")
    store = typestore()
    kin = PandaKinematics()
    n_tf = 0
    try:
        with AnyReader([src]) as reader:
            topics = {c.topic: c for c in reader.connections}
            if tn.JOINT_STATES not in topics:
                raise BagError(f"bag {src} has no {tn.JOINT_STATES}: nothing to compute /tf from")
            if tn.TF in topics:
                raise BagError(f"bag {src} already has {tn.TF}")
            with BagWriter(dst, overwrite=overwrite, compress=True) as out:
                for c in reader.connections:
                    if c.topic not in out.topics:
                        out.add_topic(c.topic, c.msgtype, c.ext.offered_qos_profiles)
                out.add_topic(tn.TF, TF_TYPE)
                for conn, log_ns, raw in reader.messages():
                    out.write(conn.topic, log_ns, raw)
                    if conn.topic != tn.JOINT_STATES:
                        continue
                    js = reader.deserialize(raw, conn.msgtype)
                    tf = _tf_message(store, kin.transforms(list(js.name), list(js.position)), js.header.stamp)
                    out.write(tn.TF, log_ns, store.serialize_cdr(tf, TF_TYPE))
                    n_tf += 1
                for key, value in bag_custom_data(src).items():
                    out.set_metadata(key, value)
    except SkillgraphError:  # BagError, an existing output
        raise
    except Exception as exc:  # noqa: BLE001 - any reader failure is reported with the bag's name
        raise BagError(f"cannot read bag {src}: {type(exc).__name__}: {exc}") from exc
    finally:
        kin.close()
    return n_tf
