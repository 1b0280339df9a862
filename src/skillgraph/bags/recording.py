"""What ``skillgraph-record`` (``ros_nodes.recorder``) records, and how it counts: the ROS-free half.

How it records:

* Topics are discovered every ``discovery_period_s`` (``get_topic_names_and_types``);
  a topic is recorded once it has a publisher and passes ``include``/``exclude``
  (regexes matched against the whole name; ``exclude`` wins; hidden topics never):
  :meth:`RecordingTable.triage`.
* Each subscription is raw (``raw=True``): the CDR bytes go straight into the MCAP
  chunk, nothing is decoded or encoded. Its QoS follows the publishers' offers the way
  rosbag2 adapts them: reliable only if every publisher is reliable, transient local
  only if every publisher is (so best-effort sensor streams and latched topics are
  both received), keep-last ``queue_depth``. A publisher that joins later with a
  weaker offer makes the recorder re-subscribe with the weaker QoS (logged):
  :meth:`Recording.from_offers`, :meth:`Recording.adapt`.
* The log time of each message is its receive time on the node's clock: simulated time
  with ``use_sim_time:=true``, wall time otherwise (``LOG_TIME_KEY`` in the bag says which).
* Files, chunks and crash safety are :mod:`skillgraph.bags.split`, recovery
  :mod:`skillgraph.bags.reindex` (no ROS there): ``max_bag_size_mb`` / ``max_duration_s`` start a new ``.mcap``, each a
  complete MCAP; chunks (``chunk_size_kb``) reach the file unbuffered when full and the
  chunk in progress is finished every ``flush_period_s``, so a SIGKILLed recorder loses
  at most that much and ``skillgraph-reindex`` rebuilds a readable bag from the rest.
* The hot path bypasses the rclpy executor (``ros_nodes.runtime.spinner.DirectSpinner``):
  on each wake every ready recording subscription is drained with ``take_message``
  until empty, straight into the chunk buffer -- the executor's cost per message
  (a wait set rebuilt, a task per callback: ~100 us on these wheels) would cap the
  recorder at ~10k messages/s. The subscriptions and their callback are
  ``ros_nodes.runtime.recording``.

Dropped messages. Each topic's received count is published on ``/recorder/stats``
(std_msgs/String, JSON) and written to ``stats.json`` inside the bag directory at
close (:meth:`RecordingTable.stats`); ``durable`` counts what is already in finished chunks.
A drop is measured by comparing ``received`` with the publisher's own count (the tests
publish a known number). In addition, when a topic has exactly one publisher the DDS
publication sequence numbers must be consecutive, and every gap is counted in ``seq_gaps``
(messages lost between that publisher and the recorder, including in the recorder's
own queue); with several publishers the numbers interleave and no gap is counted.

SIGINT/SIGTERM stop the recorder cleanly (see ``ros_nodes.runtime.node_main``): it first takes
what is still queued (until 0.1 s pass without a message, at most 1 s), then writes the
last chunk, every file's summary and index, ``metadata.yaml`` and ``stats.json``.
"""

from __future__ import annotations

import re
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from skillgraph.bags.selection import TopicFilter, compile_patterns, is_hidden
from skillgraph.bags.split import MAX_CHUNK_TARGET_BYTES
from skillgraph.wire.topics import RECORDER_STATS

__all__ = [
    "DEFAULT_EXCLUDE",
    "LIBRARY",
    "LOG_TIME_KEY",
    "STATS_TOPIC",
    "Offer",
    "RecorderConfig",
    "Recording",
    "RecordingTable",
    "default_output",
]

STATS_TOPIC = RECORDER_STATS  # the name lives in the wire contract (skillgraph.wire.topics)
# Recorded by default: everything but ROS's own chatter (logs, parameter and lifecycle events: each
# managed node publishes ~/transition_event) and the recorder's statistics.
DEFAULT_EXCLUDE = ("/rosout", "/parameter_events", r".*/transition_event", STATS_TOPIC)
LIBRARY = "skillgraph-recorder"
LOG_TIME_KEY = "skillgraph.log_time"  # custom_data: "sim" or "wall", the clock of the log times
_NS_PER_S = 1_000_000_000
_POSITIVE = ("chunk_size_kb", "discovery_period_s", "queue_depth")

