"""Discovery on one host (``domain_env``: ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``): every
participant of a domain finds every other, and none in another domain.

In LOCALHOST mode rmw_fastrtps sends the participant announcements to 127.0.0.1 only, to the
discovery ports of participant ids 0..31 of the domain (its UDP transport's
``maxInitialPeersRange`` is 32), so a graph of up to 32 participants per domain (one per rclpy
context) finds itself; another domain's ports are never probed. Here ten participant processes
(more than a graph run has: five nodes, the launcher's monitor, a probe) must each see all ten
node names, and an in-process context in a second reserved domain must see none of them.

Each participant prints the node names it sees, one JSON line per change, to its log; the test
polls the logs with deadlines, and every process is stopped (SIGINT, then SIGKILL of its process
group) when the module's tests end, pass or fail.
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from ros_helpers import RclpyContext, RosDomain, reserve_domain_id, ros_domain  # noqa: F401 - ros_domain is a fixture

pytestmark = pytest.mark.slow  # separate node processes on DDS

N_PARTICIPANTS = 10
NAMES = [f"discovery_p{i}" for i in range(N_PARTICIPANTS)]
START_TIMEOUT_S = 90.0  # ten interpreters importing rclpy on a shared 2-core machine
DISCOVERY_TIMEOUT_S = 15.0  # after the last participant exists; typically 2-4 s here

_PARTICIPANT = """
import json, sys, rclpy
rclpy.init()
node = rclpy.create_node(sys.argv[1])
seen = None
try:
    while True:
        rclpy.spin_once(node, timeout_sec=0.05)
        names = sorted(name for name, _ in node.get_node_names_and_namespaces())
        if names != seen:
            seen = names
            print(json.dumps(names), flush=True)
except KeyboardInterrupt:
    pass
finally:
    node.destroy_node()
    rclpy.try_shutdown()
"""


def _history(output: str) -> list[list[str]]:
    """Every name list a participant printed (complete lines only)."""
    lines = output[:output.rfind("\n") + 1].splitlines()
    views = []
    for line in lines:
        try:
            value = json.loads(line)
        except ValueError:  # a traceback or a log line
            continue
        if isinstance(value, list):
            views.append(value)
    return views


class Crowd:
    def __init__(self, domain: RosDomain) -> None:
        self.domain = domain
        self.started = time.monotonic()
        self.procs = [domain.start_node([sys.executable, "-c", _PARTICIPANT, name], name=name) for name in NAMES]

    @property
    def domain_id(self) -> int:
        return self.domain.domain_id

    def histories(self) -> dict[str, list[list[str]]]:
        return {p.name: _history(p.output()) for p in self.procs}

    def views(self) -> dict[str, list[str] | None]:
        """What each participant sees now (None: no node yet)."""
        return {name: (h[-1] if h else None) for name, h in self.histories().items()}

    def check_alive(self) -> None:
        for p in self.procs:
            if p.poll() is not None:
                pytest.fail(f"participant {p.name} exited ({p.poll()}):\n{p.output()[-3000:]}")

    def wait(self, predicate: Callable[[dict[str, list[str] | None]], bool], timeout: float, what: str) -> float:
        """Poll until ``predicate(views)`` holds; the seconds it took. Fails naming what each sees."""
        start = time.monotonic()
        deadline = start + timeout
        while True:
            views = self.views()
            if predicate(views):
                return time.monotonic() - start
            self.check_alive()
            if time.monotonic() >= deadline:
                seen = "\n".join(f"  {name}: {len(v or [])} {v}" for name, v in views.items())
                pytest.fail(f"timed out after {timeout:g} s waiting for {what}; each participant sees:\n{seen}")
            time.sleep(0.05)


@pytest.fixture(scope="module")
def crowd(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Crowd]:
    """Ten participant processes in a reserved domain, started together, stopped at the end."""
    log_dir = tmp_path_factory.mktemp("discovery-logs")
    with reserve_domain_id() as domain_id:
        domain = RosDomain(domain_id, Path(log_dir))
        try:
            yield Crowd(domain)
        finally:
            domain.stop_all()


def test_every_participant_sees_all_ten(crowd: Crowd) -> None:
    crowd.wait(lambda views: all(v is not None for v in views.values()), START_TIMEOUT_S,
               "every participant to create its node")
    took = crowd.wait(lambda views: all(v == NAMES for v in views.values()), DISCOVERY_TIMEOUT_S,
                      f"every participant to see exactly the {N_PARTICIPANTS} node names")
    print(f"\nall {N_PARTICIPANTS} saw all {N_PARTICIPANTS}: {took:.1f} s after the last node existed, "
          f"{time.monotonic() - crowd.started:.1f} s after the start")


def test_another_domain_sees_none_of_them(crowd: Crowd, ros_domain: RosDomain) -> None:
    """An in-process context on a second reserved domain (the environment a test probe or the
    launcher's monitor has) sees only its own node, while one on the crowd's domain, in the same
    process over the same time, sees all ten and is seen by them."""
    assert ros_domain.domain_id != crowd.domain_id
    crowd.wait(lambda views: all(v is not None for v in views.values()), START_TIMEOUT_S,
               "every participant to create its node")
    outsider_saw: set[str] = set()
    with ros_domain.context() as outside, RclpyContext(crowd.domain_id) as inside:
        outsider = outside.node("discovery_outsider")
        insider = inside.node("discovery_insider")

        def names(node) -> set[str]:
            return {name for name, _ in node.get_node_names_and_namespaces()}

        deadline = time.monotonic() + DISCOVERY_TIMEOUT_S
        while True:
            inside.spin_once(0.01)
            outside.spin_once(0.01)
            outsider_saw |= names(outsider)
            insider_sees_all = set(NAMES) <= names(insider)
            crowd_sees_insider = all(v is not None and "discovery_insider" in v for v in crowd.views().values())
            if insider_sees_all and crowd_sees_insider:
                break
            crowd.check_alive()
            if time.monotonic() >= deadline:
                pytest.fail(f"the crowd's domain {crowd.domain_id} and an in-process context on it did not find "
                            f"each other in {DISCOVERY_TIMEOUT_S:g} s: the context sees {sorted(names(insider))}, "
                            f"the participants see {crowd.views()}")
        outsider_saw |= names(outsider)
    assert outsider_saw == {"discovery_outsider"}, f"domain {ros_domain.domain_id} saw domain {crowd.domain_id}'s nodes"
    leaked = {name for name, history in crowd.histories().items() for v in history if "discovery_outsider" in v}
    assert not leaked, f"participants in domain {crowd.domain_id} saw domain {ros_domain.domain_id}'s node: {leaked}"
