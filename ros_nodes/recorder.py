"""``skillgraph-record``: record every topic of the graph into a rosbag2 (MCAP) bag.

    skillgraph-record --ros-args -p output:=recordings/run1
    skillgraph-record --ros-args -p include:="['/ee_pose', '/skill/.*']" -p max_bag_size_mb:=500.0
    skillgraph-reindex recordings/run1        # after the recorder was killed (SIGKILL, power loss)

The bag is a rosbag2 directory -- ``metadata.yaml`` plus ``<name>_0.mcap``,
``<name>_1.mcap``, ... as ``ros2 bag record`` names them -- with ROS 2 CDR payloads,
``ros2msg`` schemas and each topic's offered QoS, so ``ros2 bag info``, Foxglove, the
``mcap`` CLI and ``rosbags`` read it (``skillgraph-bag info`` too).

How it records:

* Topics are discovered every ``discovery_period_s`` (``get_topic_names_and_types``);
  a topic is recorded once it has a publisher and passes ``include``/``exclude``
  (regexes matched against the whole name; ``exclude`` wins; hidden topics never).
* Each subscription is raw (``raw=True``): the CDR bytes go straight into the MCAP
  chunk, nothing is decoded or encoded. Its QoS follows the publishers' offers the way
  rosbag2 adapts them: reliable only if every publisher is reliable, transient local
  only if every publisher is (so best-effort sensor streams and latched topics are
  both received), keep-last ``queue_depth``. A publisher that joins later with a
  weaker offer makes the recorder re-subscribe with the weaker QoS (logged).
* The log time of each message is its receive time on the node's clock: simulated time
  with ``use_sim_time:=true``, wall time otherwise.
* Files, chunks and crash safety are :mod:`skillgraph.bags.split`, recovery
  :mod:`skillgraph.bags.reindex` (no ROS there): ``max_bag_size_mb`` / ``max_duration_s`` start a new ``.mcap``, each a
  complete MCAP; chunks (``chunk_size_kb``) reach the file unbuffered when full and the
  chunk in progress is finished every ``flush_period_s``, so a SIGKILLed recorder loses
  at most that much and ``skillgraph-reindex`` rebuilds a readable bag from the rest.
* The hot path bypasses the rclpy executor (``ros_nodes.runtime.spinner.DirectSpinner``):
  on each wake every ready recording subscription is drained with ``take_message``
  until empty, straight into the chunk buffer -- the executor's cost per message
  (a wait set rebuilt, a task per callback: ~100 us on these wheels) would cap the
  recorder at ~10k messages/s.

Dropped messages. Each topic's received count is published on ``/recorder/stats``
(std_msgs/String, JSON) and written to ``stats.json`` inside the bag directory at
close; ``durable`` counts what is already in finished chunks. A drop is measured by
comparing ``received`` with the publisher's own count (the tests publish a known
number). In addition, when a topic has exactly one publisher the DDS publication
sequence numbers must be consecutive, and every gap is counted in ``seq_gaps``
(messages lost between that publisher and the recorder, including in the recorder's
own queue); with several publishers the numbers interleave and no gap is counted.

SIGINT/SIGTERM stop the recorder cleanly (see ``ros_nodes.runtime.node_main``): it first takes
what is still queued (until 0.1 s pass without a message, at most 1 s), then writes the
last chunk, every file's summary and index, ``metadata.yaml`` and ``stats.json``.

``skillgraph-reindex BAG``: :func:`skillgraph.bags.reindex.reindex_bag`.
"""

from __future__ import annotations

import json
import re
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

from rclpy.clock import Clock, ClockType, ROSClock
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.topic_or_service_is_hidden import topic_or_service_is_hidden
from std_msgs.msg import String

from msgs_py.qos import COMMAND_QOS, to_rosbags_qos
from msgs_py.topics import ALL_TOPICS, RECORDER_STATS, msg_class
from ros_nodes.runtime.node_main import Param, ParameterError, declare_params, parse_cli, run_node
from ros_nodes.runtime.sources import MatchCounter
from skillgraph.bags.split import MAX_CHUNK_TARGET_BYTES, SplitBagWriter
from skillgraph.bags.trust import PUBLISHERS_KEY
from skillgraph.errors import BagError

