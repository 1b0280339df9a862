"""The playback schedule of ``skillgraph-play`` (``ros_nodes.player``): which message is due when.

ROS-free. :class:`Playback` is the player's state machine -- start-up wait, start delay,
free-running at a rate factor or lock-stepped, the wait for the last deliveries -- which the
node drives from one steady-clock timer (:meth:`Playback.tick`) and its lockstep subscription
(:meth:`Playback.on_ack`). Both return when to tick next (a ``time.monotonic_ns`` time); the
node only sleeps until then and lends the publishing and the questions about its endpoints as
plain callables. The player's docstring says what the modes and waits mean to a user.

Around it: :class:`PlaybackConfig` (the node's parameters, checked), :func:`open_bag` (a bag
checked before rosbags opens it), :func:`select_connections` (what to replay), and
:func:`step_key` / :func:`stamp_order` (what a lockstep step is under ``step_by``).
"""

from __future__ import annotations

import re
import struct
import time
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rosbags.highlevel import AnyReader
from rosbags.interfaces import Connection

from skillgraph.bags.rosbag import check_bag_chunks
from skillgraph.bags.selection import compile_patterns, matches
from skillgraph.errors import BagError

__all__ = [
    "STAMPED_TYPES",
    "Item",
    "Playback",
    "PlaybackConfig",
    "open_bag",
    "select_connections",
    "stamp_order",
    "step_key",
]

Item = tuple[Connection, int, bytes]  # (connection, log time in ns, raw CDR), as rosbags yields them

# Types whose CDR starts with a stamp (std_msgs/Header or builtin_interfaces/Time first).
STAMPED_TYPES = frozenset({
    "geometry_msgs/msg/PoseStamped", "sensor_msgs/msg/JointState", "sensor_msgs/msg/Image",
    "diagnostic_msgs/msg/DiagnosticArray", "rosgraph_msgs/msg/Clock", "skillgraph_interfaces/msg/SequencerProgress",
})

BATCH = 200  # messages per tick at rate 0: the node's other callbacks still get their turn
END_LINGER_NS = 200_000_000  # let the middleware send the last best-effort samples
POLL_NS = 10_000_000  # while waiting on the graph (subscribers, acknowledgements): look again this often
_NON_NEGATIVE = ("lockstep_timeout_s", "clock_rate_hz", "start_timeout_s", "start_delay_s", "ack_timeout_s")


@dataclass(frozen=True)
class PlaybackConfig:
    """What the player was asked for: the bag, the selection, the pacing and the waits."""

    bag: Path
    patterns: tuple[re.Pattern[str], ...] = ()
    rate: float = 1.0
    lockstep: bool = False
    lockstep_topic: str = ""
    lockstep_timeout_s: float = 1.0
    step_by: str = "log_time"
    clock_rate_hz: float = 100.0
    start_timeout_s: float = 10.0
    start_delay_s: float = 0.0
    ack_timeout_s: float = 5.0

    @classmethod
    def from_params(cls, p: Mapping[str, Any], bag: str | Path | None = None) -> PlaybackConfig:
        """From the player's parameters (``bag``: the BAG argument, which wins over ``-p bag``);
        ValueError naming the parameter when one is out of range."""
        if p["rate"] < 0:
            raise ValueError(f"parameter 'rate' must be >= 0, got {p['rate']}")
        for name in _NON_NEGATIVE:
            if p[name] < 0:
                raise ValueError(f"parameter {name!r} must be >= 0, got {p[name]}")
        if p["queue_depth"] <= 0:
            raise ValueError(f"parameter 'queue_depth' must be positive, got {p['queue_depth']}")
        if p["step_by"] not in ("log_time", "header_stamp"):
            raise ValueError(f"parameter 'step_by' must be log_time or header_stamp, got {p['step_by']!r}")
        bag_path = Path(bag) if bag else Path(p["bag"]) if p["bag"] else None
        if bag_path is None:
            raise ValueError("no bag to play: give BAG or -p bag:=PATH")
        return cls(
            bag=bag_path, patterns=tuple(compile_patterns("topics", p["topics"])), rate=float(p["rate"]),
            lockstep=bool(p["lockstep"]), lockstep_topic=str(p["lockstep_topic"]),
            lockstep_timeout_s=float(p["lockstep_timeout_s"]), step_by=str(p["step_by"]),
            clock_rate_hz=float(p["clock_rate_hz"]), start_timeout_s=float(p["start_timeout_s"]),
            start_delay_s=float(p["start_delay_s"]), ack_timeout_s=float(p["ack_timeout_s"]),
        )

    @property
    def skipped_topic(self) -> str | None:
        """The topic never replayed: in lockstep, the live graph produces it now."""
        return self.lockstep_topic if self.lockstep else None


def open_bag(path: Path) -> AnyReader:
    """The bag at ``path``, opened; BagError (a ChunkSizeError for a decompression bomb) naming it."""
    if not (path / "metadata.yaml").is_file():
        raise BagError(f"bag {path} has no metadata.yaml "
                       f"(not a bag, or a killed recording: run skillgraph-reindex)")
    check_bag_chunks(path)  # before rosbags decompresses a chunk whole
    reader = AnyReader([path])
    try:
        reader.open()
    except Exception as exc:  # noqa: BLE001 - every reader failure names the bag
        raise BagError(f"cannot read bag {path}: {type(exc).__name__}: {exc}") from exc
    return reader


