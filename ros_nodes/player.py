"""``skillgraph-play BAG``: replay a rosbag2 bag onto its topics, free-running or lock-stepped.

    skillgraph-play recordings/run1                                   # recorded timing
    skillgraph-play recordings/run1 --ros-args -p rate:=0.0           # as fast as possible
    # a graph run's bag drives a fresh skill_executor again, step by step (what the tests do):
    skillgraph-play recordings/runs/<run>/bag --ros-args -p lockstep:=true -p step_by:=header_stamp \
        -p wait_for_subscribers:=true -p "topics:=['/ee_pose', '/sequencer/progress', '/skill/param_delta']"

Node "player". Messages go out as the recorded CDR bytes (``Publisher.publish(bytes)``
publishes serialised data in rclpy 7; nothing is deserialised), one publisher per topic.
Publisher QoS: the strongest of the offers recorded in the bag (reliable if any publisher
was, transient local if any was: a stronger offer matches every weaker request), else the
contract's profile (``msgs_py.qos``), else reliable/volatile; keep-last ``queue_depth``
(latched topics keep their contract depth, 1), so a fast replay of reliable topics
does not overwrite samples a subscriber has not acknowledged yet.

Time. The player paces itself on the steady clock, never on ROS time (it is the time
source). When the bag has no ``/clock`` and ``publish_clock`` is true it publishes one
built from the bag's log times: before each lockstep step, and free-running whenever bag
time advanced by 1/``clock_rate_hz`` (0 = at every new log time). A bag that has
``/clock`` replays its own. Nodes under ``use_sim_time:=true`` then run on the bag's time.

Modes.
* free-running: a message logged at t is published at start + (t - t_first) / ``rate``;
  ``rate:=0`` publishes back to back (in batches, so the node stays responsive).
* lockstep (``lockstep:=true``): a step is every message sharing one log time (the
  sim stamps a control step's messages with one sim time), or with ``step_by:=header_stamp``
  every consecutive message carrying one header stamp (read from the CDR bytes of
  stamped types: a bag recorded on wall time still replays step by step). The player publishes a step,
  then waits until a message arrives on ``lockstep_topic`` (any type; that topic is not
  replayed) or ``lockstep_timeout_s`` passes, then publishes the next step. So a recorded
  run drives the graph again at the speed the graph answers.

Start-up waits (bounded by ``start_timeout_s``): for a subscriber on every replayed topic
(and /clock) when ``wait_for_subscribers`` is true, and in lockstep for a publisher on
``lockstep_topic``. The player sees a match from its own side; a best-effort reader can
need a few milliseconds more before it accepts the player's samples, and best effort never
resends, so give ``start_delay_s`` when the first best-effort samples matter. At the end of
the bag the player waits (at most ``ack_timeout_s``) until reliable subscribers acknowledged
every message -- Fast DDS acknowledges on its heartbeat, every 3 s, so this wait is often
~3 s; in lockstep an answered last step already proves delivery and there is no wait -- then
logs what it played and exits 0; it exits 1 when it played fewer or more messages than the
bag's metadata lists for the selected topics (a damaged bag, or a metadata.yaml that lies),
and 2 when the selection matches none of the bag's topics.
"""

from __future__ import annotations

import re
import struct
import sys
import time
from collections.abc import Iterator, Sequence
from contextlib import suppress
from pathlib import Path
from typing import Any

from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.highlevel import AnyReader
from rosgraph_msgs.msg import Clock as ClockMsg

from msgs_py import topics as T
from msgs_py.convert import clock_to_msg
from msgs_py.qos import TOPIC_QOS, qos_for
from ros_nodes.runtime.node_main import Param, ParameterError, declare_params, parse_cli, run_node
from skillgraph.bags.rosbag import check_bag_chunks
from skillgraph.errors import BagError

__all__ = ["PARAMS", "Player", "main", "replay_qos"]

# Types whose CDR starts with a stamp (std_msgs/Header or builtin_interfaces/Time first).
_STAMPED_TYPES = frozenset({
    "geometry_msgs/msg/PoseStamped", "sensor_msgs/msg/JointState", "sensor_msgs/msg/Image",
    "diagnostic_msgs/msg/DiagnosticArray", "rosgraph_msgs/msg/Clock",
})

