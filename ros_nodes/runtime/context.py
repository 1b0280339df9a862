"""An rclpy context of a process's own on one domain, with bounded spinning: what the tests
and the graph benchmark use to watch a graph from outside it."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any, TypeVar

T = TypeVar("T")


class RclpyContext:
    """An rclpy context of its own in this process, on ``domain_id``, with bounded spinning.

    Nodes made with :meth:`node` are spun by one SingleThreadedExecutor and destroyed on
    :meth:`close`. rclpy's signal handlers are not installed (the caller keeps Ctrl-C).
    Discovery follows the environment (``ROS_AUTOMATIC_DISCOVERY_RANGE``), read at creation.
    """

    def __init__(self, domain_id: int) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions

        self._rclpy = rclpy
        self.domain_id = domain_id
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id, signal_handler_options=SignalHandlerOptions.NO)
        self.executor = SingleThreadedExecutor(context=self.context)
        self._nodes: list[Any] = []
        self._closed = False

    def node(self, name: str, **kwargs: Any) -> Any:
        """A new rclpy Node in this context, spun by :meth:`spin_until` / :meth:`spin_for`."""
        node = self._rclpy.create_node(name, context=self.context, **kwargs)
        self.executor.add_node(node)
        self._nodes.append(node)
        return node

    def spin_once(self, timeout: float = 0.01) -> None:
        """Run at most one ready callback, waiting at most ``timeout`` s."""
        self.executor.spin_once(timeout_sec=timeout)

    def spin_until(self, predicate: Callable[[], T], timeout: float, what: str = "condition") -> T:
        """Spin until ``predicate()`` is truthy (returned) or ``timeout`` s pass (TimeoutError)."""
        deadline = time.monotonic() + timeout
        while True:
            value = predicate()
            if value:
                return value
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise TimeoutError(f"timed out after {timeout:g} s waiting for {what}")
            self.executor.spin_once(timeout_sec=min(0.01, remaining))

    def spin_for(self, seconds: float) -> None:
        """Spin (process callbacks) for ``seconds``: for pacing, never to wait for a condition."""
        deadline = time.monotonic() + seconds
        while (remaining := deadline - time.monotonic()) > 0:
            self.executor.spin_once(timeout_sec=min(0.01, remaining))

    def close(self) -> None:
        """Destroy the nodes and shut the context down. Idempotent."""
        if self._closed:
            return
        self._closed = True
        for node in self._nodes:
            self.executor.remove_node(node)
            node.destroy_node()
        self._nodes.clear()
        self.executor.shutdown(timeout_sec=1.0)
        self._rclpy.try_shutdown(context=self.context)

    def __enter__(self) -> RclpyContext:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
