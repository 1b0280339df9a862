"""A ROS domain of one's own: the one way to reserve a ``ROS_DOMAIN_ID``, and a bounded context on it.

Every graph this project starts on this machine -- a test's, a benchmark's, a
``skillgraph run`` -- runs in its own domain, so two of them never see each other's topics.
An id is reserved by ``flock``-ing its lock file ``<tmp>/skillgraph-ros-domains/<id>.lock``
(ids 1..100). The kernel drops the lock when the holder closes it or dies, however it dies,
so a killed run never leaves an id reserved and nothing needs cleaning up. The lock file
descriptor is not inherited by child processes (Python opens files non-inheritable), so
the reservation is the reserving process's; it holds it while its nodes run.

    with reserve_domain_id() as domain_id:      # for a block: a test, one launcher run
        ...
    domain_id = hold_domain_id()                 # for the rest of this process

:class:`RclpyContext` is an in-process rclpy context on one domain, with spinning bounded
by deadlines (``spin_until``, ``spin_for``): what tests and benchmarks use to talk to the
nodes they started.
"""

from __future__ import annotations

import atexit
import fcntl
import itertools
import os
import tempfile
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path

from skillgraph.errors import SkillgraphError

# Fast DDS participant announcements every 0.5 s (see the file): without it a participant
# sometimes matched a later one ~3 s late, after a short run had ended.
DISCOVERY_PROFILE = Path(__file__).with_name("fastdds_discovery.xml")

__all__ = [
    "DISCOVERY_PROFILE",
    "DOMAIN_IDS",
    "LOCK_DIR",
    "DomainError",
    "DomainReservation",
    "domain_env",
    "hold_domain_id",
    "join_domain_id",
    "reserve_domain_id",
    "reserve_shared_domain_id",
    "try_reserve",
    "use_domain_id",
]

# The ids handed out (ROS 2 allows 0..232 on Linux; 0 is everybody's default, so never it).
DOMAIN_IDS = range(1, 101)
LOCK_DIR = Path(tempfile.gettempdir()) / "skillgraph-ros-domains"
_counter = itertools.count()
_held_here: set[int] = set()  # ids this process holds (a second flock of one's own lock would fail)


class DomainError(SkillgraphError):
    """No ROS domain id could be reserved; names the ids and the lock folder."""


class DomainReservation:
    """One reserved domain id: held until :meth:`release` (or the process ends). A context manager."""

    def __init__(self, domain_id: int, fd: int) -> None:
        self.domain_id = domain_id
        self._fd: int | None = fd

    @property
    def held(self) -> bool:
        return self._fd is not None

    def release(self) -> None:
        """Give the id back. Idempotent."""
        if self._fd is None:
            return
        fd, self._fd = self._fd, None
        _held_here.discard(self.domain_id)
        try:
            fcntl.flock(fd, fcntl.LOCK_UN)
        finally:
            os.close(fd)

    def share(self) -> None:
        """Turn this whole reservation into a share (``join_domain_id``): the launchers of a
        split graph may then join the id, while whole-graph runs stay out of it."""
        if self._fd is not None:
            fcntl.flock(self._fd, fcntl.LOCK_SH)

    def __enter__(self) -> DomainReservation:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()

    def __repr__(self) -> str:
        return f"DomainReservation({self.domain_id}, {'held' if self.held else 'released'})"