PARAMS = (
    Param("bag", "", "bag directory to play (the BAG argument sets it too)"),
    Param("rate", 1.0, "free-running rate factor: 1.0 = recorded timing, 2.0 = twice as fast, 0 = as fast as possible"),
    Param("topics", [], "regexes (matched against the whole topic name) of topics to play; empty = all"),
    Param("lockstep", False, "publish one recorded time step, then wait for a message on lockstep_topic"),
    Param("lockstep_topic", T.POSE_TARGET, "lockstep: a message here releases the next step; never replayed"),
    Param("lockstep_type", "", "lockstep: type of lockstep_topic when neither the bag nor the contract knows it"),
    Param("lockstep_timeout_s", 1.0, "lockstep: publish the next step anyway after this long (s)"),
    Param("step_by", "log_time", "lockstep: what makes a step: log_time (messages logged at one time) or "
          "header_stamp (consecutive messages with one header stamp; unstamped ones join the step before) -- "
          "for bags recorded on wall time from a sim-time graph"),
    Param("publish_clock", True, "publish /clock from the bag's log times when the bag has no /clock"),
    Param("clock_rate_hz", 100.0,
          "free-running: synthesised /clock messages per second of bag time; 0 = every new time"),
    Param("queue_depth", 1000, "keep-last depth of the replay publishers (latched topics keep their own)"),
    Param("wait_for_subscribers", False,
          "before playing, wait until every replayed topic (and /clock) has a subscriber"),
    Param("start_timeout_s", 10.0, "longest wait for subscribers and for the lockstep publisher (s)"),
    Param("ack_timeout_s", 5.0, "at the end, longest wait for reliable subscribers to acknowledge everything (s)"),
    Param("start_delay_s", 0.0, "extra delay before the first message, after the waits (s)"),
)

DESCRIPTION = """\
Node "player": replay a rosbag2 bag (raw CDR, no decode) onto its topics, free-running at a
rate factor or lock-stepped on a topic of the live graph, publishing /clock from the bag's
times. Exits 0 at the end of the bag.

examples:
  skillgraph-play recordings/run1
  skillgraph-play recordings/run1 --ros-args -p rate:=0.0
  skillgraph-play recordings/runs/<run>/bag --ros-args -p lockstep:=true -p step_by:=header_stamp \
      -p wait_for_subscribers:=true -p "topics:=['/ee_pose', '/sequencer/progress', '/skill/param_delta']"
  (a graph bag's log times are receive times: step by header stamp; replay only what the
  node under test reads, and wait until it subscribes, or its first steps are lost)"""

_BATCH = 200  # messages per timer callback at rate 0: other callbacks still get their turn
_MAX_SLEEP_NS = 100_000_000  # re-check at least every 0.1 s
_END_LINGER_NS = 200_000_000  # let the middleware send the last best-effort samples


def _ns() -> int:
    return time.monotonic_ns()


def replay_qos(topic: str, offered: Sequence[Any], depth: int) -> QoSProfile:
    """Publisher QoS for replaying ``topic`` given the bag's offered profiles (rosbags Qos)."""
    contract = TOPIC_QOS.get(topic)
    if offered:
        reliable = any(q.reliability.name == "RELIABLE" for q in offered)
        latched = any(q.durability.name == "TRANSIENT_LOCAL" for q in offered)
    elif contract is not None:
        reliable = contract.reliability == ReliabilityPolicy.RELIABLE
        latched = contract.durability == DurabilityPolicy.TRANSIENT_LOCAL
    else:
        reliable, latched = True, False
    if latched:
        keep = contract.depth if contract is not None else 1
    else:
        keep = max(depth, contract.depth if contract is not None else 0)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=keep,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


