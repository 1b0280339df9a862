"""DirectSpinner (ros_nodes/runtime/spinner.py): what it delivers, how it stops, and its guard.

In-process, one isolated ROS domain per test (``ros_domain``). Every wait is a bounded spin
of the spinner itself (:func:`spin_until`), never a sleep.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from typing import Any

import pytest
import rclpy
from rcl_interfaces.srv import ListParameters
from rclpy.executors import SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from std_msgs.msg import UInt32

from ros_helpers import RosDomain, ros_domain  # noqa: F401 - ros_domain is a fixture
from ros_nodes.runtime import spinner as spinner_mod
from ros_nodes.runtime.node_main import run_node
from ros_nodes.runtime.spinner import RCLPY_VERSION, DirectSpinner, RclpyInternalsError

TIMEOUT_S = 20.0  # generous: the machine is shared and DDS discovery is slow under load
N_MESSAGES = 300
# Every message kept until taken, so "every message, in order" is a fair demand.
KEEP_ALL = QoSProfile(depth=N_MESSAGES, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)


def spin_until(spinner: DirectSpinner, predicate: Callable[[], Any], what: str, timeout_s: float = TIMEOUT_S) -> int:
    """Spin ``spinner`` until ``predicate()`` holds; the callbacks it ran (TimeoutError after ``timeout_s``)."""
    deadline = time.monotonic() + timeout_s
    done = 0
    while not predicate():
        if time.monotonic() > deadline:
            raise TimeoutError(f"timed out after {timeout_s:g} s waiting for {what}")
        done += spinner.spin_once(0.05)
    return done


@pytest.fixture
def ros(ros_domain: RosDomain) -> Iterator[Any]:  # noqa: F811 - the fixture, used
    with ros_domain.context() as ctx:
        yield ctx


@pytest.fixture
def spun(ros: Any) -> Iterator[tuple[Node, SingleThreadedExecutor]]:
    """A node for the spinner, with an executor of its own (the spinner polls it), in ``ros``'s context."""
    node = rclpy.create_node("spun", context=ros.context)
    executor = SingleThreadedExecutor(context=ros.context)
    executor.add_node(node)
    try:
        yield node, executor
    finally:
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()


def test_typed_and_raw_subscriptions_get_every_message_in_order(ros: Any, spun: tuple) -> None:
    node, executor = spun
    typed: list[int] = []
    raw: list[bytes] = []
    node.create_subscription(UInt32, "/counter", lambda m: typed.append(m.data), KEEP_ALL)
    node.create_subscription(UInt32, "/counter", raw.append, KEEP_ALL, raw=True)
    # A small batch, so the messages take many wakes; the executor polled on every wake.
    spinner = DirectSpinner(node, executor, executor_period_s=0.0, batch=16)
    pub = ros.node("talker").create_publisher(UInt32, "/counter", KEEP_ALL)
    spin_until(spinner, lambda: pub.get_subscription_count() >= 2, "both subscriptions to match")
    for i in range(N_MESSAGES):
        pub.publish(UInt32(data=i))
    done = spin_until(spinner, lambda: len(typed) >= N_MESSAGES and len(raw) >= N_MESSAGES, "every message")
    assert typed == list(range(N_MESSAGES))
    assert all(isinstance(r, bytes) for r in raw)
    assert [deserialize_message(r, UInt32).data for r in raw] == list(range(N_MESSAGES))
    # The spinner ran every callback itself: the executor it polls took none of them.
    assert done == 2 * N_MESSAGES


def test_a_subscription_with_message_info_gets_it(ros: Any, spun: tuple) -> None:
    node, executor = spun
    got: list[tuple[int, dict]] = []
    node.create_subscription(UInt32, "/with_info", lambda m, info: got.append((m.data, info)), KEEP_ALL)
    spinner = DirectSpinner(node, executor)
    pub = ros.node("talker").create_publisher(UInt32, "/with_info", KEEP_ALL)
    spin_until(spinner, lambda: pub.get_subscription_count() >= 1, "the subscription to match")
    for i in range(3):
        pub.publish(UInt32(data=i))
    spin_until(spinner, lambda: len(got) >= 3, "three messages")
    assert [data for data, _ in got] == [0, 1, 2]
    for _, info in got:
        assert info["source_timestamp"] > 0
        assert info["received_timestamp"] >= info["source_timestamp"]
    assert [info["publication_sequence_number"] for _, info in got] == [1, 2, 3]


def test_a_timer_fires(spun: tuple) -> None:
    node, executor = spun
    ticks: list[int] = []
    node.create_timer(0.01, lambda: ticks.append(len(ticks)))
    spinner = DirectSpinner(node, executor)
    done = spin_until(spinner, lambda: len(ticks) >= 3, "three timer ticks")
    assert ticks[:3] == [0, 1, 2]
    assert done == len(ticks)


