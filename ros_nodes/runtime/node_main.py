"""The ``main`` every skillgraph node shares: command line, parameters, spin, clean shutdown.

A node file looks like the ros2/examples minimal nodes, plus a parameter table that
both the node and ``--help`` read, so the two never disagree::

    PARAMS = (
        Param("rate", 1.0, "playback rate factor; 0 = as fast as possible"),
        Param("topics", [], "topics to replay (empty = all)"),
    )

    class Player(Node):
        def __init__(self) -> None:
            super().__init__("player")
            p = declare_params(self, PARAMS)  # {"rate": 1.0, "topics": []} after overrides
            ...

    def main(args: list[str] | None = None) -> int:
        argv = sys.argv if args is None else args
        parse_cli(argv, __doc__, PARAMS, prog="skillgraph-play")  # --help exits here
        return run_node(Player, argv)

Shutdown. :func:`run_node` initialises rclpy *without* rclpy's own signal handlers and
installs Python handlers for SIGINT and SIGTERM that only set a flag; the spin loop
(``spin_once`` with a 0.1 s timeout) sees it and stops between two callbacks. So a
callback is never interrupted half-way (rclpy's handler re-raises KeyboardInterrupt
wherever the interpreter happens to be -- in the recorder that could be inside a chunk
write), and SIGTERM (what a launcher or systemd sends) is as clean as Ctrl-C. Then the
node is destroyed (``destroy_node`` is where a node releases what it holds, e.g. the
recorder closes its bag) and ``rclpy.try_shutdown()`` runs. After the first signal the
default handlers are back: a second Ctrl-C or SIGTERM forces the exit.

Spinning. With ``run_node(..., direct=True)`` the node is spun by :class:`DirectSpinner`
instead of ``SingleThreadedExecutor.spin_once``: the executor rebuilds its wait set and
wraps every callback in a Task for *each message* (~100-200 us per callback on these
wheels), which is most of a lockstep step and caps a recorder at ~10k messages/s. The
direct spinner keeps one wait set over the node's subscriptions, timers and services,
and on each wake runs every ready timer and drains every ready subscription
(``take_message`` until empty). The executor still runs, polled without waiting every
0.25 s, for what the spinner leaves to it (QoS event handlers, clients, guard
conditions). Callbacks must be plain functions (no coroutines).

A node that finishes on its own (the player at the end of its bag, the sequencer at the
end of its task) sets ``self.exit_code`` to an int; the loop stops and that is the code.
A node that must first take what already sits in its subscription queues (the recorder)
defines ``drain(spin_once)``: after a signal, run_node calls it with a function that spins
once (argument: timeout in s); the node spins until it is idle, bounded by its own limit.

Exit codes: 0 after a requested shutdown (signal, Ctrl-C, ``rclpy.shutdown()`` elsewhere),
the node's ``exit_code`` when it set one, 1 when building the node or a callback raised,
2 for a bad command line (argparse) or parameter value.
"""

from __future__ import annotations

import argparse
import copy
import signal
import sys
import textwrap
import time
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from types import FrameType
from typing import Any

import rclpy
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.exceptions import InvalidHandle, ParameterUninitializedException
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.subscription import Subscription
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import remove_ros_args

from skillgraph.errors import SkillgraphError

__all__ = [
    "EXIT_ERROR",
    "EXIT_OK",
    "EXIT_USAGE",
    "SPIN_TIMEOUT_S",
    "DirectSpinner",
    "Param",
    "ParameterError",
    "declare_params",
    "parse_cli",
    "run_node",
]

EXIT_OK = 0
EXIT_ERROR = 1
EXIT_USAGE = 2
# How long one spin_once waits at most: the latency between a signal and the shutdown.
SPIN_TIMEOUT_S = 0.1


class ParameterError(SkillgraphError, ValueError):
    """A ROS parameter whose value has the wrong type or is out of range; names the parameter."""


@dataclass(frozen=True)
class Param:
    """One ROS parameter of a node: name, default (its type is the parameter's type), help.

    Supported defaults: bool, int, float, str and list of str. A float parameter also
    accepts an integer on the command line (``-p rate:=2``); a list parameter accepts a
    single string (``-p include:=/ee_pose``) as a one-element list and ``[]`` as empty.
    """

    name: str
    default: bool | int | float | str | list[str]
    description: str

    @property
    def kind(self) -> str:
        """The type as --help shows it: bool, int, float, str or string[]."""
        return "string[]" if isinstance(self.default, list) else type(self.default).__name__

    def help_line(self) -> str:
        return f"{self.name} ({self.kind}, default {self.default!r}): {self.description}"


