"""Helpers for topic-level tests: an isolated ROS domain, bounded node processes, bounded spinning.

Every test that touches DDS gets its own ``ROS_DOMAIN_ID`` (1..100, reserved with a lock
file by ``ros_nodes.runtime.domains``, so parallel pytest runs and launcher runs on this
machine never share one) and ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, in the
environment of the node processes it starts *and* of its in-process rclpy context. Nothing waits by sleeping and hoping:
:func:`wait_for` polls a predicate with a deadline, :meth:`RclpyContext.spin_until` spins
``spin_once`` with a deadline, and every process is stopped (SIGINT, then SIGKILL of its
whole process group) when the test ends, pass or fail.

    def test_something(ros_domain):
        rec = ros_domain.start_node(["skillgraph-record", "--ros-args", "-p", "output:=..."])
        with ros_domain.context() as ros:
            node = ros.node("probe")
            pub = node.create_publisher(...)
            ros.spin_until(lambda: pub.get_subscription_count() > 0, 10, "the recorder")
            ...
        assert rec.stop() == 0
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager, suppress
from pathlib import Path
from typing import TypeVar

import pytest

# The domain reservation and the in-process context are the project's own (the launcher and
# the benchmarks use them too); re-exported here for the tests.
from ros_nodes.runtime.context import RclpyContext
from ros_nodes.runtime.domains import domain_env, reserve_domain_id

__all__ = [
    "NodeProcess",
    "alive",
    "child_pids",
    "RclpyContext",
    "RosDomain",
    "reserve_domain_id",
    "ros_domain",
    "pids_in_domain",
    "script",
    "wait_for",
]

T = TypeVar("T")

STOP_TIMEOUT_S = 10.0


def wait_for(predicate: Callable[[], T], timeout: float, what: str = "condition", interval: float = 0.02) -> T:
    """Poll ``predicate`` until it returns something truthy (returned) or ``timeout`` s pass.

    Raises TimeoutError naming ``what``. For waiting on DDS in this process use
    :meth:`RclpyContext.spin_until`, which spins instead of sleeping.
    """
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() >= deadline:
            raise TimeoutError(f"timed out after {timeout:g} s waiting for {what}")
        time.sleep(interval)


def pids_in_domain(module: str, domain: int) -> list[int]:
    """Processes whose command line holds ``module`` (e.g. ``ros_nodes.``) running in ROS domain ``domain``."""
    pids = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            cmd = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode()
            env = (d / "environ").read_bytes().split(b"\0")
        except OSError:
            continue
        if module in cmd and f"ROS_DOMAIN_ID={domain}".encode() in env:
            pids.append(int(d.name))
    return pids


def script(name: str) -> str:
    """Path of a console script installed beside this interpreter (e.g. ``skillgraph-record``)."""
    path = Path(sys.executable).parent / name
    if not path.exists():
        raise FileNotFoundError(f"{path} not found: run `pip install -e .` to install the console scripts")
    return str(path)


class NodeProcess:
    """A node running as a subprocess in its own process group, output captured to a file."""

    def __init__(self, cmd: Sequence[str], env: dict[str, str], log_dir: Path, name: str) -> None:
        self.cmd = list(cmd)
        self.name = name
        self.log_path = log_dir / f"{name}.log"
        self._log = self.log_path.open("wb")
        # start_new_session: the node and anything it starts share a process group we can kill.
        self.proc = subprocess.Popen(
            self.cmd, env=env, stdout=self._log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
            start_new_session=True,
        )

    @property
    def pid(self) -> int:
        return self.proc.pid

    def output(self) -> str:
        """Everything the node printed so far (stdout and stderr)."""
        return self.log_path.read_text(encoding="utf-8", errors="replace")

    def poll(self) -> int | None:
        return self.proc.poll()

    def send_signal(self, sig: int) -> None:
        """Send ``sig`` to the node's process group (if it still runs)."""
        if self.proc.poll() is None:
            with suppress(ProcessLookupError):
                os.killpg(self.proc.pid, sig)

    def wait(self, timeout: float) -> int:
        """Exit code, waiting at most ``timeout`` s (TimeoutError with the node's output)."""
        try:
            return self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            raise TimeoutError(
                f"{self.name} did not exit within {timeout:g} s; output:\n{self.output()[-3000:]}") from None

    def stop(self, sig: int = signal.SIGINT, timeout: float = STOP_TIMEOUT_S) -> int:
        """Send ``sig``, wait up to ``timeout`` s, SIGKILL the group if needed; the exit code.

        A node that needed SIGKILL yields its negative code (-9), so a test asserting 0
        notices a shutdown that hung.
        """
        self.send_signal(sig)
        try:
            return self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.kill()
            return self.proc.returncode
        finally:
            self._reap_group()

    def kill(self) -> None:
        """SIGKILL the whole process group and reap the node."""
        self.send_signal(signal.SIGKILL)
        with suppress(ProcessLookupError, PermissionError):
            os.killpg(self.proc.pid, signal.SIGKILL)  # children left after the leader exited
        self.proc.wait(timeout=STOP_TIMEOUT_S)
        self._log.close()

    def _reap_group(self) -> None:
        # Children of the node (none today) must not outlive it.
        with suppress(ProcessLookupError, PermissionError):
            os.killpg(self.proc.pid, signal.SIGKILL)
        if not self._log.closed:
            self._log.close()


