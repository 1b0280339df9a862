"""The rclpy side of ``skillgraph-play`` (``ros_nodes.player``): the replay publishers, with the QoS
the bag's offers call for, the synthesised /clock, and the lockstep subscription.

The schedule (what is due when) is the ROS-free :mod:`skillgraph.bags.playback`; this module
only turns its calls into rclpy publishes and answers its questions about the endpoints.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock as ClockMsg

from msgs_py import topics as T
from msgs_py.convert import clock_to_msg
from msgs_py.qos import TOPIC_QOS, qos_for
from ros_nodes.runtime.node_main import ParameterError
from skillgraph.bags.playback import Item
from skillgraph.errors import BagError

__all__ = ["ReplayPublishers", "ack_subscription", "msg_class_for", "replay_qos"]


def replay_qos(topic: str, offered: Sequence[Any], depth: int) -> QoSProfile:
    """Publisher QoS for replaying ``topic`` given the bag's offered profiles (rosbags Qos)."""
    contract = TOPIC_QOS.get(topic)
    if offered:
        reliable = any(q.reliability.name == "RELIABLE" for q in offered)
        latched = any(q.durability.name == "TRANSIENT_LOCAL" for q in offered)
    elif contract is not None:
        reliable = contract.reliability == ReliabilityPolicy.RELIABLE
        latched = contract.durability == DurabilityPolicy.TRANSIENT_LOCAL
    else:
        reliable, latched = True, False
    if latched:
        keep = contract.depth if contract is not None else 1
    else:
        keep = max(depth, contract.depth if contract is not None else 0)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=keep,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


def msg_class_for(msgtype: str, topic: str) -> type:
    """The installed message class of ``msgtype``; BagError naming ``topic`` when there is none."""
    try:
        return T.msg_class(msgtype)
    except (ValueError, ImportError, AttributeError) as exc:
        raise BagError(f"cannot play {topic}: message type {msgtype} is not installed ({exc})") from exc


class ReplayPublishers:
    """One publisher per replayed topic (QoS: :func:`replay_qos`), and /clock when ``clock``."""

    def __init__(self, node: Node, chosen: Mapping[str, Any], depth: int, clock: bool) -> None:
        self.pubs: dict[str, Any] = {}
        self._reliable: list[Any] = []
        for topic, conn in chosen.items():
            cls = msg_class_for(conn.msgtype, topic)
            qos = replay_qos(topic, conn.ext.offered_qos_profiles, depth)
            pub = node.create_publisher(cls, topic, qos)
            self.pubs[topic] = pub
            if qos.reliability == ReliabilityPolicy.RELIABLE:
                self._reliable.append(pub)
        self.clock = node.create_publisher(ClockMsg, T.CLOCK, qos_for(T.CLOCK)) if clock else None

    def publish(self, item: Item) -> None:
        conn, _, raw = item
        # publish() takes serialised data only as `bytes` (not memoryview/bytearray).
        self.pubs[conn.topic].publish(raw if type(raw) is bytes else bytes(raw))

    def publish_clock(self, t_ns: int) -> None:
        assert self.clock is not None
        self.clock.publish(clock_to_msg(t_ns))

    def subscribed(self) -> bool:
        """Whether every replay publisher (and /clock) has a subscriber."""
        pubs = [*self.pubs.values(), *([self.clock] if self.clock is not None else [])]
        return not any(pub.get_subscription_count() == 0 for pub in pubs)

    def all_acked(self) -> bool:
        """Whether every reliable subscriber acknowledged every message (asked without waiting)."""
        return all(pub.wait_for_all_acked(Duration(seconds=0)) for pub in self._reliable)


def ack_subscription(node: Node, topic: str, bag_types: Mapping[str, str], fallback_type: str,
                     callback: Callable[[bytes], None]) -> Any:
    """Lockstep: a raw subscription to ``topic`` of the bag's type, else the contract's, else
    ``fallback_type`` (ParameterError when none is known). Best effort and volatile: it accepts
    every publisher, and only the arrival matters."""
    ack_type = bag_types.get(topic) or T.TOPIC_TYPES.get(topic) or fallback_type
    if not ack_type:
        raise ParameterError(f"lockstep topic {topic} is not in the bag or the contract; set lockstep_type")
    ack_qos = qos_for(topic) if topic in TOPIC_QOS else QoSProfile(depth=10)
    ack_qos.reliability = ReliabilityPolicy.BEST_EFFORT
    ack_qos.durability = DurabilityPolicy.VOLATILE
    return node.create_subscription(msg_class_for(ack_type, topic), topic, callback, ack_qos, raw=True)