def select_connections(connections: Iterable[Connection], config: PlaybackConfig, message_count: int,
                       warn: Callable[[str], None]) -> dict[str, Connection]:
    """The connection to replay per topic, in the bag's order: the first of each selected topic
    (``warn`` names a topic with a second type). ValueError when the selection matches none of
    the bag's topics although the bag has messages."""
    connections = list(connections)
    chosen: dict[str, Connection] = {}
    for conn in connections:
        if conn.topic == config.skipped_topic:
            continue
        if config.patterns and not matches(config.patterns, conn.topic):
            continue
        if conn.topic in chosen:
            if chosen[conn.topic].msgtype != conn.msgtype:
                warn(f"{conn.topic}: bag has types {chosen[conn.topic].msgtype} and {conn.msgtype}; "
                     f"playing only the first")
            continue
        chosen[conn.topic] = conn
    if not chosen and message_count:
        topics = [r.pattern for r in config.patterns]
        minus = f", minus {config.lockstep_topic}" if config.lockstep else ""
        raise ValueError(f"nothing to play: the selection (topics {topics or 'all'}{minus}) matches none of the "
                         f"bag's topics {sorted({c.topic for c in connections})}")
    return chosen


def step_key(item: Item, by_stamp: bool, current: int | None = None) -> int | None:
    """The step an item belongs to: its log time, or with ``by_stamp`` its header stamp (read from
    the CDR bytes); an unstamped message belongs to the step in progress (``current``)."""
    conn, t_ns, raw = item
    if not by_stamp:
        return t_ns
    if conn.msgtype not in STAMPED_TYPES or len(raw) < 12:
        return current  # unstamped: part of the step in progress
    sec, nsec = struct.unpack_from("<iI" if raw[1] else ">iI", raw, 4)  # after the 4-byte CDR header
    return int(sec) * 1_000_000_000 + int(nsec)


def stamp_order(items: Iterable[Item]) -> list[Item]:
    """The bag's messages in header-stamp order (stable; an unstamped message keeps its
    place after the stamped one before it). A recorder logs receive times, and under load
    a step's messages can be logged after the next step's: the stamps say which step is
    which. Reads the whole bag into memory (replays of runs are tens of MB)."""
    keyed: list[tuple[int, int, Item]] = []
    key = -1
    for item in items:
        k = step_key(item, True, key)
        key = k if k is not None else key
        keyed.append((key, len(keyed), item))
    keyed.sort(key=lambda x: (x[0], x[1]))
    return [item for _, _, item in keyed]


