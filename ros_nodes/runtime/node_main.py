"""The ``main`` every skillgraph node shares: command line, parameters, spin, clean shutdown.

A node file looks like the ros2/examples minimal nodes, plus a parameter table -- a frozen
dataclass of :func:`param` fields -- that the node, ``--help`` and mypy all read, so they never
disagree::

    @dataclass(frozen=True)
    class Params:
        rate: float = param(1.0, "playback rate factor; 0 = as fast as possible", at_least=0)
        topics: list[str] = param([], "topics to replay (empty = all)")

    PARAMS = params_of(Params)  # the Param table: what --help lists, in field order

    class Player(Node):
        def __init__(self) -> None:
            super().__init__("player")
            self.p = read_params(self, Params)  # Params(rate=1.0, topics=[]) after overrides
            ...  # self.p.rate; a misspelt self.p.rat is a mypy error and an AttributeError

    def main(args: list[str] | None = None) -> int:
        argv = sys.argv if args is None else args
        parse_cli(argv, __doc__, PARAMS, prog="skillgraph-play")  # --help exits here
        return run_node(Player, argv)

Each value is typed (the default's type) and checked by its parameter's validator
(``at_least=``, ``above=``, ``one_of=``, or ``check=`` any callable answering the broken rule,
e.g. ``between(0, 65535)``) where it is declared: a refusal is a ParameterError (exit 2) naming the node,
the parameter, the value and the rule. Parameters are read once and read-only unless
``dynamic=True`` (the executor's safety limits, the refiner's ``enabled``: see :class:`Param`).

Shutdown. :func:`run_node` initialises rclpy *without* rclpy's own signal handlers and
installs Python handlers for SIGINT and SIGTERM that only set a flag; the spin loop
(``spin_once`` with a 0.1 s timeout) sees it and stops between two callbacks. So a
callback is never interrupted half-way (rclpy's handler re-raises KeyboardInterrupt
wherever the interpreter happens to be -- in the recorder that could be inside a chunk
write), and SIGTERM (what a launcher or systemd sends) is as clean as Ctrl-C. Then the
node is destroyed (``destroy_node`` is where a node releases what it holds, e.g. the
recorder closes its bag) and ``rclpy.try_shutdown()`` runs. After the first signal the
default Ctrl-C handler is back: a second Ctrl-C forces the exit (a second SIGTERM does not: see
``_StopFlag``).

Spinning. With ``run_node(..., direct=True)`` the node is spun by
:class:`~ros_nodes.runtime.spinner.DirectSpinner` (``spinner.py``: why, and the private rclpy
names it uses) instead of ``SingleThreadedExecutor.spin_once``. When the installed rclpy is
not the one the spinner was written against, run_node logs one warning and spins with the
executor instead: the node behaves the same, only slower per callback (``spinner.py`` says
why that, rather than failing).

A node that finishes on its own (the player at the end of its bag, the sequencer at the
end of its task) sets ``self.exit_code`` to an int; the loop stops and that is the code.
A node that must first take what already sits in its subscription queues (the recorder)
defines ``drain(spin_once)``: after a signal, run_node calls it with a function that spins
once (argument: timeout in s); the node spins until it is idle, bounded by its own limit.

Fault report. After the shutdown the node's ``counters`` (rejected and stale input, timeouts:
``skillgraph.wire.faults``) are written to ``$SKILLGRAPH_REPORT_DIR/<node>.json`` when the
launcher set that folder; the launcher sums them and says when a run cannot be trusted.

Managed nodes. The graph's nodes are lifecycle nodes (``ros_nodes.runtime.lifecycle``): built
unconfigured, then, with ``autostart`` (the default), configured and activated by run_node before
it spins; a failed transition then ends the run with the exit code below. With ``autostart:=false``
the node spins unconfigured until a lifecycle manager (the launcher) drives it.

Exit codes: 0 after a requested shutdown (signal, Ctrl-C, ``rclpy.shutdown()`` elsewhere),
the node's ``exit_code`` when it set one, 1 when building the node or a callback raised,
2 for a bad command line (argparse) or parameter value.
"""

from __future__ import annotations

import argparse
import copy
import os
import signal
import sys
import textwrap
import time
import traceback
from collections.abc import Callable, Sequence
from contextlib import suppress
from dataclasses import dataclass, field, fields, is_dataclass, replace
from types import FrameType
from typing import Any, Protocol, TypeVar, cast

import rclpy
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.exceptions import ParameterUninitializedException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import remove_ros_args

from ros_nodes.runtime.spinner import DirectSpinner, RclpyInternalsError
from skillgraph.atomic_write import write_text_atomic
from skillgraph.errors import SkillgraphError
from skillgraph.wire import faults