class Player(Node):
    """Node "player": replays one bag, then sets ``exit_code`` (0)."""

    def __init__(self, bag: str | Path | None = None) -> None:
        super().__init__("player")
        p = declare_params(self, PARAMS)
        if p["rate"] < 0:
            raise ParameterError(f"parameter 'rate' must be >= 0, got {p['rate']}")
        for name in ("lockstep_timeout_s", "clock_rate_hz", "start_timeout_s", "start_delay_s", "ack_timeout_s"):
            if p[name] < 0:
                raise ParameterError(f"parameter {name!r} must be >= 0, got {p[name]}")
        if p["queue_depth"] <= 0:
            raise ParameterError(f"parameter 'queue_depth' must be positive, got {p['queue_depth']}")
        if p["step_by"] not in ("log_time", "header_stamp"):
            raise ParameterError(f"parameter 'step_by' must be log_time or header_stamp, got {p['step_by']!r}")
        bag_path = Path(bag) if bag else Path(p["bag"]) if p["bag"] else None
        if bag_path is None:
            raise ParameterError("no bag to play: give BAG or -p bag:=PATH")
        self.exit_code: int | None = None
        self._p = p
        self._rate = float(p["rate"])
        self._lockstep = bool(p["lockstep"])
        self._lockstep_topic = p["lockstep_topic"]
        patterns = []
        for pat in p["topics"]:
            try:
                patterns.append(re.compile(pat))
            except re.error as exc:
                raise ParameterError(f"parameter 'topics': {pat!r} is not a valid regex: {exc}") from exc

        self._bag_path = bag_path
        self._reader = self._open(bag_path)
        bag_types = {c.topic: c.msgtype for c in self._reader.connections}
        chosen: dict[str, Any] = {}
        for conn in self._reader.connections:
            if self._lockstep and conn.topic == self._lockstep_topic:
                continue  # the live graph produces it now
            if patterns and not any(r.fullmatch(conn.topic) for r in patterns):
                continue
            if conn.topic in chosen:
                if chosen[conn.topic].msgtype != conn.msgtype:
                    self.get_logger().warning(f"{conn.topic}: bag has types {chosen[conn.topic].msgtype} and "
                                              f"{conn.msgtype}; playing only the first")
                continue
            chosen[conn.topic] = conn
        self._replay_pubs: dict[str, Any] = {}
        self._reliable: list[Any] = []
        for topic, conn in chosen.items():
            cls = self._msg_class(conn.msgtype, topic)
            qos = replay_qos(topic, conn.ext.offered_qos_profiles, p["queue_depth"])
            pub = self.create_publisher(cls, topic, qos)
            self._replay_pubs[topic] = pub
            if qos.reliability == ReliabilityPolicy.RELIABLE:
                self._reliable.append(pub)
        self._connections = [c for c in self._reader.connections if c.topic in chosen and chosen[c.topic] is c]
        # What the bag's metadata says the selection holds: the end checks it was all played.
        self._expected = sum(c.msgcount for c in self._connections)
        if not self._connections and self._reader.message_count:
            raise ParameterError(f"nothing to play: the selection (topics {p['topics'] or 'all'}"
                                 f"{', minus ' + self._lockstep_topic if self._lockstep else ''}) matches none of the "
                                 f"bag's topics {sorted(bag_types)}")
        self._published: dict[str, int] = dict.fromkeys(self._replay_pubs, 0)

        self._clock_pub = None
        if p["publish_clock"] and T.CLOCK not in bag_types:
            self._clock_pub = self.create_publisher(ClockMsg, T.CLOCK, qos_for(T.CLOCK))
        self._clock_step_ns = int(1e9 / p["clock_rate_hz"]) if p["clock_rate_hz"] > 0 else 0
        self._last_clock_ns: int | None = None

        self._ack_sub = None
        if self._lockstep:
            ack_type = (bag_types.get(self._lockstep_topic) or T.TOPIC_TYPES.get(self._lockstep_topic)
                        or p["lockstep_type"])
            if not ack_type:
                raise ParameterError(
                    f"lockstep topic {self._lockstep_topic} is not in the bag or the contract; set lockstep_type"
                )
            ack_qos = qos_for(self._lockstep_topic) if self._lockstep_topic in TOPIC_QOS else QoSProfile(depth=10)
            # Best effort and volatile accept every publisher; only arrival matters here.
            ack_qos.reliability = ReliabilityPolicy.BEST_EFFORT
            ack_qos.durability = DurabilityPolicy.VOLATILE
            self._ack_sub = self.create_subscription(
                self._msg_class(ack_type, self._lockstep_topic), self._lockstep_topic, self._on_ack, ack_qos, raw=True
            )

        # rosbags reads *every* connection when given none: an empty selection plays nothing.
        self._messages: Iterator[tuple[Any, int, bytes]] = (
            self._reader.messages(connections=self._connections) if self._connections else iter(())
        )
        if p["step_by"] == "header_stamp":
            self._messages = iter(self._by_stamp(self._messages))
        self._next: tuple[Any, int, bytes] | None = None
        self._state = "starting"
        self._started_ns = _ns()
        self._play_start_ns = 0
        self._bag_start_ns: int | None = None
        self._awaiting_ack = False
        self._ack_deadline_ns = 0
        self._steps = 0
        self._timeouts = 0
        self._drain_deadline_ns = 0
        self._linger_until_ns = 0
        self._delivered = False
        self._end_ns = 0
        # Pacing on the steady clock: the player is the time source, not a follower of it.
        self._timer = self.create_timer(0.01, self._tick, clock=Clock(clock_type=ClockType.STEADY_TIME))
        mode = "lockstep on " + self._lockstep_topic if self._lockstep else f"rate {self._rate:g}"
        self.get_logger().info(
            f"playing {bag_path} ({self._reader.message_count} messages, {len(self._replay_pubs)} topics, {mode})"
        )

    # ---- setup helpers

    @staticmethod
    def _open(path: Path) -> AnyReader:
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

    @staticmethod
    def _msg_class(msgtype: str, topic: str) -> type:
        try:
            return T.msg_class(msgtype)
        except (ValueError, ImportError, AttributeError) as exc:
            raise BagError(f"cannot play {topic}: message type {msgtype} is not installed ({exc})") from exc

    # ---- the state machine, driven by one steady-clock timer (and the lockstep acks)

    def _sleep_until(self, due_ns: int) -> None:
        """Next tick at ``due_ns`` (monotonic), at most 0.1 s away."""
        delay = min(max(0, due_ns - _ns()), _MAX_SLEEP_NS)
        self._timer.timer_period_ns = max(delay, 1)
        self._timer.reset()

    def _tick(self) -> None:
        if self._state == "starting":
            self._tick_starting()
        elif self._state == "delay":
            self._tick_delay()
        elif self._state == "playing":
            if self._lockstep:
                if self._awaiting_ack and _ns() >= self._ack_deadline_ns:
                    self._timeouts += 1
                    self._publish_step()
                elif self._awaiting_ack:
                    self._sleep_until(self._ack_deadline_ns)
            else:
                self._tick_free()
        elif self._state == "draining":
            self._tick_draining()

    def _ready_to_start(self) -> bool:
        if self._p["wait_for_subscribers"]:
            pubs = [*self._replay_pubs.values(), *([self._clock_pub] if self._clock_pub is not None else [])]
            if any(pub.get_subscription_count() == 0 for pub in pubs):
                return False
        return not (self._ack_sub is not None and self._ack_sub.get_publisher_count() == 0)

    def _tick_starting(self) -> None:
        now = _ns()
        waited_ns = now - self._started_ns
        timeout_ns = int(self._p["start_timeout_s"] * 1e9)
        if not self._ready_to_start():
            if waited_ns < timeout_ns:
                self._sleep_until(now + 10_000_000)
                return
            self.get_logger().warning(f"start-up wait timed out after {self._p['start_timeout_s']:g} s; playing anyway")
        self._play_start_ns = now + int(self._p["start_delay_s"] * 1e9)
        self._next = next(self._messages, None)
        if self._next is not None:
            self._bag_start_ns = self._next[1]
        self._state = "delay"
        self._tick_delay()

    def _tick_delay(self) -> None:
        if _ns() < self._play_start_ns:
            self._sleep_until(self._play_start_ns)
            return
        self._state = "playing"
        if self._lockstep:
            self._publish_step()
        else:
            self._tick_free()

    def _publish_clock(self, t_ns: int, force: bool) -> None:
        if self._clock_pub is None:
            return
        last = self._last_clock_ns
        if last is not None and t_ns <= last:
            return
        if force or last is None or t_ns - last >= self._clock_step_ns:
            self._clock_pub.publish(clock_to_msg(t_ns))
            self._last_clock_ns = t_ns

    def _publish(self, item: tuple[Any, int, bytes], force_clock: bool = False) -> None:
        conn, t_ns, raw = item
        self._publish_clock(t_ns, force_clock)
        # publish() takes serialised data only as `bytes` (not memoryview/bytearray).
        self._replay_pubs[conn.topic].publish(raw if type(raw) is bytes else bytes(raw))
        self._published[conn.topic] += 1

    def _tick_free(self) -> None:
        assert self._bag_start_ns is not None or self._next is None
        for _ in range(_BATCH):
            item = self._next
            if item is None:
                self._finish()
                return
            if self._rate > 0:
                assert self._bag_start_ns is not None  # the assert above: there is a message
                due = self._play_start_ns + int((item[1] - self._bag_start_ns) / self._rate)
            else:
                due = self._play_start_ns
            if due > _ns():
                self._sleep_until(due)
                return
            self._publish(item)
            self._next = next(self._messages, None)
        self._sleep_until(0)  # batch full: come back at once, after other callbacks

    def _publish_step(self, answered: bool = False) -> None:
        """Lockstep: publish every message of the next log time, then await an ack."""
        self._awaiting_ack = False
        item = self._next
        if item is None:
            self._finish(delivered=answered)
            return
        step_ns = self._step_key(item)
        first = True
        while item is not None and self._step_key(item, step_ns) == step_ns:
            self._publish(item, force_clock=first)
            first = False
            item = next(self._messages, None)
        self._next = item
        self._steps += 1
        self._awaiting_ack = True
        self._ack_deadline_ns = _ns() + int(self._p["lockstep_timeout_s"] * 1e9)
        self._sleep_until(self._ack_deadline_ns)

    def _by_stamp(self, items: Iterator[tuple[Any, int, bytes]]) -> list[tuple[Any, int, bytes]]:
        """The bag's messages in header-stamp order (stable; an unstamped message keeps its
        place after the stamped one before it). A recorder logs receive times, and under load
        a step's messages can be logged after the next step's: the stamps say which step is
        which. Reads the whole bag into memory (replays of runs are tens of MB)."""
        keyed: list[tuple[int, int, tuple[Any, int, bytes]]] = []
        key = -1
        for item in items:
            k = self._step_key(item, key)
            key = k if k is not None else key
            keyed.append((key, len(keyed), item))
        keyed.sort(key=lambda x: (x[0], x[1]))
        return [item for _, _, item in keyed]

    def _step_key(self, item: tuple[Any, int, bytes], current: int | None = None) -> int | None:
        """The step an item belongs to: its log time, or its header stamp (``step_by``)."""
        conn, t_ns, raw = item
        if self._p["step_by"] != "header_stamp":
            return t_ns
        if conn.msgtype not in _STAMPED_TYPES or len(raw) < 12:
            return current  # unstamped: part of the step in progress
        sec, nsec = struct.unpack_from("<iI" if raw[1] else ">iI", raw, 4)  # after the 4-byte CDR header
        return sec * 1_000_000_000 + nsec

    def _on_ack(self, _raw: bytes) -> None:
        if self._state == "playing" and self._awaiting_ack:
            self._publish_step(answered=True)

    def _finish(self, delivered: bool = False) -> None:
        """End of the bag; ``delivered``: the graph answered the last step, so it has everything."""
        self._state = "draining"
        self._awaiting_ack = False
        now = _ns()
        self._delivered = delivered
        self._end_ns = now
        self._drain_deadline_ns = now + (0 if delivered else int(self._p["ack_timeout_s"] * 1e9))
        self._linger_until_ns = now + _END_LINGER_NS
        self._sleep_until(self._linger_until_ns)

    def _tick_draining(self) -> None:
        now = _ns()
        acked = self._delivered or all(pub.wait_for_all_acked(Duration(seconds=0)) for pub in self._reliable)
        if now < self._linger_until_ns or (not acked and now < self._drain_deadline_ns):
            self._sleep_until(now + 10_000_000)
            return
        if not acked:
            self.get_logger().warning("end of bag: some reliable subscribers did not acknowledge every message")
        total = sum(self._published.values())
        lines = [f"played {total} messages from {self._bag_path} in {(self._end_ns - self._play_start_ns) / 1e9:.3f} s"
                 f" (then {(now - self._end_ns) / 1e9:.2f} s for the last deliveries)"]
        if self._lockstep:
            lines.append(f"  lockstep: {self._steps} steps, "
                         f"{self._timeouts} timed out waiting for {self._lockstep_topic}")
        lines += [f"  {t}: {n}" for t, n in sorted(self._published.items())]
        self.get_logger().info("\n".join(lines))
        self._state = "done"
        self._timer.cancel()
        self.exit_code = 0
        if total != self._expected:
            # The files hold other than what the metadata says: a damaged or edited bag.
            self.get_logger().error(f"played {total} of the {self._expected} messages the bag's metadata lists for "
                                    f"the selected topics: {self._bag_path} is damaged or its metadata.yaml is wrong "
                                    f"(skillgraph-reindex rebuilds it from the files)")
            self.exit_code = 1

    # ---- counters and shutdown

    @property
    def published(self) -> dict[str, int]:
        """Messages published so far, per topic."""
        return dict(self._published)

    def destroy_node(self) -> None:
        with suppress(Exception):  # closing a reader must not hide the shutdown
            self._reader.close()
        super().destroy_node()


def main(args: Sequence[str] | None = None) -> int:
    """Console script ``skillgraph-play``."""
    argv = list(sys.argv if args is None else args)
    ns = parse_cli(
        argv,
        DESCRIPTION,
        PARAMS,
        prog="skillgraph-play",
        configure=lambda parser: parser.add_argument("bag", nargs="?", help="the bag directory to play"),
    )
    return run_node(lambda: Player(bag=ns.bag), argv)


if __name__ == "__main__":
    sys.exit(main())
