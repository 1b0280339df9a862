"""One publisher per loop topic: any other that ever matched is foreign, counted and logged.

rclpy (Jazzy) hands a subscription callback the message and its timestamps, not the GID of
the publisher that sent it, so a node cannot drop a foreign message by its sender. It can
count who sent at all. Every contract topic has exactly one publisher in the graph, so:

* the subscription's *matched* status (``RCL_SUBSCRIPTION_MATCHED``) keeps ``total_count``,
  every publisher ever matched with it. A publisher must match before DDS delivers a single
  message of its, so one that lives for 10 ms is still counted, however rarely the node
  looks; ``total_count - 1`` are foreign.
* a graph poll a few times a second names the intruders it still finds (node name, GID)
  for the log.

The first publisher is the graph's own (the launcher starts the graph in a reserved domain
before anything else can join). Foreign publishers go into ``counters["foreign_publishers"]``
and the launcher reports the run as not trusted (``skillgraph.wire.faults``). Together with
the nodes' own checks (a malformed message never takes a step; a second message for a step
already taken is a counted duplicate), nothing a stranger publishes changes a result silently.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Any

from rclpy.event_handler import EventHandler, QoSSubscriptionEventType
from rclpy.node import Node

from msgs_py import topics as T
from ros_nodes.runtime.graph_wait import endpoint_node
from ros_nodes.runtime.node_main import steady_timer

__all__ = ["MatchCounter", "SourceWatch", "watch_matches"]

CHECK_PERIOD_S = 0.2


def watch_matches(node: Node, subscription: Any, on_total: Callable[[int], None]) -> EventHandler:
    """Call ``on_total(total_count)`` whenever ``subscription`` matches or loses a publisher.

    ``total_count`` is every publisher ever matched with it, so a publisher already gone is
    still in it. The handler is added to ``node`` (its executor runs it)."""
    handler = EventHandler(callback_group=subscription.callback_group,
                           callback=lambda info: on_total(int(info.total_count)),
                           event_type=QoSSubscriptionEventType.RCL_SUBSCRIPTION_MATCHED,
                           parent_impl=subscription.handle)
    # As rclpy does with the handlers it makes itself: node.destroy_subscription removes it from
    # the node's waitables and destroys it with the subscription. Left out of that list, its
    # event handle outlived the subscription and a launcher sometimes hung at its exit.
    subscription.event_handlers.append(handler)
    node.add_waitable(handler)
    return handler


class MatchCounter:
    """Publishers ever matched per topic, over every subscription a node has on it."""

    def __init__(self, on_change: Callable[[], None] = lambda: None) -> None:
        self.total: dict[str, int] = {}
        self._on_change = on_change

    def watch(self, node: Node, subscription: Any, topic: str) -> None:
        watch_matches(node, subscription, lambda n: self._seen(topic, n))

    def _seen(self, topic: str, total: int) -> None:
        self.total[topic] = max(self.total.get(topic, 0), total)
        self._on_change()

    def extra(self, topic: str, expected: int = 1) -> int:
        """Publishers beyond ``expected`` that ever matched on ``topic``."""
        return max(0, self.total.get(topic, 0) - expected)


class SourceWatch:
    """Watch ``topics`` (subscribed by ``node`` already) for foreign publishers; count them in ``counters``."""

    def __init__(self, node: Node, topics: Iterable[str], counters: dict[str, int],
                 period_s: float = CHECK_PERIOD_S) -> None:
        self._node = node
        self._topics = [node.resolve_topic_name(T.relative(t)) for t in topics]  # in the node's namespace
        self._counters = counters
        counters.setdefault("foreign_publishers", 0)
        self.trusted: dict[str, bytes] = {}  # topic -> GID of the graph's own publisher
        self.foreign: dict[str, set[bytes]] = {}
        self.matches = MatchCounter(on_change=self._update_count)
        for sub in node.subscriptions:
            if sub.topic_name in self._topics:
                self.matches.watch(node, sub, sub.topic_name)
        missing = set(self._topics) - {s.topic_name for s in node.subscriptions}
        if missing:
            raise ValueError(f"SourceWatch: {node.get_name()} does not subscribe to {sorted(missing)}")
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
                self._node.get_logger().error(
                    f"foreign publisher on {topic}: node {endpoint_node(info)} "
                    f"(gid {gid.hex()[:16]}...) besides the graph's own; this run's result cannot be trusted")
        self._update_count()

    def _update_count(self) -> None:
        count = 0
        for topic in self._topics:
            seen = len(self.foreign.get(topic, ()))
            matched = self.matches.extra(topic)
            if matched > seen:
                self._node.get_logger().error(
                    f"{matched} publisher(s) besides the graph's own matched on {topic} and left before they "
                    "could be named; this run's result cannot be trusted", once=True)
            count += max(seen, matched)
        self._counters["foreign_publishers"] = count