__all__ = [
    "EXIT_ERROR",
    "EXIT_OK",
    "EXIT_USAGE",
    "SPIN_TIMEOUT_S",
    "Check",
    "DirectSpinner",
    "Param",
    "ParameterError",
    "RclpyInternalsError",
    "Rule",
    "above",
    "at_least",
    "between",
    "declare_params",
    "finish_run",
    "one_of",
    "param",
    "params_of",
    "parse_cli",
    "parse_value",
    "positive",
    "read_params",
    "run_node",
    "steady_timer",
]

EXIT_OK = 0
EXIT_ERROR = 1
EXIT_USAGE = 2
# How long one spin_once waits at most: the latency between a signal and the shutdown.
SPIN_TIMEOUT_S = 0.1
# At shutdown, how long a node waits in all for its subscribers to acknowledge what it published.
ACK_WAIT_S = 1.0


class ParameterError(SkillgraphError, ValueError):
    """A ROS parameter whose value has the wrong type or is out of range; names the parameter."""


Check = Callable[[Any], str | None]  # a validator: the rule a value breaks, or None when it is fine


@dataclass(frozen=True)
class Rule:
    """A validator with a name: ``rule`` says what a value must be (``"must be >= 1"``), ``ok``
    tells whether it is; --help shows the rule. Any ``Check`` works as a ``Param.check``."""

    rule: str
    ok: Callable[[Any], bool]

    def __call__(self, value: Any) -> str | None:
        return None if self.ok(value) else self.rule


def at_least(low: float) -> Rule:
    return Rule(f"must be >= {low:g}", lambda v: v >= low)


def above(low: float) -> Rule:
    return Rule(f"must be > {low:g}", lambda v: v > low)


def positive() -> Rule:
    return above(0)


def between(low: float, high: float) -> Rule:
    return Rule(f"must be in [{low:g}, {high:g}]", lambda v: low <= v <= high)


def one_of(*choices: str) -> Rule:
    return Rule(f"must be one of {', '.join(choices)}", lambda v: v in choices)


# param()'s keywords hide these names inside it
_AT_LEAST, _ABOVE, _ONE_OF = at_least, above, one_of


@dataclass(frozen=True)
class Param:
    """One ROS parameter of a node: name, default (its type is the parameter's type), help,
    an optional validator ``check`` and whether it is ``dynamic``.

    Supported defaults: bool, int, float, str and list of str. A float parameter also
    accepts an integer on the command line (``-p rate:=2``); a list parameter accepts a
    single string (``-p include:=/ee_pose``) as a one-element list and ``[]`` as empty.
    ``check`` (a :class:`Rule` such as ``at_least(1)``, or any callable answering the broken
    rule or None) runs on the value once it is typed: a refusal is a ParameterError naming the
    node, the parameter, the value and the rule. A ``dynamic`` parameter may change while the
    node runs (declared writable, a new value checked before rclpy takes it; the node must read
    it live, not from its start-up snapshot); the others are read once and read-only.
    """

    name: str
    default: bool | int | float | str | list[str]
    description: str
    check: Check | None = None
    dynamic: bool = False

    @property
    def kind(self) -> str:
        """The type as --help shows it: bool, int, float, str or string[]."""
        return "string[]" if isinstance(self.default, list) else type(self.default).__name__

    @property
    def annotation(self) -> str:
        """The Python type of its values, as a dataclass field is annotated: bool, ..., list[str]."""
        return "list[str]" if isinstance(self.default, list) else type(self.default).__name__

    def help_line(self) -> str:
        rule = f" [{self.check.rule}]" if isinstance(self.check, Rule) else ""
        dynamic = " (dynamic)" if self.dynamic else ""
        return f"{self.name} ({self.kind}, default {self.default!r}): {self.description}{rule}{dynamic}"

    def validate(self, value: Any, node_name: str = "") -> Any:
        """``value`` (typed already) when ``check`` accepts it, else ParameterError."""
        broken = self.check(value) if self.check is not None else None
        if broken:
            where = f"node {node_name!r}: " if node_name else ""
            raise ParameterError(f"{where}parameter {self.name!r} {broken}, got {value!r}")
        return value


_PARAM_KEY = "skillgraph.param"  # where param() keeps a field's Param in the field's metadata
P = TypeVar("P")