class RosDomain:
    """One test's isolated ROS 2 domain: its environment, its node processes, its contexts."""

    def __init__(self, domain_id: int, log_dir: Path) -> None:
        self.domain_id = domain_id
        self.log_dir = log_dir
        self.env = domain_env(domain_id)
        self.processes: list[NodeProcess] = []
        self._contexts: list[RclpyContext] = []

    def start_node(self, cmd: Sequence[str], name: str | None = None, env: dict[str, str] | None = None) -> NodeProcess:
        """Start ``cmd`` (``cmd[0]`` may be a console script name) in this domain."""
        cmd = list(cmd)
        if os.sep not in cmd[0]:
            with suppress(FileNotFoundError):
                cmd[0] = script(cmd[0])
        name = name or f"{Path(cmd[0]).name}-{len(self.processes)}"
        proc = NodeProcess(cmd, {**self.env, **(env or {})}, self.log_dir, name)
        self.processes.append(proc)
        return proc

    @contextmanager
    def context(self) -> Iterator[RclpyContext]:
        """An in-process rclpy context on this domain (closed when the block ends)."""
        ctx = RclpyContext(self.domain_id)
        self._contexts.append(ctx)
        try:
            yield ctx
        finally:
            self._contexts.remove(ctx)
            ctx.close()

    def stop_all(self) -> None:
        """SIGINT every node still running, then SIGKILL what did not exit in time."""
        running = [p for p in self.processes if p.poll() is None]
        for p in running:
            p.send_signal(signal.SIGINT)
        deadline = time.monotonic() + STOP_TIMEOUT_S
        for p in self.processes:
            with suppress(subprocess.TimeoutExpired):
                p.proc.wait(timeout=max(0.0, deadline - time.monotonic()))
            if p.poll() is None:
                p.kill()
            else:
                p._reap_group()
        for ctx in list(self._contexts):
            ctx.close()
        self._contexts.clear()


@pytest.fixture
def ros_domain(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[RosDomain]:
    """An isolated ROS domain for one test; every node it started is stopped afterwards."""
    # The in-process middleware reads these at context init, like the subprocesses do.
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    if "FASTRTPS_DEFAULT_PROFILES_FILE" in domain_env(0):
        monkeypatch.setenv("FASTRTPS_DEFAULT_PROFILES_FILE", domain_env(0)["FASTRTPS_DEFAULT_PROFILES_FILE"])
    monkeypatch.delenv("ROS_STATIC_PEERS", raising=False)
    monkeypatch.delenv("ROS_LOCALHOST_ONLY", raising=False)
    with reserve_domain_id() as domain_id:
        monkeypatch.setenv("ROS_DOMAIN_ID", str(domain_id))
        log_dir = tmp_path / "node-logs"
        log_dir.mkdir()
        domain = RosDomain(domain_id, log_dir)
        try:
            yield domain
        finally:
            domain.stop_all()


def child_pids(pid: int) -> list[int]:
    """The processes whose parent is ``pid`` (from /proc)."""
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                stat = (d / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:  # field 4: the parent's pid
                out.append(int(d.name))
    return out


def alive(pid: int) -> bool:
    """Is ``pid`` running (not gone, not a zombie)?"""
    try:
        return (Path("/proc") / str(pid) / "stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False
