"""Start-up conditions a node checks before it begins, so nobody misses the first message.

:class:`StartupGate` holds them for a node (the sim bridges, the refiner's first delta); the
checks themselves are the functions below, :class:`StartupWait` says in the log what is awaited."""

from __future__ import annotations

import re
import time
from collections.abc import Iterable
from typing import Any

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from msgs_py import topics as T

RECORDER_NODE = "recorder"


def recorder_listens(node: Node, topics: Iterable[str] | None = None, recorder: str = RECORDER_NODE,
                     include: Iterable[str] = ()) -> bool:
    """Does the recorder subscribe to each of ``topics``? (default: every contract topic that
    has a publisher right now), of those matching ``include`` when given. The recorder
    discovers topics periodically, so a node that publishes before this holds would lose its
    first messages from the bag."""
    # Contract names resolved in the node's namespace (the graph's topics are relative).
    resolved = [node.resolve_topic_name(T.relative(t)) for t in (T.ALL_TOPICS if topics is None else topics)]
    if topics is None:
        resolved = [t for t in resolved if node.count_publishers(t) > 0]
    patterns = [re.compile(p) for p in include]  # the recorder's include: it records only these
    if patterns:
        resolved = [t for t in resolved if any(p.fullmatch(t) for p in patterns)]
    for topic in resolved:
        if not any(info.node_name == recorder for info in node.get_subscriptions_info_by_topic(topic)):
            return False
    return True


def nodes_listen(node: Node, topic: str, names: Iterable[str]) -> bool:
    """Does each node in ``names`` subscribe to ``topic``? Names, not a count of subscribers:
    a passive viewer subscribed before start would otherwise fill the count, and the graph
    would start before a node it needs (the refiner) listens."""
    have = {info.node_name for info in node.get_subscriptions_info_by_topic(node.resolve_topic_name(T.relative(topic)))}
    return set(names) <= have


def unmatched_subscribers(node: Node) -> list[str]:
    """``topic (n of m matched)`` for each of ``node``'s publishers still short of a compatible subscriber.

    The graph listing can show a subscription before the DDS match with this publisher is
    made, and a message published in between is lost to it: compare both counts. A
    subscriber whose QoS cannot match the offer (a viewer asking RELIABLE of a best-effort
    ``/clock``) never will: it is left out, or the wait would never end.
    """
    short = []
    for pub in node.publishers:
        listed = [info for info in node.get_subscriptions_info_by_topic(pub.topic_name)
                  if _can_match(pub.qos_profile, info.qos_profile)]
        matched = pub.get_subscription_count()
        if matched < len(listed):
            short.append(f"{pub.topic_name} ({matched} of {len(listed)} matched)")
    return short


def _can_match(offered: QoSProfile, requested: QoSProfile) -> bool:
    """Reliability and durability, the two policies a subscriber here can ask more of than is offered.
    (rclpy's ``qos_check_compatible`` reads a publisher's "system default" deadline as none and
    the graph's "infinite" one as a deadline, and calls every pair incompatible.)"""
    if requested.reliability == ReliabilityPolicy.RELIABLE and offered.reliability == ReliabilityPolicy.BEST_EFFORT:
        return False
    return not (requested.durability == DurabilityPolicy.TRANSIENT_LOCAL
                and offered.durability == DurabilityPolicy.VOLATILE)


def endpoint_node(info: Any) -> str:
    """The node (``/ns/name``) of a graph endpoint (rclpy's TopicEndpointInfo), as the graph names it."""
    return f"{info.node_namespace.rstrip('/')}/{info.node_name}"


def incompatible_subscribers(node: Node) -> list[str]:
    """``topic: node`` for each subscriber to ``node``'s publishers whose QoS can never match the offer."""
    return [f"{pub.topic_name}: {endpoint_node(info)}"
            for pub in node.publishers for info in node.get_subscriptions_info_by_topic(pub.topic_name)
            if not _can_match(pub.qos_profile, info.qos_profile)]


