"""Start-up conditions a node checks before it begins, so nobody misses the first message."""

from __future__ import annotations

import re
from collections.abc import Iterable

from rclpy.node import Node

from msgs_py import topics as T

RECORDER_NODE = "recorder"


def recorder_listens(node: Node, topics: Iterable[str] | None = None, recorder: str = RECORDER_NODE,
                     include: Iterable[str] = ()) -> bool:
    """Does the recorder subscribe to each of ``topics``? (default: every contract topic that
    has a publisher right now), of those matching ``include`` when given. The recorder discovers topics periodically, so a node that
    publishes before this holds would lose its first messages from the bag."""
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


def publishers_matched(node: Node) -> bool:
    """Is every subscriber the graph lists for each of ``node``'s publishers matched to it?

    The graph listing can show a subscription before the DDS match with this publisher is
    made, and a message published in between is lost to it: compare both counts.
    """
    for pub in node.publishers:
        listed = len(node.get_subscriptions_info_by_topic(pub.topic_name))
        if pub.get_subscription_count() < listed:
            return False
    return True