class Playback:
    """The schedule of one replay; ``tick`` and ``on_ack`` advance it and say when to tick next.

    ``publish`` sends one message, ``publish_clock`` a synthesised /clock (None: none is
    synthesised), ``ready`` says whether the start-up waits are over, ``acked`` whether the
    reliable subscribers acknowledged everything, ``warn`` logs. States: starting, delay,
    playing, draining, done.
    """

    def __init__(self, reader: AnyReader, connections: Sequence[Connection], config: PlaybackConfig, *,
                 publish: Callable[[Item], None], publish_clock: Callable[[int], None] | None,
                 ready: Callable[[], bool], acked: Callable[[], bool], warn: Callable[[str], None],
                 now: Callable[[], int] = time.monotonic_ns) -> None:
        self.config = config
        self._publish, self._publish_clock = publish, publish_clock
        self._ready, self._acked, self._warn, self._now = ready, acked, warn, now
        self.published: dict[str, int] = dict.fromkeys((c.topic for c in connections), 0)
        # What the bag's metadata says the selection holds: the end checks it was all played.
        self.expected = sum(c.msgcount for c in connections)
        # rosbags reads *every* connection when given none: an empty selection plays nothing.
        self._messages: Iterator[Item] = reader.messages(connections=connections) if connections else iter(())
        self._by_stamp = config.step_by == "header_stamp"
        if self._by_stamp:
            self._messages = iter(stamp_order(self._messages))
        self._clock_step_ns = int(1e9 / config.clock_rate_hz) if config.clock_rate_hz > 0 else 0
        self._last_clock_ns: int | None = None
        self._next: Item | None = None
        self.state = "starting"
        self._started_ns = now()
        self.play_start_ns = self.end_ns = self.done_ns = 0
        self._bag_start_ns: int | None = None
        self._awaiting_ack = False
        self._ack_deadline_ns = self._drain_deadline_ns = self._linger_until_ns = 0
        self.steps = self.timeouts = 0
        self._delivered = False

    # ---- the two entries

    def tick(self) -> int | None:
        """Do what is due; the time of the next tick (0: at once), or None once done."""
        if self.state == "starting":
            return self._tick_starting()
        if self.state == "delay":
            return self._tick_delay()
        if self.state == "playing":
            if not self.config.lockstep:
                return self._tick_free()
            if self._now() >= self._ack_deadline_ns:  # playing in lockstep: always awaiting an ack
                self.timeouts += 1
                return self._publish_step()
            return self._ack_deadline_ns
        if self.state == "draining":
            return self._tick_draining()
        return None

    def on_ack(self) -> int | None:
        """Lockstep: a message on the lockstep topic. The time of the next tick when it released the
        next step, None when nothing awaited it (the node keeps its timer as it is)."""
        if self.state == "playing" and self._awaiting_ack:
            return self._publish_step(answered=True)
        return None

    # ---- the states

    def _tick_starting(self) -> int | None:
        now = self._now()
        if not self._ready():
            if now - self._started_ns < int(self.config.start_timeout_s * 1e9):
                return now + POLL_NS
            self._warn(f"start-up wait timed out after {self.config.start_timeout_s:g} s; playing anyway")
        self.play_start_ns = now + int(self.config.start_delay_s * 1e9)
        self._next = next(self._messages, None)
        if self._next is not None:
            self._bag_start_ns = self._next[1]
        self.state = "delay"
        return self._tick_delay()

    def _tick_delay(self) -> int | None:
        if self._now() < self.play_start_ns:
            return self.play_start_ns
        self.state = "playing"
        return self._publish_step() if self.config.lockstep else self._tick_free()

    def _tick_free(self) -> int:
        assert self._bag_start_ns is not None or self._next is None
        for _ in range(BATCH):
            item = self._next
            if item is None:
                return self._finish()
            if self.config.rate > 0:
                assert self._bag_start_ns is not None  # the assert above: there is a message
                due = self.play_start_ns + int((item[1] - self._bag_start_ns) / self.config.rate)
            else:
                due = self.play_start_ns
            if due > self._now():
                return due
            self._emit(item)
            self._next = next(self._messages, None)
        return 0  # batch full: come back at once, after other callbacks

    def _publish_step(self, answered: bool = False) -> int:
        """Lockstep: publish every message of the next step, then await an ack."""
        self._awaiting_ack = False
        item = self._next
        if item is None:
            return self._finish(delivered=answered)
        step = step_key(item, self._by_stamp)
        first = True
        while item is not None and step_key(item, self._by_stamp, step) == step:
            self._emit(item, force_clock=first)
            first = False
            item = next(self._messages, None)
        self._next = item
        self.steps += 1
        self._awaiting_ack = True
        self._ack_deadline_ns = self._now() + int(self.config.lockstep_timeout_s * 1e9)
        return self._ack_deadline_ns

    def _finish(self, delivered: bool = False) -> int:
        """End of the bag; ``delivered``: the graph answered the last step, so it has everything."""
        self.state = "draining"
        self._awaiting_ack = False
        now = self._now()
        self._delivered = delivered
        self.end_ns = now
        self._drain_deadline_ns = now + (0 if delivered else int(self.config.ack_timeout_s * 1e9))
        self._linger_until_ns = now + END_LINGER_NS
        return self._linger_until_ns

    def _tick_draining(self) -> int | None:
        now = self._now()
        acked = self._delivered or self._acked()
        if now < self._linger_until_ns or (not acked and now < self._drain_deadline_ns):
            return now + POLL_NS
        if not acked:
            self._warn("end of bag: some reliable subscribers did not acknowledge every message")
        self.done_ns = now
        self.state = "done"
        return None

    # ---- publishing

    def _emit(self, item: Item, force_clock: bool = False) -> None:
        self._clock(item[1], force_clock)
        self._publish(item)
        self.published[item[0].topic] += 1

    def _clock(self, t_ns: int, force: bool) -> None:
        """A synthesised /clock at ``t_ns``: never backwards; at least 1/``clock_rate_hz`` of bag time
        after the last one unless ``force`` (the first message of a lockstep step)."""
        last = self._last_clock_ns
        if self._publish_clock is None or (last is not None and t_ns <= last):
            return
        if force or last is None or t_ns - last >= self._clock_step_ns:
            self._publish_clock(t_ns)
            self._last_clock_ns = t_ns

    # ---- the end

    def report(self) -> str:
        """What was played (the log line at the end)."""
        total = sum(self.published.values())
        lines = [f"played {total} messages from {self.config.bag} in {(self.end_ns - self.play_start_ns) / 1e9:.3f} s"
                 f" (then {(self.done_ns - self.end_ns) / 1e9:.2f} s for the last deliveries)"]
        if self.config.lockstep:
            lines.append(f"  lockstep: {self.steps} steps, "
                         f"{self.timeouts} timed out waiting for {self.config.lockstep_topic}")
        lines += [f"  {t}: {n}" for t, n in sorted(self.published.items())]
        return "\n".join(lines)

    def miscount(self) -> str | None:
        """None when every message the bag's metadata lists for the selection was played, else why not."""
        total = sum(self.published.values())
        if total == self.expected:
            return None
        # The files hold other than what the metadata says: a damaged or edited bag.
        return (f"played {total} of the {self.expected} messages the bag's metadata lists for "
                f"the selected topics: {self.config.bag} is damaged or its metadata.yaml is wrong "
                f"(skillgraph-reindex rebuilds it from the files)")