class StartupWait:
    """Says in the node's log what its start-up waits for: every ``every_s`` while it waits, and
    once for each subscriber whose QoS can never match (left out of the wait)."""

    def __init__(self, node: Node, every_s: float = 10.0) -> None:
        self._node = node
        self._every_s = every_s
        self._since = time.monotonic()
        self._said_at = self._since
        self._incompatible: set[str] = set()

    def waiting_for(self, what: str) -> None:
        for sub in set(incompatible_subscribers(self._node)) - self._incompatible:
            self._incompatible.add(sub)
            self._node.get_logger().warning(f"start-up: a subscriber whose QoS cannot match the offer is left out "
                                            f"of the wait ({sub})")
        now = time.monotonic()
        if now - self._said_at >= self._every_s:
            self._said_at = now
            self._node.get_logger().warning(f"start-up: still waiting after {now - self._since:.0f} s for {what}")

    def matched_or_wait(self) -> bool:
        """Is every compatible subscriber matched (:func:`unmatched_subscribers`)? Says what it waits for when not."""
        short = unmatched_subscribers(self._node)
        if short:
            self.waiting_for("subscribers to match: " + ", ".join(short))
        return not short


class StartupGate:
    """A node's start-up conditions in one place, polled (:meth:`ready`) until they all hold; then open for good.

    In order: ``publisher`` has at least ``subscribers`` matched subscribers (``topic`` names it
    in the log); each of ``nodes`` subscribes to ``topic`` (:func:`nodes_listen`); the recorder
    subscribes to each of ``recorder_topics`` when given (:func:`recorder_listens`, with the
    recorder's ``recorder_include``); with ``match``, every subscriber the graph lists for the
    node's publishers is matched (:func:`unmatched_subscribers`). What it still waits for goes to
    the log (:class:`StartupWait`). With ``give_up_s`` it opens anyway that long after its first
    poll, logging ``give_up`` as a warning. Without any condition it is open from the start.
    """

    def __init__(self, node: Node, publisher: Any, topic: str, subscribers: int = 0, *, nodes: Iterable[str] = (),
                 recorder_topics: Iterable[str] | None = None, recorder_include: Iterable[str] = (),
                 recorder_what: str = "every topic", match: bool = True, give_up_s: float | None = None,
                 give_up: str = "") -> None:
        self._node, self._pub, self._topic, self._subscribers = node, publisher, topic, subscribers
        self._nodes = list(nodes)
        self._recorder = None if recorder_topics is None else (tuple(recorder_topics), tuple(recorder_include))
        self._recorder_what = recorder_what
        self._match = match
        self._give_up_s, self._give_up = give_up_s, give_up
        self._first_poll = 0.0
        self._wait: StartupWait | None = None  # from the first poll: what it says counts from there
        self.opened = subscribers <= 0 and not self._nodes and self._recorder is None and not match

    def ready(self) -> bool:
        """Do the conditions hold now (or did they once)? Says what it waits for when not."""
        if self.opened:
            return True
        now = time.monotonic()
        if self._wait is None:
            self._wait, self._first_poll = StartupWait(self._node), now
        self.opened = self._holds(self._wait)
        if not self.opened and self._give_up_s is not None and now - self._first_poll > self._give_up_s:
            self._node.get_logger().warning(self._give_up)
            self.opened = True
        return self.opened

    def _holds(self, wait: StartupWait) -> bool:
        have = self._pub.get_subscription_count()
        if have < self._subscribers:
            wait.waiting_for(f"{self._subscribers} subscribers of {self._topic} ({have} so far)")
            return False
        if self._nodes and not nodes_listen(self._node, self._topic, self._nodes):
            wait.waiting_for(f"the nodes {self._nodes} to subscribe to {self._topic}")
            return False
        if self._recorder is not None and not recorder_listens(self._node, self._recorder[0],
                                                               include=self._recorder[1]):
            wait.waiting_for(f"the recorder to subscribe to {self._recorder_what}")
            return False
        return not self._match or wait.matched_or_wait()
