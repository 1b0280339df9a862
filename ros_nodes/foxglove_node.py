"""foxglove: a live view of the graph in Foxglove, through a Foxglove WebSocket server.

Subscribes to the graph's cameras, end-effector pose, pose targets, the robot description,
joint states and the sequencer's progress, and relays every message as it arrives, still
CDR-encoded, on a channel of the same topic whose schema is the message's ``ros2msg``
definition (the ones the recorder writes into bags). It serves ``/tf`` computed from each
``/joint_states`` and the URDF on ``/robot_description`` (every joint, the fixed ones too, with
skillgraph.bags.tf's kinematics: what the sim bridge splits into ``/tf`` and ``/tf_static``), and
the URDF's ``package://skillgraph/...`` meshes as assets (the installed files, found through
the ament index, or where they are installed from). Open Foxglove, "Open connection",
``ws://localhost:PORT``: the 3D panel shows the robot from ``/tf`` and ``/robot_description``,
the image panels the cameras.

The server is ``foxglove-sdk``'s (``foxglove.start_server``). The node subscribes to a graph
topic only while a connected client watches its channel (``/tf``: the joint states and the
URDF), so with nobody watching the graph carries no extra reader.

    skillgraph-foxglove --ros-args -p port:=8765
    skillgraph run --task ABCD --foxglove 8765        # beside a run
"""

from __future__ import annotations

import sys
from dataclasses import dataclass

from rclpy.node import Node
from rclpy.subscription import Subscription
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from msgs_py import qos
from msgs_py import topics as T
from ros_nodes.runtime.node_main import between, param, params_of, parse_cli, read_params, run_node
from sim_bridge.robot.description import package_file
from skillgraph.bags.tf import TF_TYPE, UrdfKinematics, tf_message_cdr
from skillgraph.bags.typestore import typestore
from skillgraph.errors import BagError
from skillgraph.wire.faults import RejectLog

LIVE_TOPICS = [T.STATIC_IMAGE, T.GRIPPER_IMAGE, T.EE_POSE, T.POSE_TARGET, T.ROBOT_DESCRIPTION, T.JOINT_STATES,
               T.SKILL_ACTIVE, T.SEQUENCER_PROGRESS]

def _graph_topics(topics: list[str]) -> str | None:
    unknown = [t for t in topics if t not in T.TOPIC_TYPES]
    return f"lists {', '.join(unknown)}, not topics of the graph" if unknown else None


@dataclass(frozen=True)
class Params:
    port: int = param(8765, "TCP port of the WebSocket server (0: any free one, logged)", check=between(0, 65535))
    host: str = param("127.0.0.1", "address to listen on (0.0.0.0: every interface, for a viewer on another host)")
    topics: list[str] = param(LIVE_TOPICS, "graph topics to relay (each must be one of the contract's)",
                              check=_graph_topics)


PARAMS = params_of(Params)