def test_a_service_is_answered(ros: Any, spun: tuple) -> None:
    node, executor = spun
    node.declare_parameter("answer", 42)
    spinner = DirectSpinner(node, executor)  # owns the node's parameter services
    client = ros.node("asker").create_client(ListParameters, "/spun/list_parameters")
    spin_until(spinner, client.service_is_ready, "the parameter service")
    future = client.call_async(ListParameters.Request())

    def answered() -> bool:
        ros.spin_once(0.0)  # the client's node: its response callback
        return future.done()

    spin_until(spinner, answered, "the response")
    assert "answer" in future.result().result.names


def test_it_stops_cleanly_when_a_callback_shuts_the_context_down(ros: Any, spun: tuple) -> None:
    node, executor = spun
    ticks: list[int] = []

    def tick() -> None:
        ticks.append(1)
        if len(ticks) == 3:
            ros.context.shutdown()

    node.create_timer(0.01, tick)
    # Period 0: the executor would be polled right after the callback that shut down.
    spinner = DirectSpinner(node, executor, executor_period_s=0.0)
    spin_until(spinner, lambda: not ros.context.ok(), "the shutdown")
    assert len(ticks) == 3
    t0 = time.monotonic()
    assert spinner.spin_once(5.0) == 0  # nothing more to do, and no wait for it
    assert time.monotonic() - t0 < 1.0


# --------------------------------------------------------------------------- the guard


def test_it_refuses_another_rclpy_version_naming_both(spun: tuple, monkeypatch: pytest.MonkeyPatch) -> None:
    node, executor = spun
    monkeypatch.setattr(spinner_mod, "installed_rclpy_version", lambda: "7.2.0")
    with pytest.raises(RclpyInternalsError) as err:
        DirectSpinner(node, executor)
    message = str(err.value)
    assert "7.2.0" in message and RCLPY_VERSION in message
    assert "direct=False" in message and f"=={RCLPY_VERSION}" in message


def test_it_refuses_an_rclpy_of_unknown_version(spun: tuple, monkeypatch: pytest.MonkeyPatch) -> None:
    node, executor = spun
    monkeypatch.setattr(spinner_mod, "installed_rclpy_version", lambda: None)
    with pytest.raises(RclpyInternalsError, match="unknown version") as err:
        DirectSpinner(node, executor)
    assert f"written against rclpy {RCLPY_VERSION}" in str(err.value)


def test_the_installed_version_is_read_from_the_pip_metadata() -> None:
    assert spinner_mod.installed_rclpy_version() == RCLPY_VERSION


def test_it_refuses_an_rclpy_without_the_c_wait_set(spun: tuple, monkeypatch: pytest.MonkeyPatch) -> None:
    node, executor = spun
    with monkeypatch.context() as m:  # undone before the executor needs it again
        m.delattr(rclpy_implementation, "WaitSet")
        with pytest.raises(RclpyInternalsError) as err:
            DirectSpinner(node, executor)
    message = str(err.value)
    assert "WaitSet" in message
    assert f"written against rclpy {RCLPY_VERSION}" in message and f"installed rclpy is {RCLPY_VERSION}" in message


def test_it_refuses_an_entity_without_the_executor_flag(spun: tuple) -> None:
    node, executor = spun
    sub = node.create_subscription(UInt32, "/flagless", lambda m: None, 10)
    del sub._executor_event  # what a renamed private attribute looks like
    with pytest.raises(RclpyInternalsError, match=r"Subscription\._executor_event"):
        DirectSpinner(node, executor)


def test_an_entity_added_later_is_checked_too(spun: tuple) -> None:
    node, executor = spun
    spinner = DirectSpinner(node, executor)
    spinner.spin_once(0.0)
    sub = node.create_subscription(UInt32, "/later", lambda m: None, 10)
    del sub._callback_type
    with pytest.raises(RclpyInternalsError, match=r"Subscription\._callback_type"):
        spinner.spin_once(0.0)


# --------------------------------------------------------------------------- run_node's choice


class _Finisher(Node):
    """Sets its exit code on the third timer tick: run_node returns it."""

    def __init__(self) -> None:
        super().__init__("finisher")
        self.ticks = 0
        self.exit_code: int | None = None
        self.create_timer(0.01, self._tick)

    def _tick(self) -> None:
        self.ticks += 1
        if self.ticks == 3:
            self.exit_code = 7


@pytest.mark.usefixtures("ros_domain")
def test_run_node_spins_directly(capfd: pytest.CaptureFixture[str]) -> None:
    assert run_node(_Finisher, ["finisher"], direct=True) == 7
    assert "standard executor" not in capfd.readouterr().err


@pytest.mark.usefixtures("ros_domain")
def test_run_node_falls_back_to_the_executor_with_a_warning(
    monkeypatch: pytest.MonkeyPatch, capfd: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setattr(spinner_mod, "installed_rclpy_version", lambda: "7.2.0")
    assert run_node(_Finisher, ["finisher"], direct=True) == 7
    err = capfd.readouterr().err
    assert "7.2.0" in err and RCLPY_VERSION in err and "standard executor" in err