def _coerce(param: Param, value: Any) -> Any:
    """The parameter's value as the default's Python type, or ParameterError."""
    default = param.default
    if value is None:  # not set, or set to an untyped empty list (`-p name:=[]`)
        return copy.copy(default)
    bad = ParameterError(f"parameter {param.name!r} must be a {param.kind}, got {value!r}")
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise bad
        return value
    if isinstance(default, int):
        if isinstance(value, bool) or not isinstance(value, int):
            raise bad
        return value
    if isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise bad
        return float(value)
    if isinstance(default, str):
        if not isinstance(value, str):
            raise bad
        return value
    if isinstance(default, list):
        if isinstance(value, str):
            return [value]
        if isinstance(value, (list, tuple)) and all(isinstance(v, str) for v in value):
            return list(value)
        raise bad
    raise TypeError(f"parameter {param.name!r}: unsupported default type {type(default).__name__}")


def declare_params(node: Node, params: Sequence[Param]) -> dict[str, Any]:
    """Declare ``params`` on ``node`` (with their descriptions) and return their values.

    Values are read once, here: ``--ros-args -p name:=value`` overrides apply, later
    ``ros2 param set`` calls do not change what the node uses. Raises ParameterError
    naming the parameter when an override has the wrong type.
    """
    values: dict[str, Any] = {}
    for p in params:
        # dynamic_typing: rclpy would otherwise type `[]` as a byte array and refuse
        # `-p rate:=2` for a float; _coerce checks the type instead, with a clear message.
        descriptor = ParameterDescriptor(description=p.description, dynamic_typing=True)
        initial = None if isinstance(p.default, list) and not p.default else p.default
        node.declare_parameter(p.name, initial, descriptor)
        try:
            value = node.get_parameter(p.name).value
        except ParameterUninitializedException:
            value = None
        values[p.name] = _coerce(p, value)
    return values