def param(default: bool | int | float | str | list[str], description: str, *, check: Check | None = None,
          at_least: float | None = None, above: float | None = None, one_of: Sequence[str] = (),
          dynamic: bool = False) -> Any:
    """A field of a node's parameter dataclass, whose field name is the parameter's name::

        @dataclass(frozen=True)
        class Params:
            macro_step: int = param(16, "control steps per macro-step", at_least=1)

        PARAMS = params_of(Params)  # what --help lists and declare_params declares
        self.p = read_params(self, Params)  # in the node: self.p.macro_step, typed

    The validator: ``check`` (any :data:`Check`), or one of the common rules as a keyword:
    ``at_least=x`` (:func:`at_least`), ``above=x`` (:func:`above`), ``one_of=(...)`` (:func:`one_of`).
    """
    rules = [] if check is None else [check]
    if at_least is not None:
        rules.append(_AT_LEAST(at_least))
    if above is not None:
        rules.append(_ABOVE(above))
    if one_of:
        rules.append(_ONE_OF(*one_of))
    if len(rules) > 1:
        raise TypeError("param(): give one validator (check, at_least, above or one_of)")
    spec = Param("", default, description, rules[0] if rules else None, dynamic)
    if isinstance(default, list):
        frozen = tuple(default)
        return field(default_factory=lambda: list(frozen), metadata={_PARAM_KEY: spec})
    return field(default=default, metadata={_PARAM_KEY: spec})


def params_of(cls: type) -> tuple[Param, ...]:
    """The Param table of a frozen dataclass made of :func:`param` fields, in field order.
    TypeError when a field is not a param(), or its annotation is not its default's type."""
    if not is_dataclass(cls) or not cls.__dataclass_params__.frozen:  # type: ignore[attr-defined]
        raise TypeError(f"{cls.__name__}: a parameter table is a frozen dataclass")
    table = []
    for f in fields(cls):
        spec = f.metadata.get(_PARAM_KEY)
        if spec is None:
            raise TypeError(f"{cls.__name__}.{f.name}: not a param() field")
        annotation = f.type if isinstance(f.type, str) else getattr(f.type, "__name__", "")
        if not isinstance(f.type, (str, type)):  # list[str] written without `from __future__ import annotations`
            annotation = repr(f.type)
        if annotation != spec.annotation:
            raise TypeError(f"{cls.__name__}.{f.name}: annotated {annotation}, but the default "
                            f"{spec.default!r} is a {spec.annotation}")
        table.append(replace(spec, name=f.name))
    return tuple(table)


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


def parse_value(param: Param, value: Any, node_name: str = "") -> Any:
    """A raw parameter value (None: not set) typed as the default and checked by the validator."""
    return param.validate(_coerce(param, value), node_name)


def declare_params(node: Node, params: Sequence[Param]) -> dict[str, Any]:
    """Declare ``params`` on ``node`` (with their descriptions) and return their values.

    Values are read once, here: ``--ros-args -p name:=value`` overrides apply, typed and checked
    (:func:`parse_value`); a parameter that is not ``dynamic`` is declared read-only, so a later
    ``ros2 param set`` is refused (with rclpy's "read-only" reason) rather than accepted and
    ignored; a dynamic one's new value is checked the same way before rclpy takes it. Raises
    ParameterError naming the parameter when an override has the wrong type or breaks the rule.
    """
    values: dict[str, Any] = {}
    name = node.get_name()
    for p in params:
        # dynamic_typing: rclpy would otherwise type `[]` as a byte array and refuse
        # `-p rate:=2` for a float; _coerce checks the type instead, with a clear message.
        # read_only: values are read once, here; a `ros2 param set` that changed nothing but
        # answered "successful" would lie, so the set is refused instead.
        descriptor = ParameterDescriptor(description=p.description, dynamic_typing=True, read_only=not p.dynamic)
        initial = None if isinstance(p.default, list) and not p.default else p.default
        if not node.has_parameter(p.name):  # else declared by an earlier configure: read it again
            node.declare_parameter(p.name, initial, descriptor)
        try:
            value = node.get_parameter(p.name).value
        except ParameterUninitializedException:
            value = None
        values[p.name] = parse_value(p, value, name)
    dynamic = {p.name: p for p in params if p.dynamic}
    if dynamic:
        node.add_on_set_parameters_callback(lambda changes: _check_live(dynamic, changes, name))
    return values


def _check_live(dynamic: dict[str, Param], changes: Sequence[Any], node_name: str) -> SetParametersResult:
    """A ``ros2 param set`` of dynamic parameters: refused, with the reason, when a value breaks its rule."""
    for change in changes:
        p = dynamic.get(change.name)
        if p is None:
            continue
        try:
            parse_value(p, change.value, node_name)
        except ParameterError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
    return SetParametersResult(successful=True)


