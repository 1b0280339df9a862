"""DirectSpinner: spin one node without the executor's per-callback overhead, on the rclpy it was written for.

Why it exists (measured on these wheels): ``SingleThreadedExecutor.spin_once`` rebuilds its
wait set and wraps every callback in a Task *for each message*, ~100-200 us per callback.
That is most of a lockstep control step and caps the recorder at ~10k messages/s. The
spinner keeps one wait set over the node's subscriptions, timers and services and, on each
wake, runs every ready timer, drains every ready subscription (``take_message`` until empty,
at most ``batch`` a wake) and answers every ready service. The executor still runs, polled
without waiting every ``executor_period_s``, for what the spinner leaves to it (QoS event
handlers, clients, guard conditions). Callbacks must be plain functions (no coroutines).

The private rclpy names it uses -- these three, and no others:

* ``rclpy_implementation.WaitSet`` (from ``rclpy.impl.implementation_singleton``): the C
  wait set, built once and reused while the node's entities stay the same.
* ``entity._executor_event = True``: the executor's own "callback in flight" flag. While it
  is set, ``Executor.can_execute`` leaves the entity out of the executor's wait set, so the
  executor and the spinner never compete for one message.
* ``Subscription._callback_type``: whether the callback takes ``(msg, message_info)``.

Behind the public ``handle`` properties it also calls the C handles' undocumented methods
(``take_message``, ``call_timer``, ``is_timer_ready``, ``service_take_request``, ``pointer``,
and the wait set's ``add_*`` / ``wait`` / ``get_ready_entities``).

Version guard. The spinner was written against rclpy :data:`RCLPY_VERSION` (7.1.6), which
``pyproject.toml`` pins exactly. At construction it checks the installed version (the
distribution ``ros-rclpy``, else ``ros-jazzy-rclpy``) and the presence of every name above;
when a node later adds entities, their private attributes are checked too. On a mismatch it
raises :class:`RclpyInternalsError`, naming the installed and the expected version and what
to do: pin rclpy, or run the node with the standard executor (``run_node(..., direct=False)``).

Fallback, the choice made. ``run_node(..., direct=True)`` catches that error, logs it as one
warning and spins the node with the standard executor instead of failing. The spinner only
makes a node faster, not different: the callbacks are plain functions, each topic's messages
reach them in order either way. So a node on another rclpy (a newer wheel, or a source or
apt build, which has no pip metadata and so no known version) still runs, at the executor's
speed, and the warning says why it is slower; failing would stop a whole graph over a speed-up.
Building a ``DirectSpinner`` yourself (tests, benchmarks) raises, so a measurement never
silently measures the executor.

Shutdown. Once the node's context is shut down (``rclpy.shutdown()``, or a callback that
shuts it down mid-wake) :meth:`DirectSpinner.spin_once` does nothing more and returns 0 at
once, so the caller's loop (``while context.ok()``, as run_node's) ends cleanly. The wait
set holds no guard condition: a shutdown from another thread is seen when the wait times out.
"""

from __future__ import annotations

import time
from importlib import metadata
from typing import Any

from rclpy.exceptions import InvalidHandle
from rclpy.executors import Executor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.subscription import Subscription

from skillgraph.errors import SkillgraphError

__all__ = [
    "RCLPY_DISTRIBUTIONS",
    "RCLPY_VERSION",
    "DirectSpinner",
    "RclpyInternalsError",
    "check_rclpy_internals",
    "installed_rclpy_version",
]

# The rclpy release whose internals this module was written against and tested with.
RCLPY_VERSION = "7.1.6"
# Where that version is recorded: the PyPI wheels' distribution names, in the order asked.
RCLPY_DISTRIBUTIONS = ("ros-rclpy", "ros-jazzy-rclpy")
# The C classes' methods the spinner calls (through the public ``handle`` properties).
_C_METHODS = {
    "WaitSet": ("clear_entities", "add_subscription", "add_timer", "add_service", "wait", "get_ready_entities"),
    "Subscription": ("take_message", "pointer"),
    "Timer": ("call_timer", "is_timer_ready", "pointer"),
    "Service": ("service_take_request", "pointer"),
}


class RclpyInternalsError(SkillgraphError):
    """The installed rclpy is not the one DirectSpinner was written against, or lacks a private
    name it uses; says both versions and what to do."""


def installed_rclpy_version() -> str | None:
    """The installed rclpy's version from its pip metadata, or None (e.g. a source or apt build)."""
    for distribution in RCLPY_DISTRIBUTIONS:
        try:
            return metadata.version(distribution)
        except metadata.PackageNotFoundError:
            continue
    return None


def _incompatible(installed: str | None, problem: str = "") -> RclpyInternalsError:
    shown = installed or f"of unknown version (no {' or '.join(RCLPY_DISTRIBUTIONS)} distribution)"
    return RclpyInternalsError(
        f"DirectSpinner was written against rclpy {RCLPY_VERSION} and uses its private names; "
        f"the installed rclpy is {shown}{problem}. Pin ros-jazzy-rclpy[fastrtps]=={RCLPY_VERSION} "
        "(as pyproject.toml does), or run the node with the standard executor: run_node(..., direct=False)"
    )


def _missing_entity_attributes(subs: list[Any], timers: list[Any], services: list[Any]) -> list[str]:
    """The private attributes the spinner sets or reads that these entities lack."""
    missing = [f"{type(e).__name__}._executor_event" for e in (*subs, *timers, *services)
               if not hasattr(e, "_executor_event")]
    missing += [f"{type(s).__name__}._callback_type" for s in subs if not hasattr(s, "_callback_type")]
    return sorted(set(missing))


