"""``skillgraph-record``: record every topic of the graph into a rosbag2 (MCAP) bag.

    skillgraph-record --ros-args -p output:=recordings/run1
    skillgraph-record --ros-args -p include:="['/ee_pose', '/skill/.*']" -p max_bag_size_mb:=500.0
    skillgraph-reindex recordings/run1        # after the recorder was killed (SIGKILL, power loss)

The bag is a rosbag2 directory -- ``metadata.yaml`` plus ``<name>_0.mcap``,
``<name>_1.mcap``, ... as ``ros2 bag record`` names them -- with ROS 2 CDR payloads,
``ros2msg`` schemas and each topic's offered QoS, so ``ros2 bag info``, Foxglove, the
``mcap`` CLI and ``rosbags`` read it (``skillgraph-bag info`` too).

How it records (discovery, include/exclude, the QoS it adapts to the publishers' offers, log
times, files and crash safety, the executor-free hot path), how it counts dropped messages
(``/recorder/stats``, ``stats.json``, ``seq_gaps``) and how it stops (SIGINT/SIGTERM: drain the
queues, then finish every file): :mod:`skillgraph.bags.recording`. The subscriptions themselves
are :mod:`ros_nodes.runtime.recording`, the files :mod:`skillgraph.bags.split`.

``skillgraph-reindex BAG``: :func:`skillgraph.bags.reindex.reindex_bag`.
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from typing import Any, cast

from rclpy.clock import Clock, ClockType, ROSClock
from skillgraph_interfaces.msg import RecorderStats

from msgs_py.qos import COMMAND_QOS
from msgs_py.recorder_msgs import stats_to_msg
from msgs_py.topics import ALL_TOPICS
from ros_nodes.runtime.lifecycle import ManagedNode
from ros_nodes.runtime.node_main import ParameterError, param, params_of, parse_cli, read_params, run_node
from ros_nodes.runtime.recording import LogTimeClock, TopicRecorder, drain_queues
from skillgraph.bags.recording import (
    DEFAULT_EXCLUDE,
    LIBRARY,
    LOG_TIME_KEY,
    STATS_TOPIC,
    RecorderConfig,
    RecordingTable,
)
from skillgraph.bags.selection import bad_regex, compile_patterns
from skillgraph.bags.split import MAX_CHUNK_TARGET_BYTES, SplitBagWriter
from skillgraph.bags.trust import PUBLISHERS_KEY

__all__ = ["DEFAULT_EXCLUDE", "LOG_TIME_KEY", "PARAMS", "STATS_TOPIC", "SplitBagWriter", "main"]

@dataclass(frozen=True)
class Params:  # their ranges are checked by RecorderConfig.from_params (ROS-free)
    output: str = param("", "bag directory to create; empty = recordings/rosbag2_<date-time> under the working "
                            "directory")
    overwrite: bool = param(False, "replace an existing bag at output (never deletes a non-bag directory)")
    # Live: a change (un)subscribes while recording; the bag keeps every topic recorded so far.
    include: list[str] = param([], "regexes (matched against the whole topic name) of topics to record; empty = all",
                               check=bad_regex, dynamic=True)
    exclude: list[str] = param(list(DEFAULT_EXCLUDE), "regexes of topics never to record; wins over include",
                               check=bad_regex, dynamic=True)
    max_bag_size_mb: float = param(0.0, "start a new .mcap file when the current one reaches this many MB (1e6 B); "
                                   "0 = never")
    max_duration_s: float = param(0.0, "start a new .mcap file when the current one spans this many seconds; 0 = never")
    chunk_size_kb: int = param(768, f"MCAP chunk size in KiB (at most {MAX_CHUNK_TARGET_BYTES // 1024}); a SIGKILL "
                               "loses at most the chunk in progress")
    flush_period_s: float = param(1.0, "finish the chunk in progress at least this often (s); bounds the loss on "
                                  "SIGKILL")
    compress: bool = param(False, "zstd-compress the MCAP chunks")
    discovery_period_s: float = param(0.5, "how often to look for new topics and publishers (s)")
    queue_depth: int = param(1000, "keep-last depth of each recording subscription")
    stats_period_s: float = param(1.0, f"period of the statistics on {STATS_TOPIC} (s); 0 = never")


PARAMS = params_of(Params)

DESCRIPTION = """\
Node "recorder": record every topic of the graph (discovered, filtered by include and
exclude) into a rosbag2 bag (metadata.yaml + .mcap, ros2msg schemas, offered QoS) with no
decode/encode on the hot path. SIGINT/SIGTERM leave a complete, indexed bag and stats.json;
after a SIGKILL run skillgraph-reindex BAG. Per-topic counts are published on /recorder/stats.