Offer = tuple[bool, bool]  # one publisher's offer: (reliable, transient local)


def default_output() -> Path:
    return Path("recordings") / time.strftime("rosbag2_%Y_%m_%d-%H_%M_%S")


@dataclass(frozen=True)
class RecorderConfig:
    """The recorder's parameters, checked, in the units the writer takes."""

    output: Path
    include: tuple[re.Pattern[str], ...]
    exclude: tuple[re.Pattern[str], ...]
    max_file_bytes: int
    max_file_duration_ns: int
    chunk_bytes: int
    queue_depth: int

    @classmethod
    def from_params(cls, p: Mapping[str, Any]) -> RecorderConfig:
        """ValueError naming the parameter when one is out of range or a regex does not compile."""
        for name in ("max_bag_size_mb", "max_duration_s", *_POSITIVE):
            if p[name] < 0 or (name in _POSITIVE and p[name] == 0):
                raise ValueError(f"parameter {name!r} must be positive, got {p[name]!r}")
        if p["chunk_size_kb"] * 1024 > MAX_CHUNK_TARGET_BYTES:  # bigger chunks than the readers take
            raise ValueError(f"parameter 'chunk_size_kb' must be at most {MAX_CHUNK_TARGET_BYTES // 1024}, "
                             f"got {p['chunk_size_kb']!r}")
        if p["flush_period_s"] < 0 or p["stats_period_s"] < 0:
            raise ValueError("parameters 'flush_period_s' and 'stats_period_s' must be >= 0")
        return cls(
            output=Path(p["output"]) if p["output"] else default_output(),
            include=tuple(compile_patterns("include", p["include"])),
            exclude=tuple(compile_patterns("exclude", p["exclude"])),
            max_file_bytes=int(p["max_bag_size_mb"] * 1e6),
            max_file_duration_ns=int(p["max_duration_s"] * _NS_PER_S),
            chunk_bytes=int(p["chunk_size_kb"]) * 1024,
            queue_depth=int(p["queue_depth"]),
        )


@dataclass
class Recording:
    """One recorded topic: the QoS its subscription requests, its subscription, its counters.

    The recorder's message callback updates ``received``, ``seq_gaps`` and ``last_seq`` in place
    (it is the hot path: no method call per message)."""

    topic: str
    msgtype: str
    reliable: bool
    transient_local: bool
    subscription: Any = None
    received: int = 0
    seq_gaps: int = 0
    last_seq: int | None = None
    publishers: int = 0

    @classmethod
    def from_offers(cls, topic: str, msgtype: str, offers: Sequence[Offer]) -> Recording:
        """Reliable only if every publisher is, transient local only if every publisher is."""
        return cls(topic, msgtype, reliable=all(r for r, _ in offers), transient_local=all(d for _, d in offers),
                   publishers=len(offers))

    def adapt(self, offers: Sequence[Offer]) -> bool:
        """The publishers now: True when one offers less than the subscription requests, which is
        then weakened to match (the caller re-subscribes)."""
        self.publishers = len(offers)
        if self.publishers != 1:
            self.last_seq = None  # sequence numbers of several writers interleave
        weaker_rel = self.reliable and any(not r for r, _ in offers)
        weaker_dur = self.transient_local and any(not d for _, d in offers)
        if not (weaker_rel or weaker_dur):
            return False
        self.reliable = self.reliable and not weaker_rel
        self.transient_local = self.transient_local and not weaker_dur
        return True

    @property
    def qos_text(self) -> str:
        return (f"{'reliable' if self.reliable else 'best effort'}, "
                f"{'transient local' if self.transient_local else 'volatile'}")