def read_params(node: Node, cls: type[P], on_change: Callable[[str, Any], None] | None = None) -> P:
    """Declare the parameters of the frozen dataclass ``cls`` (:func:`params_of`) on ``node``
    and return their values as an instance: ``self.p.macro_step``, typed for mypy, and a
    misspelt name an AttributeError. ParameterError as :func:`declare_params`.

    ``on_change(name, value)`` runs after a dynamic parameter took a new value (checked and
    typed): the node applies it there (the returned snapshot keeps the start-up value)."""
    table = params_of(cls)
    values = cls(**declare_params(node, table))
    dynamic = {p.name: p for p in table if p.dynamic}
    if on_change is not None and dynamic:
        def applied(changed: Sequence[Any]) -> None:
            for c in changed:
                if c.name in dynamic:
                    on_change(c.name, parse_value(dynamic[c.name], c.value, node.get_name()))
        node.add_post_set_parameters_callback(applied)
    return values


def parse_cli(
    argv: Sequence[str],
    description: str | None,
    parameters: Sequence[Param],
    *,
    prog: str | None = None,
    configure: Callable[[argparse.ArgumentParser], object] | None = None,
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
        "  autostart (bool, default True): built in for managed nodes; configure and activate at once",
        "      (false: wait for lifecycle_msgs ChangeState calls, as the launcher's manager makes them)",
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


class _Exiting(Protocol):
    """A node that ends its own run: it sets ``exit_code`` (which rclpy's Node lacks)."""

    exit_code: int | None


class _StopFlag:
    """Set by SIGINT/SIGTERM. A second Ctrl-C forces the exit; a second SIGTERM is ignored:
    a launcher that dies makes the kernel send one (``PR_SET_PDEATHSIG``) beside its own,
    and a node killed by it mid-shutdown would leave a bag without ``metadata.yaml``. A
    supervisor that must force it sends SIGKILL, as the launcher does after its grace period."""

    def __init__(self) -> None:
        self.signal_name: str | None = None
        self.received = 0  # stop signals received, the repeated ones too
        self._previous: dict[int, Any] = {}

    def install(self) -> None:
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._previous[sig] = signal.signal(sig, self._handle)

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        if self.signal_name is None:
            self.signal_name = signal.Signals(signum).name
        self.received += 1
        signal.signal(signal.SIGINT, signal.default_int_handler)

    def restore(self) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        self._previous.clear()

    def __bool__(self) -> bool:
        return self.signal_name is not None


def _direct_spin_once(node: Node, executor: SingleThreadedExecutor, logger: Any) -> Callable[[float], Any]:
    """A DirectSpinner's spin_once over ``node``, or the executor's (with a warning) when the
    installed rclpy is not the one the spinner was written against."""
    try:
        return DirectSpinner(node, executor).spin_once
    except RclpyInternalsError as exc:
        logger.warning(f"{exc}. Spinning with the standard executor instead (slower per callback).")
        return executor.spin_once


def namespaced_clock(args: Sequence[str]) -> list[str]:
    """``args`` with ``-r /clock:=<ns>/clock`` added when they put the node in namespace ``<ns>``
    (``-r __ns:=/robot1``) and do not remap the clock themselves.

    A sim in a namespace publishes ``<ns>/clock`` (its topics are relative), but rclpy's time
    source subscribes to the absolute ``/clock``: under ``use_sim_time`` every node of a
    namespaced graph would read time 0. With the remap each robot's nodes run on its own sim."""
    out, ns, clock_remapped, in_ros = list(args), None, False, False
    for i, a in enumerate(out):
        if a == "--ros-args":
            in_ros = True
        elif a == "--":
            in_ros = False
        elif in_ros and a in ("-r", "--remap") and i + 1 < len(out):
            rule = out[i + 1]
            if rule.startswith("__ns:="):
                ns = rule.split(":=", 1)[1].rstrip("/")
            elif rule.split(":=", 1)[0] in ("/clock", "clock"):
                clock_remapped = True
    if ns and not clock_remapped:
        out += ["--ros-args", "-r", f"/clock:={ns}/clock"]
    return out


SPINNER_ENV = "SKILLGRAPH_SPINNER"  # "events": rclpy's EventsExecutor instead (bench/graph_ab.py A/B)


def _spinner(node: Node, logger: Any, direct: bool) -> tuple[Any, Callable[[float], Any]]:
    """The node's executor and the spin_once the loop calls: the DirectSpinner (``direct``), the
    SingleThreadedExecutor, or with ``SKILLGRAPH_SPINNER=events`` rclpy's EventsExecutor."""
    if os.environ.get(SPINNER_ENV, "") == "events":
        from rclpy.experimental import EventsExecutor

        events = EventsExecutor()
        events.add_node(node)
        return events, events.spin_once
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    return executor, _direct_spin_once(node, executor, logger) if direct else executor.spin_once


def run_node(node_factory: Callable[[], Node], args: Sequence[str] | None = None, *, direct: bool = False) -> int:
    """Init rclpy with ``args``, build the node, spin it until shutdown; return the exit code.

    ``node_factory`` builds the node (a Node subclass is fine) in rclpy's default context.
    Spins with a SingleThreadedExecutor (the EventsExecutor wedged under load on these
    wheels), or with ``direct`` a :class:`DirectSpinner` over it (the executor alone, with a
    warning, on an rclpy the spinner was not written for). See the module docstring for
    signals and exit codes.
    """
    stop = _StopFlag()
    stop.install()
    try:
        rclpy.init(args=namespaced_clock(args if args is not None else sys.argv),
                   signal_handler_options=SignalHandlerOptions.NO)
    except Exception as exc:  # noqa: BLE001 - e.g. a malformed --ros-args section
        stop.restore()
        rclpy.logging.get_logger("run_node").error(f"cannot initialise rclpy: {exc}")
        return EXIT_USAGE
    logger = rclpy.logging.get_logger("run_node")
    node: Node | None = None
    node_name = ""
    executor: Any = None
    code = EXIT_OK
    try:
        node = node_factory()
        node_name = node.get_name()  # read now: the handle is gone after destroy_node
        logger = node.get_logger()
        executor, spin_once = _spinner(node, logger, direct)
        # A managed node (ros_nodes.runtime.lifecycle) with autostart configures and activates here.
        autostart = getattr(node, "autostart_now", None)
        failed = autostart() if callable(autostart) else None
        code = EXIT_OK if failed is None else failed
        while failed is None and not stop and rclpy.ok():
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
                _deliver_what_was_published(node)
                node.destroy_node()
        except Exception:  # noqa: BLE001 - still shut rclpy down
            logger.error("destroying the node failed:\n" + traceback.format_exc())
            code = EXIT_ERROR
        finally:
            rclpy.try_shutdown()
            stop.restore()
    if node is not None:
        _report(node_name, getattr(node, "counters", None) or {}, code, logger)
    return code


def _deliver_what_was_published(node: Node) -> None:
    """Wait (bounded) until every reliable subscriber acknowledged what ``node`` published: a
    writer destroyed with samples still unacknowledged loses them, and the recorder, stopped
    last, missed the executor's last pose target that way."""
    from rclpy.duration import Duration

    deadline = time.monotonic() + ACK_WAIT_S
    for pub in node.publishers:
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            return
        with suppress(Exception):  # a publisher of a context already shut down: nothing to deliver
            pub.wait_for_all_acked(Duration(nanoseconds=int(remaining * 1e9)))


def _report(node_name: str, counters: dict, code: int, logger: Any) -> None:
    """The node's fault report for the launcher (``skillgraph.wire.faults``); a node without
    ``counters`` reports none, but its report still says it shut down cleanly."""
    try:
        faults.write_report(node_name, counters, code)
    except OSError as exc:  # a read-only run folder: the launcher will miss the report and say so
        logger.error(f"cannot write the fault report: {exc}")


def steady_timer(node: Node, period_s: float, callback: Callable[[], Any]) -> Any:
    """A timer on the steady (wall, monotonic) clock. The graph's watchdogs, start-up waits
    and the free-running sim are timed in wall seconds: on the node's default clock they
    would follow ``/clock`` under ``use_sim_time:=true`` -- a clock the sim itself only
    starts once those timers fire, so nothing would ever run."""
    from rclpy.clock import Clock, ClockType

    return node.create_timer(period_s, callback, clock=Clock(clock_type=ClockType.STEADY_TIME))


def finish_run(node: Node, result: dict, result_path: str, table: str, linger_s: float) -> None:
    """End a node's run: write ``result`` as JSON to ``result_path`` (if set), print the table
    a person reads, and exit with code 0 after ``linger_s`` (so the last messages go out)."""
    import json

    if result_path:
        try:
            write_text_atomic(result_path, json.dumps(result, indent=1) + "\n")
        except OSError as exc:  # the launcher finds no result and says so; the table below still shows it
            node.get_logger().error(f"the result is not saved: {exc}")
    print(table, flush=True)

    def _exit() -> None:
        cast(_Exiting, node).exit_code = 0  # the finishing nodes (sequencer, sacq_bridge) declare it

    steady_timer(node, linger_s, _exit)
