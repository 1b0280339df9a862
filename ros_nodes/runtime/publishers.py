"""A node's publishers of contract topics, each publish counted: the drop accounting's half.

A node that publishes on the loop logs ``published {topic: n, ...}`` at shutdown; the graph
tests and ``bench/graph.py`` compare those counts with what the recorder wrote to the bag
(what was published and never recorded was dropped).
"""

from __future__ import annotations

import json
import time
from collections import deque
from collections.abc import Callable, Mapping
from typing import Any

from rclpy.node import Node

from msgs_py import qos
from msgs_py import topics as T

__all__ = ["CountingPublishers", "DelayLine"]


class CountingPublishers:
    """One publisher per contract topic (its relative name and the contract's QoS), in the order
    given. :meth:`publish` counts; ``pubs[topic].publish`` does not (a latched description is
    no loop message). ``zeros``: topics never published are logged as 0, not left out."""

    def __init__(self, node: Node, types: Mapping[str, Any], *, zeros: bool = False) -> None:
        self._pubs = {topic: node.create_publisher(msg_type, T.relative(topic), qos.qos_for(topic))
                      for topic, msg_type in types.items()}
        self.counts: dict[str, int] = dict.fromkeys(self._pubs, 0) if zeros else {}

    def __getitem__(self, topic: str) -> Any:
        return self._pubs[topic]

    def publish(self, topic: str, msg: Any) -> None:
        self._pubs[topic].publish(msg)
        self.counts[topic] = self.counts.get(topic, 0) + 1

    def log_line(self) -> str:
        """What the node logs at shutdown."""
        return "published " + json.dumps(self.counts, sort_keys=True)


class DelayLine:
    """Hands each message to ``send(topic, data)`` ``delay_s`` after it was given: a robot link's
    latency injected on purpose (the executor's ``target_latency_ms``, for measurements). With no
    delay it sends at once; in order either way. Polled by a 1 ms steady timer only when delaying."""

    def __init__(self, node: Node, send: Callable[[str, Any], None], delay_s: float) -> None:
        from ros_nodes.runtime.node_main import steady_timer

        self._send, self.delay_s = send, float(delay_s)
        self._queue: deque[tuple[float, str, Any]] = deque()
        if self.delay_s > 0:
            steady_timer(node, 0.001, self._due)

    def publish(self, topic: str, data: Any) -> None:
        if self.delay_s <= 0:
            self._send(topic, data)
        else:
            self._queue.append((time.monotonic() + self.delay_s, topic, data))

    def _due(self) -> None:
        now = time.monotonic()
        while self._queue and self._queue[0][0] <= now:
            _, topic, data = self._queue.popleft()
            self._send(topic, data)