def parse_cli(
    argv: Sequence[str],
    description: str | None,
    parameters: Sequence[Param],
    *,
    prog: str | None = None,
    configure: Callable[[argparse.ArgumentParser], None] | None = None,
) -> argparse.Namespace:
    """Parse the non-ROS part of ``argv`` (``argv[0]`` is the program); ``--help`` exits 0.

    ``--ros-args ... [--]`` is removed before argparse sees the line (rclpy reads it in
    :func:`run_node`), so ``-p name:=value`` and ``-r from:=to`` pass through untouched.
    ``--help`` prints ``description`` and every parameter with its type, default and
    description. ``configure`` adds node-specific arguments (e.g. a positional bag path).
    Unknown arguments exit 2 with argparse's message.
    """
    args = list(argv)
    try:
        plain = remove_ros_args(args=args)[1:] if args else []
    except Exception as exc:  # noqa: BLE001 - rclpy's RCLInvalidROSArgsError; say it the argparse way
        print(f"{prog or 'node'}: error: invalid --ros-args: {exc}", file=sys.stderr)
        raise SystemExit(EXIT_USAGE) from None
    lines = ["parameters (set with --ros-args -p NAME:=VALUE):"]
    for p in parameters:
        lines += textwrap.wrap(p.help_line(), width=88, initial_indent="  ", subsequent_indent="      ")
    lines += [
        "  use_sim_time (bool, default False): built in; take time from /clock",
        "",
        "remap topics with --ros-args -r FROM:=TO; see ROS 2 'ros2 run' conventions.",
    ]
    parser = argparse.ArgumentParser(
        prog=prog or (args[0].rsplit("/", 1)[-1] if args else None),
        description=description,
        epilog="\n".join(lines),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    if configure is not None:
        configure(parser)
    return parser.parse_args(plain)


class DirectSpinner:
    """Spin one node's subscriptions, timers and services from one reused wait set.

    See the module docstring for why. Each :meth:`spin_once` waits (at most
    ``timeout_s``) until something is ready, then runs the ready timers, drains each
    ready subscription (up to ``batch`` messages per subscription and wake, so one flooded
    topic cannot starve the others) and answers the ready services. Entities the node
    creates or destroys later are picked up on the next call. The ``executor`` (which
    must hold the node) is polled without waiting every ``executor_period_s`` for the
    rest; it never sees the entities this spinner owns.
    """

    def __init__(self, node: Node, executor: Executor, *, executor_period_s: float = 0.25, batch: int = 256) -> None:
        self._node = node
        self._executor = executor
        self._period_ns = int(executor_period_s * 1e9)
        self._next_poll_ns = 0
        self._batch = int(batch)
        self._shape: tuple[int, int, int] | None = None
        self._wait_set: Any = None

    def spin_once(self, timeout_s: float) -> int:
        """Wait for work (at most ``timeout_s`` seconds) and do all of it; returns the callbacks run."""
        node = self._node
        subs = list(node.subscriptions)
        timers = list(node.timers)
        services = list(node.services)
        for entity in (*subs, *timers, *services):
            # The flag the executor sets while it has an entity's callback in flight: with it
            # set, its wait set leaves the entity out (Executor.can_execute), so the two never
            # compete for one message.
            entity._executor_event = True  # noqa: SLF001
        shape = (len(subs), len(timers), len(services))
        if shape != self._shape:
            self._wait_set = _rclpy.WaitSet(shape[0], 0, shape[1], 0, shape[2], 0, node.context.handle)
            self._shape = shape
        ws = self._wait_set
        ws.clear_entities()
        for sub in subs:
            ws.add_subscription(sub.handle)
        for tmr in timers:
            ws.add_timer(tmr.handle)
        for srv in services:
            ws.add_service(srv.handle)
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
                        request, header = srv.handle.service_take_request(srv.srv_type.Request)
                        if header is not None:
                            srv.send_response(srv.callback(request, srv.srv_type.Response()), header)
                            done += 1
                except InvalidHandle:
                    pass
        if time.monotonic_ns() >= self._next_poll_ns:
            self._executor.spin_once(timeout_sec=0)
            self._next_poll_ns = time.monotonic_ns() + self._period_ns
        return done

    def _drain(self, sub: Subscription) -> int:
        take = sub.handle.take_message
        msg_type, raw, callback = sub.msg_type, sub.raw, sub.callback
        with_info = sub._callback_type is Subscription.CallbackType.WithMessageInfo  # noqa: SLF001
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


class _StopFlag:
    """Set by SIGINT/SIGTERM; restores the default handlers so a second signal forces exit."""

    def __init__(self) -> None:
        self.signal_name: str | None = None
        self._previous: dict[int, Any] = {}

    def install(self) -> None:
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._previous[sig] = signal.signal(sig, self._handle)

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        self.signal_name = signal.Signals(signum).name
        signal.signal(signal.SIGINT, signal.default_int_handler)
        signal.signal(signal.SIGTERM, signal.SIG_DFL)

    def restore(self) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        self._previous.clear()

    def __bool__(self) -> bool:
        return self.signal_name is not None


def run_node(node_factory: Callable[[], Node], args: Sequence[str] | None = None, *, direct: bool = False) -> int:
    """Init rclpy with ``args``, build the node, spin it until shutdown; return the exit code.

    ``node_factory`` builds the node (a Node subclass is fine) in rclpy's default context.
    Spins with a SingleThreadedExecutor (the EventsExecutor wedged under load on these
    wheels), or with ``direct`` a :class:`DirectSpinner` over it. See the module
    docstring for signals and exit codes.
    """
    stop = _StopFlag()
    stop.install()
    try:
        rclpy.init(args=list(args) if args is not None else None, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as exc:  # noqa: BLE001 - e.g. a malformed --ros-args section
        stop.restore()
        rclpy.logging.get_logger("run_node").error(f"cannot initialise rclpy: {exc}")
        return EXIT_USAGE
    logger = rclpy.logging.get_logger("run_node")
    node: Node | None = None
    executor: SingleThreadedExecutor | None = None
    code = EXIT_OK
    try:
        node = node_factory()
        logger = node.get_logger()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        if direct:
            spin_once: Callable[[float], Any] = DirectSpinner(node, executor).spin_once
        else:
            spin_once = executor.spin_once
        while not stop and rclpy.ok():
            spin_once(SPIN_TIMEOUT_S)
            exit_code = getattr(node, "exit_code", None)
            if exit_code is not None:
                code = int(exit_code)
                break
        if stop:
            logger.info(f"{stop.signal_name}: shutting down")
            drain = getattr(node, "drain", None)
            if callable(drain) and rclpy.ok():
                drain(spin_once)
    except (KeyboardInterrupt, ExternalShutdownException):
        logger.info("shutting down")
    except ParameterError as exc:
        logger.error(str(exc))
        code = EXIT_USAGE
    except SkillgraphError as exc:
        # Our own errors say what and where; a traceback would only bury that.
        logger.error(f"{type(exc).__name__}: {exc}")
        code = EXIT_ERROR
    except Exception:  # noqa: BLE001 - report any failure of the node, then clean up
        logger.error("node failed:\n" + traceback.format_exc())
        code = EXIT_ERROR
    finally:
        try:
            if executor is not None:
                executor.shutdown(timeout_sec=1.0)
            if node is not None:
                node.destroy_node()
        except Exception:  # noqa: BLE001 - still shut rclpy down
            logger.error("destroying the node failed:\n" + traceback.format_exc())
            code = EXIT_ERROR
        finally:
            rclpy.try_shutdown()
            stop.restore()
    return code


def finish_run(node: Node, result: dict, result_path: str, table: str, linger_s: float) -> None:
    """End a node's run: write ``result`` as JSON to ``result_path`` (if set), print the table
    a person reads, and exit with code 0 after ``linger_s`` (so the last messages go out)."""
    import json

    if result_path:
        with open(result_path, "w") as f:
            f.write(json.dumps(result, indent=1) + "\n")
    print(table, flush=True)

    def _exit() -> None:
        node.exit_code = 0

    node.create_timer(linger_s, _exit)