examples:
  skillgraph-record --ros-args -p output:=recordings/run1
  skillgraph-record --ros-args -p include:="['/ee_pose', '/skill/.*']" -p max_bag_size_mb:=500.0
  skillgraph-record --ros-args -p use_sim_time:=true -p output:=recordings/run1"""


class Recorder(ManagedNode, name="recorder"):
    """Node "recorder": discovers topics and writes their raw messages to a bag (managed:
    configure opens the bag, activate subscribes, deactivate unsubscribes, cleanup closes it)."""

    def configure(self) -> None:
        self.p = p = read_params(self, Params, self._live)
        try:
            config = RecorderConfig.from_params(asdict(p))
        except ValueError as exc:
            raise ParameterError(str(exc)) from exc
        self._filters = {"include": config.include, "exclude": config.exclude}
        self._table = RecordingTable(config.include, config.exclude)
        self._bag = SplitBagWriter(config.output, max_file_bytes=config.max_file_bytes, compress=p.compress,
                                   max_file_duration_ns=config.max_file_duration_ns, chunk_bytes=config.chunk_bytes,
                                   overwrite=p.overwrite).open()
        try:
            self._bag.set_metadata("recorded_by", LIBRARY)
            self._bag.set_metadata("recording_started_wall", time.strftime("%Y-%m-%dT%H:%M:%S%z"))
            # A Node's clock is a ROSClock (rclpy annotates get_clock() as the base Clock).
            self._log_clock = LogTimeClock(cast(ROSClock, self.get_clock()), self._bag)
        except BaseException:
            self._bag.close()  # a node that failed to configure still leaves a valid (empty) bag
            raise
        self._topics = TopicRecorder(self, self._table, self._bag, self._log_clock, config.queue_depth)
        self._matches = self._topics.matches
        self._started = time.monotonic()
        self._closed = False

    def _live(self, name: str, patterns: list[str]) -> None:
        """A new include or exclude (checked already by its rule): applied at once, by a discovery."""
        self._filters[name] = tuple(compile_patterns(name, patterns))
        self.get_logger().warning(f"{name} = {patterns}: re-filtering the topics")
        self._topics.refilter(list(self._filters["include"]), list(self._filters["exclude"]), discover=self.active)

    def activate(self) -> None:
        p = self.p
        self._stats_pub = self.create_publisher(RecorderStats, STATS_TOPIC, COMMAND_QOS)
        # Periodic work runs on the steady clock: under sim time a paused sim must not
        # stop discovery, flushing or statistics.
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(p.discovery_period_s, self._topics.discover, clock=steady)
        if p.flush_period_s > 0:
            self.create_timer(p.flush_period_s, self._bag.flush, clock=steady)
        if p.stats_period_s > 0:
            self.create_timer(p.stats_period_s, self._publish_stats, clock=steady)
        self.get_logger().info(f"recording into {self._bag.path}")
        self._topics.discover()

    def deactivate(self) -> None:
        self._topics.stop_all()  # the bag stays open: activate again records on into it
        self._bag.flush()  # what it holds is safe in the file while nothing more comes

    # ---- statistics and shutdown

    def stats(self) -> dict[str, Any]:
        """Per-topic counters as published on /recorder/stats and saved to stats.json."""
        return self._table.stats(self._bag.path, self._bag.files, self._bag.durable_counts,
                                 time.monotonic() - self._started)

    def _publish_stats(self) -> None:
        self._stats_pub.publish(stats_to_msg(self.stats()))

    def drain(self, spin_once: Callable[[float], None]) -> None:
        """After a stop request: take what is still queued (``drain_queues``: until 0.1 s without a
        message, at most 1 s)."""
        if self.active:
            drain_queues(spin_once, lambda: self._table.received)

    def close_bag(self) -> None:
        """Finish the bag (last chunk, summaries, metadata.yaml), write stats.json, log. Idempotent."""
        if self._closed:
            return
        self._closed = True
        self._log_clock.note()  # written at the start already; again only if the clock changed
        # Who published: a trainer refuses a bag whose contract topic had a second publisher.
        self._bag.set_metadata(PUBLISHERS_KEY, json.dumps(self._matches.total, sort_keys=True))
        self._bag.close()
        stats = self.stats()
        self.counters = {"recorded": self._table.received, "recorder_lost_messages": self._table.seq_gaps,
                         "foreign_publishers": self._foreign_publishers()}
        stats["closed"] = True
        (self._bag.path / "stats.json").write_text(json.dumps(stats, indent=2) + "\n", encoding="utf-8")
        self.get_logger().info(self._table.summary(self._bag.path, len(self._bag.files)))

    def _foreign_publishers(self) -> int:
        """Publishers beyond the graph's one on each contract topic (every contract topic has one)."""
        extra = {t: self._matches.extra(t) for t in self._table.everything if t in ALL_TOPICS}
        for topic, n in extra.items():
            if n:
                self.get_logger().error(f"{topic}: {n + 1} publishers matched where the graph has one; the bag "
                                        "holds a stranger's messages (trainers refuse it)")
        return sum(extra.values())

    def release(self) -> None:
        self.close_bag()


def main(args: Sequence[str] | None = None) -> int:
    """Console script ``skillgraph-record``."""
    argv = list(sys.argv if args is None else args)
    parse_cli(argv, DESCRIPTION, PARAMS, prog="skillgraph-record")
    return run_node(Recorder, argv, direct=True)


if __name__ == "__main__":
    sys.exit(main())