def try_reserve(domain_id: int, lock_dir: Path = LOCK_DIR, shared: bool = False) -> DomainReservation | None:
    """Reserve exactly ``domain_id``, or None when another holder (any process, this one too) has it.
    ``shared``: a share of it, for a launcher starting part of a graph whose other parts other
    launchers start in the same domain; shares coexist, and exclude a whole reservation."""
    lock_dir.mkdir(parents=True, exist_ok=True)
    try:
        fd = os.open(lock_dir / f"{domain_id}.lock", os.O_CREAT | os.O_RDWR, 0o600)
    except OSError:  # e.g. a lock file of another user: not ours to take
        return None
    try:
        fcntl.flock(fd, (fcntl.LOCK_SH if shared else fcntl.LOCK_EX) | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        return None
    _held_here.add(domain_id)
    return DomainReservation(domain_id, fd)


@contextmanager
def use_domain_id(domain_id: int, lock_dir: Path = LOCK_DIR) -> Iterator[int]:
    """Use exactly ``domain_id`` for the block: reserved here unless this process holds it
    already (a test that reserved it and hands it on). DomainError when another process
    holds it -- two runs on one domain would mix their topics and results."""
    if domain_id in _held_here:
        yield domain_id
        return
    reservation = try_reserve(domain_id, lock_dir)
    if reservation is None:
        raise DomainError(f"ROS domain {domain_id} is in use by another skillgraph run or test on this machine "
                          f"(lock {lock_dir / f'{domain_id}.lock'}); choose another id or let one be picked")
    with reservation:
        yield domain_id


@contextmanager
def join_domain_id(domain_id: int, lock_dir: Path = LOCK_DIR) -> Iterator[int]:
    """Share ``domain_id`` with the other launchers of one graph split over processes or hosts
    (``skillgraph run --nodes ... --join-domain ID``). DomainError when a whole-graph run or
    test holds it: joining would mix this graph's topics into that run's."""
    reservation = try_reserve(domain_id, lock_dir, shared=True)
    if reservation is None:
        raise DomainError(f"ROS domain {domain_id} is reserved by a whole-graph skillgraph run or test on this "
                          f"machine (lock {lock_dir / f'{domain_id}.lock'}); join another domain")
    with reservation:
        yield domain_id


def _reserve_free(ids: Sequence[int], lock_dir: Path) -> DomainReservation:
    # Start from a pid-derived id, so processes started together start apart.
    start = (os.getpid() * 7 + next(_counter)) % len(ids)
    for i in range(len(ids)):
        reservation = try_reserve(ids[(start + i) % len(ids)], lock_dir)
        if reservation is not None:
            return reservation
    raise DomainError(f"every ROS domain id in {ids} is reserved (lock files in {lock_dir})")


@contextmanager
def reserve_domain_id(ids: Sequence[int] = DOMAIN_IDS, lock_dir: Path = LOCK_DIR) -> Iterator[int]:
    """A ROS domain id that nobody else on this machine holds, reserved for the block.

    Raises DomainError when every id in ``ids`` is held.
    """
    with _reserve_free(ids, lock_dir) as reservation:
        yield reservation.domain_id


@contextmanager
def reserve_shared_domain_id(ids: Sequence[int] = DOMAIN_IDS, lock_dir: Path = LOCK_DIR) -> Iterator[int]:
    """A free id, reserved and then shared for the block: for a graph split over several
    launchers (each joins it with ``join_domain_id``) that no whole-graph run may enter."""
    with _reserve_free(ids, lock_dir) as reservation:
        reservation.share()
        yield reservation.domain_id


def hold_domain_id(ids: Sequence[int] = DOMAIN_IDS, lock_dir: Path = LOCK_DIR) -> int:
    """Reserve a free ROS domain id for the rest of this process (released at exit, or when it dies)."""
    reservation = _reserve_free(ids, lock_dir)
    atexit.register(reservation.release)  # also keeps the reservation referenced
    return reservation.domain_id


def domain_env(domain_id: int, base: Mapping[str, str] | None = None, joined: bool = False) -> dict[str, str]:
    """The environment of a node process isolated on ``domain_id``: discovery on this host
    only, unbuffered, uncoloured logs. ``ROS_STATIC_PEERS`` and the deprecated
    ``ROS_LOCALHOST_ONLY`` are dropped: either would widen or conflict with the range.
    ``joined`` (part of a graph split over hosts): the discovery range and static peers are
    the user's (``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET``, ``ROS_STATIC_PEERS``), LOCALHOST if unset.

    LOCALHOST (rmw_fastrtps 8.4): no multicast; announcements go to 127.0.0.1 only, to the
    discovery ports of participant ids 0..31 of the domain (its UDP transport's
    ``maxInitialPeersRange`` is 32, not Fast DDS's default 4), so up to 32 participants (rclpy
    contexts with a node) per domain find each other; tests/graph/test_discovery.py checks ten."""
    env = dict(os.environ if base is None else base)
    # Fast DDS reads its default profile from either name; a user's own profile is kept.
    if not (env.get("FASTRTPS_DEFAULT_PROFILES_FILE") or env.get("FASTDDS_DEFAULT_PROFILES_FILE")):
        env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(DISCOVERY_PROFILE)
    peers = env.get("ROS_STATIC_PEERS")
    reach = env.get("ROS_AUTOMATIC_DISCOVERY_RANGE") or "LOCALHOST"
    env.update(ROS_DOMAIN_ID=str(domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE=reach if joined else "LOCALHOST",
               PYTHONUNBUFFERED="1", RCUTILS_COLORIZED_OUTPUT="0", RCUTILS_LOGGING_BUFFERED_STREAM="0")
    env.pop("ROS_STATIC_PEERS", None)
    env.pop("ROS_LOCALHOST_ONLY", None)
    if joined and peers:
        env["ROS_STATIC_PEERS"] = peers
    return env


def client_domain(domain_id: int | None) -> int:
    """The domain a client of a running graph joins (``domain_id``, else ROS_DOMAIN_ID, else 0), with
    this process's discovery set as the graph's (:func:`domain_env`) where the user has not set it:
    read by ``rclpy.init``, so call this first."""
    domain = int(os.environ.get("ROS_DOMAIN_ID", "0")) if domain_id is None else int(domain_id)
    env = domain_env(domain)
    for key in ("ROS_AUTOMATIC_DISCOVERY_RANGE", "FASTRTPS_DEFAULT_PROFILES_FILE"):
        if key in env:
            os.environ.setdefault(key, env[key])
    return domain