__all__ = [
    "DEFAULT_EXCLUDE",
    "LOG_TIME_KEY",
    "PARAMS",
    "STATS_TOPIC",
    "SplitBagWriter",
    "main",
]

STATS_TOPIC = RECORDER_STATS  # the name lives in the wire contract (skillgraph.wire.topics)
# Recorded by default: everything but ROS's own chatter and the recorder's statistics.
DEFAULT_EXCLUDE = ("/rosout", "/parameter_events", STATS_TOPIC)

_LIBRARY = "skillgraph-recorder"
LOG_TIME_KEY = "skillgraph.log_time"  # custom_data: "sim" or "wall", the clock of the log times
_NS_PER_S = 1_000_000_000
_DRAIN_IDLE_S = 0.1  # at a stop: done once no message arrived for this long ...
_DRAIN_MAX_S = 1.0  # ... or after this long in any case


# --------------------------------------------------------------------------- the recorder node

PARAMS = (
    Param("output", "", "bag directory to create; empty = recordings/rosbag2_<date-time> under the working directory"),
    Param("overwrite", False, "replace an existing bag at output (never deletes a non-bag directory)"),
    Param("include", [], "regexes (matched against the whole topic name) of topics to record; empty = all"),
    Param("exclude", list(DEFAULT_EXCLUDE), "regexes of topics never to record; wins over include"),
    Param("max_bag_size_mb", 0.0,
          "start a new .mcap file when the current one reaches this many MB (1e6 B); 0 = never"),
    Param("max_duration_s", 0.0, "start a new .mcap file when the current one spans this many seconds; 0 = never"),
    Param("chunk_size_kb", 768, f"MCAP chunk size in KiB (at most {MAX_CHUNK_TARGET_BYTES // 1024}); a SIGKILL "
                                "loses at most the chunk in progress"),
    Param("flush_period_s", 1.0, "finish the chunk in progress at least this often (s); bounds the loss on SIGKILL"),
    Param("compress", False, "zstd-compress the MCAP chunks"),
    Param("discovery_period_s", 0.5, "how often to look for new topics and publishers (s)"),
    Param("queue_depth", 1000, "keep-last depth of each recording subscription"),
    Param("stats_period_s", 1.0, f"period of the JSON statistics on {STATS_TOPIC} (s); 0 = never"),
)

DESCRIPTION = """\
Node "recorder": record every topic of the graph (discovered, filtered by include and
exclude) into a rosbag2 bag (metadata.yaml + .mcap, ros2msg schemas, offered QoS) with no
decode/encode on the hot path. SIGINT/SIGTERM leave a complete, indexed bag and stats.json;
after a SIGKILL run skillgraph-reindex BAG. Per-topic counts are published on /recorder/stats.

examples:
  skillgraph-record --ros-args -p output:=recordings/run1
  skillgraph-record --ros-args -p include:="['/ee_pose', '/skill/.*']" -p max_bag_size_mb:=500.0
  skillgraph-record --ros-args -p use_sim_time:=true -p output:=recordings/run1"""


@dataclass
class _Recording:
    """One recorded topic: its subscription and counters."""

    topic: str
    msgtype: str
    reliable: bool
    transient_local: bool
    subscription: Any = None
    received: int = 0
    seq_gaps: int = 0
    last_seq: int | None = None
    publishers: int = 0


def _compile(name: str, patterns: list[str]) -> list[re.Pattern[str]]:
    out = []
    for pat in patterns:
        try:
            out.append(re.compile(pat))
        except re.error as exc:
            raise ParameterError(f"parameter {name!r}: {pat!r} is not a valid regex: {exc}") from exc
    return out


def _default_output() -> Path:
    return Path("recordings") / time.strftime("rosbag2_%Y_%m_%d-%H_%M_%S")


