"""One publisher per loop topic: a second one (by endpoint GID) is foreign, counted and logged.

rclpy (Jazzy) hands a subscription callback the message and its timestamps, not the GID of
the publisher that sent it, so a node cannot drop a foreign message by its sender. What it
can see is the graph: :class:`SourceWatch` asks, a few times a second, which endpoints
publish each loop topic the node reads. The first publisher seen on a topic is the
graph's own (the launcher starts the graph in a reserved domain before anything else can
join); every other GID that appears on that topic, whatever its node name claims, is a
foreign publisher: counted once in ``counters["foreign_publishers"]`` and logged with its
node name. The launcher then reports the run as not trusted
(``skillgraph.wire.faults``). Together with the nodes' own checks (a malformed message never
takes a step; a second message for a step already taken is a counted duplicate), nothing
a stranger publishes changes a result silently.
"""

from __future__ import annotations

from collections.abc import Iterable

from rclpy.node import Node

from msgs_py import topics as T
from ros_nodes.runtime.node_main import steady_timer

__all__ = ["SourceWatch"]

CHECK_PERIOD_S = 0.2


class SourceWatch:
    """Watch ``topics`` on ``node``'s graph; count foreign publishers in ``counters``."""

    def __init__(self, node: Node, topics: Iterable[str], counters: dict[str, int],
                 period_s: float = CHECK_PERIOD_S) -> None:
        self._node = node
        self._topics = [node.resolve_topic_name(T.relative(t)) for t in topics]  # in the node's namespace
        self._counters = counters
        counters.setdefault("foreign_publishers", 0)
        self.trusted: dict[str, bytes] = {}  # topic -> GID of the graph's own publisher
        self.foreign: dict[str, set[bytes]] = {}
        self._timer = steady_timer(node, period_s, self.check)

    def check(self) -> None:
        for topic in self._topics:
            try:
                infos = self._node.get_publishers_info_by_topic(topic)
            except Exception:  # noqa: BLE001 - a graph query during shutdown; the next check retries
                return
            for info in infos:
                gid = bytes(info.endpoint_gid)
                trusted = self.trusted.setdefault(topic, gid)
                if gid == trusted or gid in self.foreign.setdefault(topic, set()):
                    continue
                self.foreign[topic].add(gid)
                self._counters["foreign_publishers"] += 1
                self._node.get_logger().error(
                    f"foreign publisher on {topic}: node {info.node_namespace.rstrip('/')}/{info.node_name} "
                    f"(gid {gid.hex()[:16]}...) besides the graph's own; this run's result cannot be trusted")
