"""The rclpy side of ``skillgraph-record`` (``ros_nodes.recorder``): discovery and the recording
subscriptions (:class:`TopicRecorder`) with their hot-path callback, the clock of the log times,
the drain at a stop.

What is recorded and counted (topic selection, the QoS rules, the statistics) is the ROS-free
:mod:`skillgraph.bags.recording`; the files are :mod:`skillgraph.bags.split`.
"""

from __future__ import annotations

import re
import time
from collections.abc import Callable, Iterable
from typing import Any

from rclpy.clock import ROSClock
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from msgs_py.qos import to_rosbags_qos
from msgs_py.topics import msg_class
from ros_nodes.runtime.sources import MatchCounter
from skillgraph.bags.recording import LOG_TIME_KEY, Offer, Recording, RecordingTable
from skillgraph.bags.split import SplitBagWriter
from skillgraph.errors import BagError

__all__ = ["DRAIN_IDLE_S", "DRAIN_MAX_S", "LogTimeClock", "TopicRecorder", "drain_queues", "offers", "subscribe"]

DRAIN_IDLE_S = 0.1  # at a stop: done once no message arrived for this long ...
DRAIN_MAX_S = 1.0  # ... or after this long in any case


def offers(publishers: Iterable[Any]) -> list[Offer]:
    """(reliable, transient local) of each publisher (``get_publishers_info_by_topic``'s entries)."""
    return [(x.qos_profile.reliability == ReliabilityPolicy.RELIABLE,
             x.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL) for x in publishers]


class LogTimeClock:
    """The clock of the log times: ROS time (``/clock``) under use_sim_time, else wall time.

    ``sim_time`` is read per message; :meth:`refresh` follows a use_sim_time set at run time.
    Without sim time ROS time is the system clock: ``time.time_ns()`` gives the same stamp
    for ~1/20 of ``Clock.now()``'s cost (which builds a Time object per call). The bag says
    which clock (``LOG_TIME_KEY``; skillgraph-bag info labels the times by it), at the start and
    whenever it changes: into the file at once, so a killed recorder's bag keeps it and
    skillgraph-reindex carries it over.
    """

    def __init__(self, ros_clock: ROSClock, bag: SplitBagWriter) -> None:
        self.ros_clock = ros_clock
        self._bag = bag
        self.sim_time = ros_clock.ros_time_is_active
        self._noted = ""  # what the bag says so far
        self.note()

    def refresh(self) -> None:
        self.sim_time = self.ros_clock.ros_time_is_active
        self.note()

    def note(self) -> None:
        clock = "sim" if self.sim_time else "wall"
        if clock != self._noted:
            self._noted = clock
            self._bag.set_metadata(LOG_TIME_KEY, clock)


def subscribe(node: Node, rec: Recording, cls: type, depth: int, bag: SplitBagWriter, clock: LogTimeClock,
              matches: MatchCounter) -> Any:
    """A raw subscription to ``rec.topic`` with the QoS ``rec`` requests (keep-last ``depth``), each
    message written to ``bag`` at its receive time and counted in ``rec``; watched by ``matches``."""
    qos = QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if rec.reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if rec.transient_local else DurabilityPolicy.VOLATILE,
    )
    write = bag.write
    ros_now = clock.ros_clock.now
    wall_ns = time.time_ns
    topic = rec.topic

    def on_message(data: bytes, info: dict[str, Any]) -> None:
        # The hot path (DirectSpinner drains the queue through it): a stamp, a copy of
        # the raw bytes into the chunk buffer, two counters. No logging, no decoding.
        write(topic, ros_now().nanoseconds if clock.sim_time else wall_ns(), data)
        rec.received += 1
        seq = info.get("publication_sequence_number")
        if seq is not None:
            last = rec.last_seq
            if last is not None and seq > last + 1 and rec.publishers == 1:
                rec.seq_gaps += seq - last - 1
            rec.last_seq = seq

    # rclpy annotates the callback as one-argument; it also takes (msg, message info)
    sub = node.create_subscription(cls, topic, on_message, qos, raw=True)  # type: ignore[arg-type]
    matches.watch(node, sub, topic)
    return sub


