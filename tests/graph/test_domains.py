"""ROS domain reservation (ros_nodes/runtime/domains.py): one id to one holder, freed however the holder ends.

Every test uses a lock folder of its own (``tmp_path``), so it neither takes nor waits for
the ids that other tests and runs on this machine hold. Child processes are bounded: they
report through a file polled with a deadline, and are killed if still running at the end.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from ros_helpers import wait_for
from ros_nodes.runtime.domains import DomainError, DomainReservation, reserve_domain_id, try_reserve

CHILD_TIMEOUT_S = 30.0
IDS = range(1, 9)


def _free(domain_id: int, lock_dir: Path) -> bool:
    reservation = try_reserve(domain_id, lock_dir)
    if reservation is None:
        return False
    reservation.release()
    return True


# What every child runs first: ``tell(domain_id)`` reports the id it reserved.
CHILD_PREAMBLE = """
import sys
from pathlib import Path
from ros_nodes.runtime.domains import hold_domain_id, reserve_domain_id
lock_dir, report = Path(sys.argv[1]), Path(sys.argv[2])
def tell(domain_id):
    report.with_suffix(".tmp").write_text(str(domain_id))
    report.with_suffix(".tmp").rename(report)  # whole, or not there
"""


@pytest.fixture
def child(tmp_path: Path) -> Iterator[Callable[[str], tuple[subprocess.Popen, int]]]:
    """Start a Python child running ``body`` (which reserves an id in ``tmp_path/locks`` and
    tells it); returns (process, id). Killed at the end of the test if still running."""
    procs: list[subprocess.Popen] = []

    def start(body: str) -> tuple[subprocess.Popen, int]:
        report = tmp_path / f"child-{len(procs)}.id"
        code = CHILD_PREAMBLE + textwrap.dedent(body)
        proc = subprocess.Popen([sys.executable, "-c", code, str(tmp_path / "locks"), str(report)],
                                stdin=subprocess.PIPE, text=True)
        procs.append(proc)
        wait_for(lambda: report.exists() or proc.poll() is not None, CHILD_TIMEOUT_S, "the child's domain id")
        assert report.exists(), f"the child exited with {proc.returncode} before reserving"
        return proc, int(report.read_text())

    yield start
    for proc in procs:
        if proc.poll() is None:
            proc.kill()
        proc.wait(timeout=CHILD_TIMEOUT_S)


def test_two_reservations_never_get_the_same_id(tmp_path: Path) -> None:
    with reserve_domain_id(IDS, tmp_path) as a, reserve_domain_id(IDS, tmp_path) as b:
        assert a != b
        assert not _free(a, tmp_path) and not _free(b, tmp_path)


def test_every_id_can_be_held_once_and_then_there_is_none(tmp_path: Path) -> None:
    reservations = [try_reserve(i, tmp_path) for i in IDS]
    try:
        assert all(isinstance(r, DomainReservation) for r in reservations)
        assert [try_reserve(i, tmp_path) for i in IDS] == [None] * len(IDS)
        with pytest.raises(DomainError, match="every ROS domain id"), reserve_domain_id(IDS, tmp_path):
            pass
    finally:
        for r in reservations:
            if r is not None:
                r.release()


def test_the_lock_is_released_when_the_block_ends(tmp_path: Path) -> None:
    with reserve_domain_id(IDS, tmp_path) as domain_id:
        assert not _free(domain_id, tmp_path)
    assert _free(domain_id, tmp_path)
    with pytest.raises(RuntimeError, match="boom"), reserve_domain_id(IDS, tmp_path) as domain_id:
        raise RuntimeError("boom")
    assert _free(domain_id, tmp_path)


def test_a_release_is_idempotent(tmp_path: Path) -> None:
    reservation = try_reserve(3, tmp_path)
    assert reservation is not None and reservation.held
    reservation.release()
    reservation.release()
    assert not reservation.held and _free(3, tmp_path)


def test_another_process_holding_an_id_keeps_it_until_it_exits(tmp_path: Path, child) -> None:
    # The child holds its id for the block, until we close its stdin.
    proc, domain_id = child("""
        with reserve_domain_id(range(1, 9), lock_dir) as domain_id:
            tell(domain_id)
            sys.stdin.read()
    """)
    locks = tmp_path / "locks"
    assert not _free(domain_id, locks)
    with reserve_domain_id(IDS, locks) as mine:
        assert mine != domain_id
    proc.stdin.close()
    assert proc.wait(timeout=CHILD_TIMEOUT_S) == 0
    assert _free(domain_id, locks)


def test_an_id_held_for_the_process_lifetime_is_released_at_exit(tmp_path: Path, child) -> None:
    proc, domain_id = child("""
        tell(hold_domain_id(range(1, 9), lock_dir))
        sys.stdin.read()  # until we close it: then a normal exit
    """)
    locks = tmp_path / "locks"
    assert not _free(domain_id, locks)
    proc.stdin.close()
    assert proc.wait(timeout=CHILD_TIMEOUT_S) == 0
    assert _free(domain_id, locks)


def test_a_process_killed_while_holding_an_id_frees_it(tmp_path: Path, child) -> None:
    proc, domain_id = child("""
        tell(hold_domain_id(range(1, 9), lock_dir))
        sys.stdin.read()
    """)
    locks = tmp_path / "locks"
    assert not _free(domain_id, locks)
    proc.send_signal(signal.SIGKILL)  # no atexit, no finally: only the kernel releases it
    assert proc.wait(timeout=CHILD_TIMEOUT_S) == -signal.SIGKILL
    assert _free(domain_id, locks)


def test_nodes_announce_themselves_often_and_a_users_own_profile_is_kept():
    # Fast DDS's default announcement period let a participant match a later one ~3 s late.
    import xml.etree.ElementTree as ET

    from ros_nodes.runtime.domains import DISCOVERY_PROFILE, domain_env

    env = domain_env(7, base={})
    assert env["FASTRTPS_DEFAULT_PROFILES_FILE"] == str(DISCOVERY_PROFILE) and DISCOVERY_PROFILE.is_file()
    ns = {"d": "http://www.eprosima.com"}
    lease = ET.parse(DISCOVERY_PROFILE).find(".//d:leaseAnnouncement", ns)
    assert lease is not None
    period_s = float(lease.find("d:sec", ns).text) + float(lease.find("d:nanosec", ns).text) / 1e9
    assert period_s <= 0.5
    users = domain_env(7, base={"FASTDDS_DEFAULT_PROFILES_FILE": "mine.xml"})
    assert "FASTRTPS_DEFAULT_PROFILES_FILE" not in users and users["FASTDDS_DEFAULT_PROFILES_FILE"] == "mine.xml"
