"""Start-up conditions a node checks before it begins, so nobody misses the first message."""

from __future__ import annotations

from collections.abc import Iterable

from rclpy.node import Node

from msgs_py import topics as T

RECORDER_NODE = "recorder"


def recorder_listens(node: Node, topics: Iterable[str] | None = None, recorder: str = RECORDER_NODE) -> bool:
    """Does the recorder subscribe to each of ``topics``? (default: every contract topic that
    has a publisher right now). The recorder discovers topics periodically, so a node that
    publishes before this holds would lose its first messages from the bag."""
    if topics is None:
        topics = [t for t in T.ALL_TOPICS if node.count_publishers(t) > 0]
    for topic in topics:
        if not any(info.node_name == recorder for info in node.get_subscriptions_info_by_topic(topic)):
            return False
    return True