class FoxgloveRelay(Node):
    def __init__(self) -> None:
        super().__init__("foxglove")
        import foxglove

        self.p = p = read_params(self, Params)
        self.counters = {"relayed": 0, "malformed_inputs": 0}
        self.rejects = RejectLog(self.get_logger().warning)
        self.watched = _Watched()
        store = typestore()
        self.channels = {}
        for topic in [*p.topics, T.TF]:
            msgtype = TF_TYPE if topic == T.TF else T.TOPIC_TYPES[topic]
            text, _ = store.generate_msgdef(msgtype, ros_version=2)
            schema = foxglove.Schema(name=msgtype, encoding="ros2msg", data=text.encode())
            self.channels[topic] = foxglove.Channel(topic, schema=schema, message_encoding="cdr")
        # Every channel before the server: foxglove-sdk advertises a channel made while a client
        # is connected before it records it for that client, so a client that subscribes at once
        # was refused ("Unknown channel ID") and saw nothing on it all run. A client connecting
        # now gets all channels in its first advertise, recorded before its messages are read.
        # foxglove's ServerListener protocol lists every callback; a listener has only those it uses
        self.server = foxglove.start_server(name="skillgraph", host=p.host, port=p.port, asset_handler=_asset,
                                            server_listener=self.watched)  # type: ignore[arg-type]
        self.store = store
        self.kinematics: UrdfKinematics | None = None
        self.subscriptions_by_topic: dict[str, Subscription] = {}
        if T.ROBOT_DESCRIPTION not in p.topics or T.JOINT_STATES not in p.topics:
            self.get_logger().warning("no /tf: it needs /robot_description and /joint_states among the topics")
        # Subscribe to a graph topic only while a client watches it (or /tf, which needs the
        # joint states and the URDF): with nobody watching, the graph carries no extra reader.
        # The server's callbacks come on its own thread; this timer applies them on the node's.
        self._topics = list(p.topics)
        self.create_timer(0.1, self._follow_clients)
        self.get_logger().info(f"Foxglove server on ws://{p.host}:{self.server.port} offering "
                               f"{len(self.channels)} channels ({len(self._topics)} topics and /tf)")

    def _follow_clients(self) -> None:
        watched = self.watched.topics()
        needed = {t for t in self._topics if t in watched}
        if T.TF in watched and T.JOINT_STATES in self._topics and T.ROBOT_DESCRIPTION in self._topics:
            needed |= {T.JOINT_STATES, T.ROBOT_DESCRIPTION}
        for topic in needed - set(self.subscriptions_by_topic):
            def relay(data: bytes, t: str = topic) -> None:
                self._relay(t, data)

            profile = qos.qos_for(topic)
            if topic == T.ROBOT_DESCRIPTION:  # latched, depth 1: a stranger's must not displace it unread
                profile.depth = 10
            self.subscriptions_by_topic[topic] = self.create_subscription(
                _message_class(T.TOPIC_TYPES[topic]), topic, relay, profile, raw=True)
        for topic in set(self.subscriptions_by_topic) - needed:
            self.destroy_subscription(self.subscriptions_by_topic.pop(topic))

    def _relay(self, topic: str, data: bytes) -> None:
        now = self.get_clock().now().nanoseconds
        self.channels[topic].log(bytes(data), log_time=now)
        self.counters["relayed"] += 1
        # The description is kept whenever it comes (it is latched: it comes once, and may come
        # before the client's /tf subscription reaches has_sinks); /tf is computed only for a sink.
        if topic != T.ROBOT_DESCRIPTION and not self.channels[T.TF].has_sinks():
            return
        try:
            if topic == T.ROBOT_DESCRIPTION:
                self.kinematics = UrdfKinematics(_deserialize(data, String).data)
            elif topic == T.JOINT_STATES and self.kinematics is not None:
                js = _deserialize(data, JointState)
                self.channels[T.TF].log(tf_message_cdr(self.store, self.kinematics.transforms(js.name, js.position),
                                                   js.header.stamp.sec, js.header.stamp.nanosec), log_time=now)
        except (BagError, ValueError, TypeError, RuntimeError) as exc:
            # Anyone may publish anything here: a malformed description or joint state is
            # relayed as it came, counted, and /tf goes on from the last good URDF.
            self.counters["malformed_inputs"] = self.counters.get("malformed_inputs", 0) + 1
            self.rejects.warn("malformed", f"{topic}: cannot compute /tf: {exc}")

    def destroy_node(self) -> None:
        self.get_logger().info(f"foxglove stopping: {self.counters}")
        self.server.stop()
        super().destroy_node()


class _Watched:
    """The topics connected clients subscribe to (``foxglove.ServerListener``; called on the
    server's thread, read on the node's)."""

    def __init__(self) -> None:
        import threading

        self._lock = threading.Lock()
        self._count: dict[str, int] = {}

    def on_subscribe(self, client, channel) -> None:
        with self._lock:
            self._count[channel.topic] = self._count.get(channel.topic, 0) + 1

    def on_unsubscribe(self, client, channel) -> None:
        with self._lock:
            self._count[channel.topic] = max(0, self._count.get(channel.topic, 0) - 1)

    def topics(self) -> set[str]:
        with self._lock:
            return {t for t, n in self._count.items() if n > 0}


def _asset(uri: str) -> bytes | None:
    """A client's ``fetchAsset``: this package's files only (the robot description's meshes)."""
    path = package_file(uri) if uri.startswith("package://skillgraph/") else None
    return path.read_bytes() if path is not None else None


def _deserialize(data: bytes, cls):
    from rclpy.serialization import deserialize_message

    return deserialize_message(bytes(data), cls)


def _message_class(msgtype: str):
    import importlib

    pkg, _, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


def main(args: list[str] | None = None) -> int:
    argv = sys.argv if args is None else args
    parse_cli(argv, __doc__, PARAMS, prog="skillgraph-foxglove")
    return run_node(FoxgloveRelay, argv)


if __name__ == "__main__":
    sys.exit(main())
