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

import sys
import time
from collections.abc import Sequence
from contextlib import suppress
from dataclasses import asdict, dataclass
from pathlib import Path

from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from msgs_py import topics as T
from ros_nodes.runtime.node_main import ParameterError, param, params_of, parse_cli, read_params, run_node
from ros_nodes.runtime.replay import ReplayPublishers, ack_subscription, replay_qos
from skillgraph.bags.playback import Playback, PlaybackConfig, open_bag, select_connections

__all__ = ["PARAMS", "Player", "main", "replay_qos"]

@dataclass(frozen=True)
class Params:  # their ranges are checked by PlaybackConfig.from_params (ROS-free)
    bag: str = param("", "bag directory to play (the BAG argument sets it too)")
    rate: float = param(1.0, "free-running rate: 1.0 = recorded timing, 2.0 = twice as fast, 0 = as fast as possible")
    topics: list[str] = param([], "regexes (matched against the whole topic name) of topics to play; empty = all")
    lockstep: bool = param(False, "publish one recorded time step, then wait for a message on lockstep_topic")
    lockstep_topic: str = param(T.POSE_TARGET, "lockstep: a message here releases the next step; never replayed")
    lockstep_type: str = param("", "lockstep: type of lockstep_topic when neither the bag nor the contract knows it")
    lockstep_timeout_s: float = param(1.0, "lockstep: publish the next step anyway after this long (s)")
    step_by: str = param("log_time", "lockstep: what makes a step: log_time (messages logged at one time) or "
                         "header_stamp (consecutive messages with one header stamp; unstamped ones join the step "
                         "before) -- for bags recorded on wall time from a sim-time graph")
    publish_clock: bool = param(True, "publish /clock from the bag's log times when the bag has no /clock")
    clock_rate_hz: float = param(100.0, "free-running: synthesised /clock messages per second of bag time; 0 = "
                                 "every new time")
    queue_depth: int = param(1000, "keep-last depth of the replay publishers (latched topics keep their own)")
    wait_for_subscribers: bool = param(False, "before playing, wait until every replayed topic (and /clock) has a "
                                       "subscriber")
    start_timeout_s: float = param(10.0, "longest wait for subscribers and for the lockstep publisher (s)")
    ack_timeout_s: float = param(5.0, "at the end, longest wait for reliable subscribers to acknowledge everything (s)")
    start_delay_s: float = param(0.0, "extra delay before the first message, after the waits (s)")


PARAMS = params_of(Params)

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

_MAX_SLEEP_NS = 100_000_000  # re-check at least every 0.1 s


class Player(Node):
    """Node "player": replays one bag, then sets ``exit_code`` (0; 1 when it played other than the
    bag's metadata lists). The schedule is :class:`skillgraph.bags.playback.Playback`."""

    _open = staticmethod(open_bag)

    def __init__(self, bag: str | Path | None = None) -> None:
        super().__init__("player")
        p = read_params(self, Params)
        try:
            config = PlaybackConfig.from_params(asdict(p), bag)
        except ValueError as exc:
            raise ParameterError(str(exc)) from exc
        self.exit_code: int | None = None
        self._bag_path = config.bag
        self._reader = self._open(config.bag)
        bag_types = {c.topic: c.msgtype for c in self._reader.connections}
        try:
            chosen = select_connections(self._reader.connections, config, self._reader.message_count,
                                        warn=self.get_logger().warning)
        except ValueError as exc:
            raise ParameterError(str(exc)) from exc
        clock = p.publish_clock and T.CLOCK not in bag_types  # a bag with /clock replays its own
        self._out = ReplayPublishers(self, chosen, p.queue_depth, clock=clock)
        self._wait_for_subscribers = bool(p.wait_for_subscribers)
        self._ack_sub = None
        if config.lockstep:
            self._ack_sub = ack_subscription(self, config.lockstep_topic, bag_types, p.lockstep_type, self._on_ack)
        self._play = Playback(
            self._reader, list(chosen.values()), config, publish=self._out.publish,
            publish_clock=self._out.publish_clock if self._out.clock is not None else None,
            ready=self._ready_to_start, acked=self._out.all_acked, warn=self.get_logger().warning,
        )
        # Pacing on the steady clock: the player is the time source, not a follower of it.
        self._timer = self.create_timer(0.01, self._tick, clock=Clock(clock_type=ClockType.STEADY_TIME))
        mode = "lockstep on " + config.lockstep_topic if config.lockstep else f"rate {config.rate:g}"
        self.get_logger().info(
            f"playing {config.bag} ({self._reader.message_count} messages, {len(self._out.pubs)} topics, {mode})"
        )

    def _ready_to_start(self) -> bool:
        if self._wait_for_subscribers and not self._out.subscribed():
            return False
        return not (self._ack_sub is not None and self._ack_sub.get_publisher_count() == 0)

    # ---- driving the schedule: one steady-clock timer, and the lockstep acks

    def _sleep_until(self, due_ns: int) -> None:
        """Next tick at ``due_ns`` (monotonic), at most 0.1 s away."""
        delay = min(max(0, due_ns - time.monotonic_ns()), _MAX_SLEEP_NS)
        self._timer.timer_period_ns = max(delay, 1)
        self._timer.reset()

    def _tick(self) -> None:
        due = self._play.tick()
        if due is not None:
            self._sleep_until(due)
            return
        self.get_logger().info(self._play.report())
        self._timer.cancel()
        self.exit_code = 0
        miscount = self._play.miscount()
        if miscount is not None:
            self.get_logger().error(miscount)
            self.exit_code = 1

    def _on_ack(self, _raw: bytes) -> None:
        due = self._play.on_ack()
        if due is not None:
            self._sleep_until(due)

    # ---- counters and shutdown

    @property
    def published(self) -> dict[str, int]:
        """Messages published so far, per topic."""
        return dict(self._play.published)

    def destroy_node(self) -> None:
        with suppress(Exception):  # closing a reader must not hide the shutdown
            self._reader.close()
        super().destroy_node()


def main(args: Sequence[str] | None = None) -> int:
    """Console script ``skillgraph-play``."""
    argv = list(sys.argv if args is None else args)
    ns = parse_cli(argv, DESCRIPTION, PARAMS, prog="skillgraph-play",
                   configure=lambda parser: parser.add_argument("bag", nargs="?", help="the bag directory to play"))
    return run_node(lambda: Player(bag=ns.bag), argv)


if __name__ == "__main__":
    sys.exit(main())