def check_rclpy_internals(node: Node) -> None:
    """Raise :class:`RclpyInternalsError` unless the installed rclpy is :data:`RCLPY_VERSION` and
    has every private name the spinner uses (checked on the node's current entities)."""
    installed = installed_rclpy_version()
    if installed != RCLPY_VERSION:
        raise _incompatible(installed)
    missing = [f"{cls}.{name}" for cls, names in _C_METHODS.items() for name in names
               if not hasattr(getattr(_rclpy, cls, None), name)]
    missing += _missing_entity_attributes(list(node.subscriptions), list(node.timers), list(node.services))
    if missing:
        raise _incompatible(installed, f" but lacks {', '.join(missing)}")


class DirectSpinner:
    """Spin one node's subscriptions, timers and services from one reused wait set.

    See the module docstring for why and which private rclpy names it uses. Each
    :meth:`spin_once` waits (at most ``timeout_s``) until something is ready, then runs the
    ready timers, drains each ready subscription (up to ``batch`` messages per subscription
    and wake, so one flooded topic cannot starve the others) and answers the ready services.
    Entities the node creates or destroys later are picked up on the next call. The
    ``executor`` (which must hold the node) is polled without waiting every
    ``executor_period_s`` seconds for the rest; it never sees the entities this spinner owns.

    Raises :class:`RclpyInternalsError` when the installed rclpy is not the one it was
    written against.
    """

    def __init__(self, node: Node, executor: Executor, *, executor_period_s: float = 0.25, batch: int = 256) -> None:
        check_rclpy_internals(node)
        self._node = node
        self._executor = executor
        self._period_ns = int(executor_period_s * 1e9)
        self._next_poll_ns = 0
        self._batch = int(batch)
        self._shape: tuple[int, int, int] | None = None
        self._wait_set: Any = None

    def spin_once(self, timeout_s: float) -> int:
        """Wait for work (at most ``timeout_s`` seconds) and do all of it; returns the callbacks run.

        Returns 0 at once when the node's context is shut down.
        """
        node = self._node
        if not node.context.ok():
            return 0
        subs = list(node.subscriptions)
        timers = list(node.timers)
        services = list(node.services)
        ws = self._fill_wait_set(subs, timers, services)
        now = time.monotonic_ns()
        ws.wait(max(0, min(int(timeout_s * 1e9), self._next_poll_ns - now)))
        done = 0
        if timers:
            ready = ws.get_ready_entities("timer")
            for tmr in timers:
                try:
                    if tmr.handle.pointer in ready and tmr.handle.is_timer_ready():
                        tmr.handle.call_timer()
                        tmr.callback()
                        done += 1
                except InvalidHandle:  # destroyed by an earlier callback of this wake
                    pass
        if subs:
            ready = ws.get_ready_entities("subscription")
            for sub in subs:
                try:
                    if sub.handle.pointer in ready:
                        done += self._drain(sub)
                except InvalidHandle:
                    pass
        if services:
            ready = ws.get_ready_entities("service")
            for srv in services:
                try:
                    if srv.handle.pointer in ready:
                        # rclpy types srv_type as a bare TypeVar, without the Request/Response classes
                        srv_type: Any = srv.srv_type
                        request, header = srv.handle.service_take_request(srv_type.Request)
                        if header is not None:
                            srv.send_response(srv.callback(request, srv_type.Response()), header)
                            done += 1
                except InvalidHandle:
                    pass
        # A callback of this wake may have shut the context down; the executor would then
        # fail building its wait set (checked second: ok() costs a few us, a poll is rare).
        if time.monotonic_ns() >= self._next_poll_ns and node.context.ok():
            self._executor.spin_once(timeout_sec=0)
            self._next_poll_ns = time.monotonic_ns() + self._period_ns
        return done

    def _fill_wait_set(self, subs: list[Any], timers: list[Any], services: list[Any]) -> Any:
        """The wait set over these entities, rebuilt only when their counts change."""
        shape = (len(subs), len(timers), len(services))
        if shape != self._shape:
            # Checked before the flag below is set: setting it would create a renamed attribute.
            missing = _missing_entity_attributes(subs, timers, services)
            if missing:
                raise _incompatible(installed_rclpy_version(), f" but lacks {', '.join(missing)}")
            # private: the C wait set (module docstring); sized for subs, timers and services only
            self._wait_set = _rclpy.WaitSet(shape[0], 0, shape[1], 0, shape[2], 0, self._node.context.handle)
            self._shape = shape
        for entity in (*subs, *timers, *services):
            entity._executor_event = True  # private: the executor leaves the entity to us (module docstring)
        ws = self._wait_set
        ws.clear_entities()
        for sub in subs:
            ws.add_subscription(sub.handle)
        for tmr in timers:
            ws.add_timer(tmr.handle)
        for srv in services:
            ws.add_service(srv.handle)
        return ws

    def _drain(self, sub: Subscription) -> int:
        take = sub.handle.take_message
        msg_type, raw, callback = sub.msg_type, sub.raw, sub.callback
        with_info = sub._callback_type is Subscription.CallbackType.WithMessageInfo  # private (module docstring)
        n = 0
        while n < self._batch:
            taken = take(msg_type, raw)
            if taken is None:
                break
            if with_info:
                callback(taken[0], taken[1])
            else:
                callback(taken[0])
            n += 1
        return n