class TopicRecorder:
    """Discovery and the recording subscriptions of ``node``: a subscription per recorded topic
    (bookkept in ``table``), started once the topic has a publisher, re-made when a publisher
    offers less than it requests; ``matches`` counts the publishers ever matched."""

    def __init__(self, node: Node, table: RecordingTable, bag: SplitBagWriter, clock: LogTimeClock,
                 depth: int) -> None:
        self._node, self.table, self._bag, self._clock, self._depth = node, table, bag, clock, depth
        self.matches = MatchCounter()  # publishers ever matched per topic, the short-lived ones too

    def discover(self) -> None:
        self._clock.refresh()  # use_sim_time may be set at run time
        for topic, types in self._node.get_topic_names_and_types():
            verdict = self.table.triage(topic)
            if verdict == "recording":
                self._check_qos(self.table.recordings[topic])
            elif verdict == "excluded":
                self._node.get_logger().info(f"not recording {topic} (include/exclude)")
            elif verdict == "new":
                self._start(topic, types)
            elif verdict == "resumed":
                self._resume(topic)

    def refilter(self, include: list[re.Pattern[str]], exclude: list[re.Pattern[str]], discover: bool = True) -> None:
        """New include/exclude regexes while recording (checked already): unsubscribe from the topics
        they leave out (what they recorded stays in the bag), subscribe to those they now let in
        (``discover``: now; an inactive recorder subscribes nowhere until it is activated)."""
        for rec in self.table.refilter(include, exclude):
            self._stop(rec)
            self._node.get_logger().info(f"not recording {rec.topic} any more (include/exclude changed); "
                                         f"{rec.received} message(s) of it in the bag")
        if discover:
            self.discover()

    def stop_all(self) -> None:
        """Unsubscribe from every topic (the recorder deactivated); the bag stays open."""
        for rec in self.table.stop_all():
            self._stop(rec)

    def _stop(self, rec: Recording) -> None:
        if rec.subscription is not None:
            self._node.destroy_subscription(rec.subscription)
            rec.subscription = None

    def _resume(self, topic: str) -> None:
        pubs = self._node.get_publishers_info_by_topic(topic)
        if not pubs:
            return
        rec = self.table.resume(topic, offers(pubs))  # registered in the bag already: same channel
        rec.subscription = self._subscribe(rec, msg_class(rec.msgtype))
        self._node.get_logger().info(f"recording {topic} again ({rec.qos_text}, {len(pubs)} publisher(s))")

    def _start(self, topic: str, types: list[str]) -> None:
        log = self._node.get_logger()
        pubs = self._node.get_publishers_info_by_topic(topic)
        if not pubs:
            return  # only subscribers so far: no QoS to match and nothing to record yet
        msgtype = types[0]
        if len(types) > 1:
            log.warning(f"{topic} has several types {types}; recording {msgtype}")
        try:
            cls = msg_class(msgtype)
        except (ValueError, ImportError, AttributeError) as exc:
            log.error(f"not recording {topic}: type {msgtype} is not installed ({exc})")
            self.table.ignored.add(topic)
            return
        try:
            self._bag.add_topic(topic, msgtype, [to_rosbags_qos(x.qos_profile) for x in pubs])
        except BagError as exc:
            log.error(f"not recording {topic}: {exc}")
            self.table.ignored.add(topic)
            return
        rec = Recording.from_offers(topic, msgtype, offers(pubs))
        rec.subscription = self._subscribe(rec, cls)
        self.table.recordings[topic] = rec
        log.info(f"recording {topic} [{msgtype}] ({rec.qos_text}, {len(pubs)} publisher(s))")

    def _check_qos(self, rec: Recording) -> None:
        """Re-subscribe with a weaker QoS when a new publisher offers less than we request."""
        if not rec.adapt(offers(self._node.get_publishers_info_by_topic(rec.topic))):
            return
        old = rec.subscription
        rec.subscription = self._subscribe(rec, msg_class(rec.msgtype))
        self._node.destroy_subscription(old)
        self._node.get_logger().warning(f"{rec.topic}: a publisher offers less than the recording subscription "
                                        f"requested; re-subscribed {rec.qos_text}")

    def _subscribe(self, rec: Recording, cls: type) -> Any:
        return subscribe(self._node, rec, cls, self._depth, self._bag, self._clock, self.matches)


def drain_queues(spin_once: Callable[[float], None], received: Callable[[], int]) -> None:
    """After a stop request: spin until ``received()`` stayed the same for ``DRAIN_IDLE_S``, at most
    ``DRAIN_MAX_S``.

    Without this, messages DDS already delivered but the executor had not yet handed
    to a callback -- a backlog under load, or the last messages of nodes stopped just
    before the recorder -- would be missing from the bag.
    """
    deadline = time.monotonic() + DRAIN_MAX_S
    last = received()
    idle_since = time.monotonic()
    while (now := time.monotonic()) < deadline and now - idle_since < DRAIN_IDLE_S:
        spin_once(0.01)
        total = received()
        if total != last:
            last, idle_since = total, time.monotonic()