class RecordingTable:
    """The recorder's per-topic bookkeeping: what it records, what it decided not to, the totals."""

    def __init__(self, include: Sequence[re.Pattern[str]], exclude: Sequence[re.Pattern[str]]) -> None:
        self.filter = TopicFilter(include, exclude)
        self.recordings: dict[str, Recording] = {}  # recorded now
        # Recorded until a new include/exclude left them out: still in the bag and the statistics.
        self.stopped: dict[str, Recording] = {}
        self.ignored: set[str] = set()  # for good (a type that is not installed)
        self.filtered: set[str] = set()  # by include/exclude: triaged again when they change

    def triage(self, topic: str) -> Literal["recording", "ignored", "excluded", "hidden", "new", "resumed"]:
        """What a discovered topic is: recorded already, ignored already, newly left out by
        include/exclude (``excluded``: say so) or as hidden (``hidden``: silently), new, or
        ``resumed``: recorded before a filter change, wanted again (:meth:`resume`)."""
        if topic in self.recordings:
            return "recording"
        if topic in self.ignored or topic in self.filtered:
            return "ignored"
        if not self.filter.wanted(topic):
            self.filtered.add(topic)
            return "hidden" if is_hidden(topic) else "excluded"
        return "resumed" if topic in self.stopped else "new"

    def refilter(self, include: Sequence[re.Pattern[str]], exclude: Sequence[re.Pattern[str]]) -> list[Recording]:
        """New include/exclude regexes while recording: the recordings they no longer want, moved to
        ``stopped`` (the caller destroys their subscriptions; what they recorded stays in the bag).
        The topics the old ones left out are triaged again at the next discovery."""
        self.filter = TopicFilter(include, exclude)
        self.filtered.clear()
        dropped = [r for t, r in self.recordings.items() if not self.filter.wanted(t)]
        for r in dropped:
            self.stopped[r.topic] = self.recordings.pop(r.topic)
        return dropped

    def resume(self, topic: str, offers: Sequence[Offer]) -> Recording:
        """A stopped recording wanted again, with the QoS the publishers offer now. Its counters go on;
        its sequence numbers start again (messages sent while it was stopped are not lost ones)."""
        rec = self.stopped.pop(topic)
        fresh = Recording.from_offers(topic, rec.msgtype, offers)
        rec.reliable, rec.transient_local, rec.publishers = fresh.reliable, fresh.transient_local, fresh.publishers
        rec.last_seq = None
        self.recordings[topic] = rec
        return rec

    def stop_all(self) -> list[Recording]:
        """Every recording stopped (the recorder deactivated): they resume when their topics are found again."""
        dropped = list(self.recordings.values())
        self.stopped.update(self.recordings)
        self.recordings.clear()
        return dropped

    @property
    def everything(self) -> dict[str, Recording]:
        """Every topic recorded in this bag, now or before a filter change."""
        return {**self.stopped, **self.recordings}

    @property
    def received(self) -> int:
        return sum(r.received for r in self.everything.values())

    @property
    def seq_gaps(self) -> int:
        return sum(r.seq_gaps for r in self.everything.values())

    def stats(self, bag: Path, files: list[str], durable: Mapping[str, int], elapsed_s: float) -> dict[str, Any]:
        """Per-topic counters as published on /recorder/stats and saved to stats.json."""
        return {
            "bag": str(bag),
            "files": files,
            "elapsed_s": round(elapsed_s, 3),
            "topics": {
                t: {
                    "type": r.msgtype,
                    "received": r.received,
                    "durable": durable.get(t, 0),
                    "seq_gaps": r.seq_gaps,
                    "publishers": r.publishers,
                }
                for t, r in sorted(self.everything.items())
            },
        }

    def summary(self, bag: Path, n_files: int) -> str:
        """The log line at the close."""
        lines = [f"recorded {self.received} messages on {len(self.everything)} topics into {bag} "
                 f"({n_files} file(s))"]
        for t, r in sorted(self.everything.items()):
            gaps = f", {r.seq_gaps} lost (sequence gaps)" if r.seq_gaps else ""
            lines.append(f"  {t}: {r.received}{gaps}")
        return "\n".join(lines)