class Recorder(Node):
    """Node "recorder": discovers topics and writes their raw messages to a bag."""

    def __init__(self) -> None:
        super().__init__("recorder")
        p = declare_params(self, PARAMS)
        for name in ("max_bag_size_mb", "max_duration_s", "chunk_size_kb", "discovery_period_s", "queue_depth"):
            if p[name] < 0 or (name in ("chunk_size_kb", "discovery_period_s", "queue_depth") and p[name] == 0):
                raise ParameterError(f"parameter {name!r} must be positive, got {p[name]!r}")
        if p["chunk_size_kb"] * 1024 > MAX_CHUNK_TARGET_BYTES:  # bigger chunks than the readers take
            raise ParameterError(f"parameter 'chunk_size_kb' must be at most {MAX_CHUNK_TARGET_BYTES // 1024}, "
                                 f"got {p['chunk_size_kb']!r}")
        if p["flush_period_s"] < 0 or p["stats_period_s"] < 0:
            raise ParameterError("parameters 'flush_period_s' and 'stats_period_s' must be >= 0")
        self._include = _compile("include", p["include"])
        self._exclude = _compile("exclude", p["exclude"])
        self._queue_depth = int(p["queue_depth"])
        output = Path(p["output"]) if p["output"] else _default_output()
        self._bag = SplitBagWriter(
            output,
            max_file_bytes=int(p["max_bag_size_mb"] * 1e6),
            max_file_duration_ns=int(p["max_duration_s"] * _NS_PER_S),
            chunk_bytes=int(p["chunk_size_kb"]) * 1024,
            compress=p["compress"],
            overwrite=p["overwrite"],
        ).open()
        try:
            self._setup(p)
        except BaseException:
            self._bag.close()  # a node that failed to start still leaves a valid (empty) bag
            raise

    def _setup(self, p: dict[str, Any]) -> None:
        self._bag.set_metadata("recorded_by", _LIBRARY)
        self._bag.set_metadata("recording_started_wall", time.strftime("%Y-%m-%dT%H:%M:%S%z"))
        self._recordings: dict[str, _Recording] = {}
        self._matches = MatchCounter()  # publishers ever matched per topic, the short-lived ones too
        self._ignored: set[str] = set()
        # ROS time: /clock under use_sim_time, else wall time. A Node's clock is a ROSClock
        # (rclpy annotates get_clock() as the base Clock, which lacks ros_time_is_active).
        self._ros_clock = cast(ROSClock, self.get_clock())
        # Without sim time ROS time is the system clock: time.time_ns() gives the same stamp
        # for ~1/20 of Clock.now()'s cost (which builds a Time object per call).
        self._sim_time = self._ros_clock.ros_time_is_active
        self._log_time_clock = ""  # what the bag says so far
        self._note_log_time_clock()
        self._started = time.monotonic()
        self._closed = False
        self._stats_pub = self.create_publisher(String, STATS_TOPIC, COMMAND_QOS)
        # Periodic work runs on the steady clock: under sim time a paused sim must not
        # stop discovery, flushing or statistics.
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(p["discovery_period_s"], self._discover, clock=steady)
        if p["flush_period_s"] > 0:
            self.create_timer(p["flush_period_s"], self._bag.flush, clock=steady)
        if p["stats_period_s"] > 0:
            self.create_timer(p["stats_period_s"], self._publish_stats, clock=steady)
        self.get_logger().info(f"recording into {self._bag.path}")
        self._discover()

    def _note_log_time_clock(self) -> None:
        """Say in the bag which clock the log times are on (skillgraph-bag info labels them by it),
        at the start and whenever it changes: into the file at once, so a killed recorder's bag
        keeps it and skillgraph-reindex carries it over."""
        clock = "sim" if self._sim_time else "wall"
        if clock != self._log_time_clock:
            self._log_time_clock = clock
            self._bag.set_metadata(LOG_TIME_KEY, clock)

    # ---- discovery

    def _wanted(self, topic: str) -> bool:
        if topic_or_service_is_hidden(topic):
            return False
        if self._include and not any(r.fullmatch(topic) for r in self._include):
            return False
        return not any(r.fullmatch(topic) for r in self._exclude)

    def _discover(self) -> None:
        self._sim_time = self._ros_clock.ros_time_is_active  # use_sim_time may be set at run time
        self._note_log_time_clock()
        for topic, types in self.get_topic_names_and_types():
            rec = self._recordings.get(topic)
            if rec is not None:
                self._check_qos(rec)
                continue
            if topic in self._ignored:
                continue
            if not self._wanted(topic):
                self._ignored.add(topic)
                if not topic_or_service_is_hidden(topic):
                    self.get_logger().info(f"not recording {topic} (include/exclude)")
                continue
            self._start_recording(topic, types)

    def _start_recording(self, topic: str, types: list[str]) -> None:
        pubs = self.get_publishers_info_by_topic(topic)
        if not pubs:
            return  # only subscribers so far: no QoS to match and nothing to record yet
        msgtype = types[0]
        if len(types) > 1:
            self.get_logger().warning(f"{topic} has several types {types}; recording {msgtype}")
        try:
            cls = msg_class(msgtype)
        except (ValueError, ImportError, AttributeError) as exc:
            self.get_logger().error(f"not recording {topic}: type {msgtype} is not installed ({exc})")
            self._ignored.add(topic)
            return
        try:
            self._bag.add_topic(topic, msgtype, [to_rosbags_qos(x.qos_profile) for x in pubs])
        except BagError as exc:
            self.get_logger().error(f"not recording {topic}: {exc}")
            self._ignored.add(topic)
            return
        rec = _Recording(
            topic,
            msgtype,
            reliable=all(x.qos_profile.reliability == ReliabilityPolicy.RELIABLE for x in pubs),
            transient_local=all(x.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for x in pubs),
            publishers=len(pubs),
        )
        rec.subscription = self._subscribe(rec, cls)
        self._recordings[topic] = rec
        self.get_logger().info(
            f"recording {topic} [{msgtype}] "
            f"({'reliable' if rec.reliable else 'best effort'}, "
            f"{'transient local' if rec.transient_local else 'volatile'}, {len(pubs)} publisher(s))"
        )

    def _subscribe(self, rec: _Recording, cls: type) -> Any:
        qos = QoSProfile(
            history=HistoryPolicy.KEEP_LAST,
            depth=self._queue_depth,
            reliability=ReliabilityPolicy.RELIABLE if rec.reliable else ReliabilityPolicy.BEST_EFFORT,
            durability=DurabilityPolicy.TRANSIENT_LOCAL if rec.transient_local else DurabilityPolicy.VOLATILE,
        )
        write = self._bag.write
        ros_now = self._ros_clock.now
        wall_ns = time.time_ns
        topic = rec.topic

        def on_message(data: bytes, info: dict[str, Any]) -> None:
            # The hot path (DirectSpinner drains the queue through it): a stamp, a copy of
            # the raw bytes into the chunk buffer, two counters. No logging, no decoding.
            write(topic, ros_now().nanoseconds if self._sim_time else wall_ns(), data)
            rec.received += 1
            seq = info.get("publication_sequence_number")
            if seq is not None:
                last = rec.last_seq
                if last is not None and seq > last + 1 and rec.publishers == 1:
                    rec.seq_gaps += seq - last - 1
                rec.last_seq = seq

        # rclpy annotates the callback as one-argument; it also takes (msg, message info)
        sub = self.create_subscription(cls, topic, on_message, qos, raw=True)  # type: ignore[arg-type]
        self._matches.watch(self, sub, topic)
        return sub

    def _check_qos(self, rec: _Recording) -> None:
        """Re-subscribe with a weaker QoS when a new publisher offers less than we request."""
        pubs = self.get_publishers_info_by_topic(rec.topic)
        rec.publishers = len(pubs)
        if rec.publishers != 1:
            rec.last_seq = None  # sequence numbers of several writers interleave
        weaker_rel = rec.reliable and any(x.qos_profile.reliability != ReliabilityPolicy.RELIABLE for x in pubs)
        weaker_dur = rec.transient_local and any(
            x.qos_profile.durability != DurabilityPolicy.TRANSIENT_LOCAL for x in pubs
        )
        if not (weaker_rel or weaker_dur):
            return
        old = rec.subscription
        rec.reliable = rec.reliable and not weaker_rel
        rec.transient_local = rec.transient_local and not weaker_dur
        rec.subscription = self._subscribe(rec, msg_class(rec.msgtype))
        self.destroy_subscription(old)
        self.get_logger().warning(
            f"{rec.topic}: a publisher offers less than the recording subscription requested; "
            f"re-subscribed {'reliable' if rec.reliable else 'best effort'}, "
            f"{'transient local' if rec.transient_local else 'volatile'}"
        )

    # ---- statistics and shutdown

    def stats(self) -> dict[str, Any]:
        """Per-topic counters as published on /recorder/stats and saved to stats.json."""
        durable = self._bag.durable_counts
        return {
            "bag": str(self._bag.path),
            "files": self._bag.files,
            "elapsed_s": round(time.monotonic() - self._started, 3),
            "topics": {
                t: {
                    "type": r.msgtype,
                    "received": r.received,
                    "durable": durable.get(t, 0),
                    "seq_gaps": r.seq_gaps,
                    "publishers": r.publishers,
                }
                for t, r in sorted(self._recordings.items())
            },
        }

    def _publish_stats(self) -> None:
        self._stats_pub.publish(String(data=json.dumps(self.stats())))

    def drain(self, spin_once: Callable[[float], None]) -> None:
        """After a stop request: take what is still queued (until 0.1 s without a message, at most 1 s).

        Without this, messages DDS already delivered but the executor had not yet handed
        to a callback -- a backlog under load, or the last messages of nodes stopped just
        before the recorder -- would be missing from the bag.
        """
        deadline = time.monotonic() + _DRAIN_MAX_S
        last = sum(r.received for r in self._recordings.values())
        idle_since = time.monotonic()
        while (now := time.monotonic()) < deadline and now - idle_since < _DRAIN_IDLE_S:
            spin_once(0.01)
            total = sum(r.received for r in self._recordings.values())
            if total != last:
                last, idle_since = total, time.monotonic()

    def close_bag(self) -> None:
        """Finish the bag (last chunk, summaries, metadata.yaml), write stats.json, log. Idempotent."""
        if self._closed:
            return
        self._closed = True
        self._note_log_time_clock()  # written at the start already; again only if the clock changed
        # Who published: a trainer refuses a bag whose contract topic had a second publisher.
        self._bag.set_metadata(PUBLISHERS_KEY, json.dumps(self._matches.total, sort_keys=True))
        self._bag.close()
        stats = self.stats()
        self.counters = {"recorded": sum(r.received for r in self._recordings.values()),
                         "recorder_lost_messages": sum(r.seq_gaps for r in self._recordings.values()),
                         "foreign_publishers": self._foreign_publishers()}
        stats["closed"] = True
        (self._bag.path / "stats.json").write_text(json.dumps(stats, indent=2) + "\n", encoding="utf-8")
        total = sum(r.received for r in self._recordings.values())
        lines = [f"recorded {total} messages on {len(self._recordings)} topics into {self._bag.path} "
                 f"({len(self._bag.files)} file(s))"]
        for t, r in sorted(self._recordings.items()):
            gaps = f", {r.seq_gaps} lost (sequence gaps)" if r.seq_gaps else ""
            lines.append(f"  {t}: {r.received}{gaps}")
        self.get_logger().info("\n".join(lines))

    def _foreign_publishers(self) -> int:
        """Publishers beyond the graph's one on each contract topic (every contract topic has one)."""
        extra = {t: self._matches.extra(t) for t in self._recordings if t in ALL_TOPICS}
        for topic, n in extra.items():
            if n:
                self.get_logger().error(f"{topic}: {n + 1} publishers matched where the graph has one; the bag "
                                        "holds a stranger's messages (trainers refuse it)")
        return sum(extra.values())

    def destroy_node(self) -> None:
        try:
            self.close_bag()
        finally:
            super().destroy_node()


def main(args: Sequence[str] | None = None) -> int:
    """Console script ``skillgraph-record``."""
    argv = list(sys.argv if args is None else args)
    parse_cli(argv, DESCRIPTION, PARAMS, prog="skillgraph-record")
    return run_node(Recorder, argv, direct=True)


if __name__ == "__main__":
    sys.exit(main())
