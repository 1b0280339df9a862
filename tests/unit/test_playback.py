"""The player's schedule and the recorder's bookkeeping as plain logic (no ROS, no DDS, no bag files):
skillgraph.bags.playback, skillgraph.bags.recording, skillgraph.bags.selection. The nodes that drive
them are tested end to end in test_recorder.py; here each rule is pinned on its own, on a fake clock.
"""

from __future__ import annotations

import ast
import struct
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import pytest

from skillgraph.bags.playback import END_LINGER_NS, Playback, PlaybackConfig, select_connections, stamp_order, step_key
from skillgraph.bags.recording import DEFAULT_EXCLUDE, RecorderConfig, Recording, RecordingTable
from skillgraph.bags.selection import TopicFilter, compile_patterns, is_hidden

REPO = Path(__file__).resolve().parents[2]
POSE = "geometry_msgs/msg/PoseStamped"
PLAYER_PARAMS = {
    "bag": "", "rate": 1.0, "topics": [], "lockstep": False, "lockstep_topic": "/pose_target", "lockstep_type": "",
    "lockstep_timeout_s": 1.0, "step_by": "log_time", "publish_clock": True, "clock_rate_hz": 100.0,
    "queue_depth": 1000, "wait_for_subscribers": False, "start_timeout_s": 10.0, "ack_timeout_s": 5.0,
    "start_delay_s": 0.0,
}
RECORDER_PARAMS = {
    "output": "out", "overwrite": False, "include": [], "exclude": list(DEFAULT_EXCLUDE), "max_bag_size_mb": 0.0,
    "max_duration_s": 0.0, "chunk_size_kb": 768, "flush_period_s": 1.0, "compress": False,
    "discovery_period_s": 0.5, "queue_depth": 1000, "stats_period_s": 1.0,
}


def _conn(topic: str, msgtype: str = "std_msgs/msg/String", msgcount: int = 0) -> Any:
    return SimpleNamespace(topic=topic, msgtype=msgtype, msgcount=msgcount)


def _stamped(sec: int, nsec: int = 0) -> bytes:
    return b"\x00\x01\x00\x00" + struct.pack("<iI", sec, nsec)  # little-endian CDR header, then the stamp


class _Reader:
    def __init__(self, items: list[Any]) -> None:
        self.items = items

    def messages(self, connections: Any = ()) -> Any:
        return iter(self.items)


class _Clock:
    def __init__(self) -> None:
        self.t = 1_000_000_000

    def __call__(self) -> int:
        return self.t


def _playback(items: list[Any], *, clock: _Clock, ready: bool = True, acked: bool = True, synth_clock: bool = False,
              **params: Any) -> tuple[Playback, list[Any], list[int], list[str]]:
    config = PlaybackConfig.from_params({**PLAYER_PARAMS, **params}, "bag")
    conns = list({id(c): c for c, _, _ in items}.values())
    sent: list[Any] = []
    clocks: list[int] = []
    warnings: list[str] = []
    play = Playback(_Reader(items), conns, config, publish=sent.append,
                    publish_clock=clocks.append if synth_clock else None, ready=lambda: ready,
                    acked=lambda: acked, warn=warnings.append, now=clock)
    return play, sent, clocks, warnings


def _run(play: Playback, clock: _Clock, acks: bool = False, limit: int = 10_000) -> None:
    """Tick as the node's timer would (the clock jumps to each due time), acking each step when ``acks``."""
    for _ in range(limit):
        due = play.tick()
        if due is None:
            return
        clock.t = max(clock.t, due)
        if acks and play.state == "playing":
            due = play.on_ack()
    raise AssertionError("the playback never finished")


# --------------------------------------------------------------------------- the schedule


def test_rate_zero_plays_everything_in_order_in_batches() -> None:
    a = _conn("/a", msgcount=450)
    items = [(a, i, bytes([i % 256])) for i in range(450)]
    clock = _Clock()
    play, sent, _, _ = _playback(items, clock=clock, rate=0.0)
    assert play.tick() == 0  # starting -> delay -> playing: a batch went out, come back at once
    assert len(sent) == 200
    _run(play, clock)
    assert sent == items
    assert play.published == {"/a": 450} and play.miscount() is None
    assert "played 450 messages from bag" in play.report() and "  /a: 450" in play.report()


def test_free_running_keeps_the_recorded_timing_scaled_by_rate() -> None:
    a = _conn("/a", msgcount=3)
    items = [(a, 5_000_000_000 + k * 100_000_000, b"x") for k in range(3)]
    clock = _Clock()
    play, sent, _, _ = _playback(items, clock=clock, rate=2.0, start_delay_s=0.5)
    start = clock.t + 500_000_000
    assert play.tick() == start  # the start delay
    clock.t = start
    assert play.tick() == start + 50_000_000 and len(sent) == 1  # 0.1 s of bag time at rate 2
    clock.t += 50_000_000
    assert play.tick() == start + 100_000_000 and len(sent) == 2
    clock.t += 50_000_000
    assert play.tick() == clock.t + END_LINGER_NS and play.state == "draining"
    _run(play, clock)
    assert play.state == "done"


def test_lockstep_publishes_a_step_per_log_time_and_waits_for_the_ack() -> None:
    a, b = _conn("/a", msgcount=3), _conn("/b", msgcount=2)
    items = [(a, 1, b"1"), (b, 1, b"2"), (a, 2, b"3"), (b, 2, b"4"), (a, 3, b"5")]
    clock = _Clock()
    play, sent, clocks, _ = _playback(items, clock=clock, synth_clock=True, lockstep=True, clock_rate_hz=0.0)
    deadline = play.tick()
    assert deadline == clock.t + 1_000_000_000 and sent == items[:2] and clocks == [1]
    assert play.tick() == deadline  # no ack yet: wait for it
    play.on_ack()
    assert sent == items[:4] and clocks == [1, 2]
    clock.t = play.tick()  # the third step times out
    play.tick()
    assert sent == items and play.steps == 3 and play.timeouts == 1
    _run(play, clock)
    assert "lockstep: 3 steps, 2 timed out waiting for /pose_target" in play.report()


def test_an_answered_last_step_needs_no_acknowledgement_wait() -> None:
    a = _conn("/a", msgcount=1)
    clock = _Clock()
    play, _, _, warnings = _playback([(a, 1, b"1")], clock=clock, acked=False, lockstep=True)
    play.tick()
    assert play.on_ack() == clock.t + END_LINGER_NS  # the last step answered: the graph has everything
    assert play.state == "draining" and play.on_ack() is None  # nothing awaits an ack any more
    clock.t += END_LINGER_NS
    assert play.tick() is None and not warnings  # no wait for acknowledgements


def test_unacknowledged_reliable_messages_are_waited_for_then_warned_about() -> None:
    a = _conn("/a", msgcount=1)
    clock = _Clock()
    play, _, _, warnings = _playback([(a, 1, b"1")], clock=clock, acked=False, rate=0.0, ack_timeout_s=1.0)
    end = play.tick()
    clock.t = end
    assert play.tick() is not None  # still within ack_timeout_s
    clock.t += 1_000_000_000
    assert play.tick() is None
    assert warnings == ["end of bag: some reliable subscribers did not acknowledge every message"]


def test_start_up_wait_times_out_and_plays_anyway() -> None:
    a = _conn("/a", msgcount=1)
    clock = _Clock()
    play, sent, _, warnings = _playback([(a, 1, b"1")], clock=clock, ready=False, start_timeout_s=0.5)
    assert play.tick() == clock.t + 10_000_000 and not sent
    clock.t += 500_000_000
    play.tick()
    assert sent and warnings == ["start-up wait timed out after 0.5 s; playing anyway"]


def test_the_clock_is_synthesised_at_clock_rate_hz_of_bag_time() -> None:
    a = _conn("/a", msgcount=6)
    items = [(a, t, b"x") for t in (0, 4_000_000, 10_000_000, 10_000_000, 21_000_000, 25_000_000)]
    clock = _Clock()
    play, _, clocks, _ = _playback(items, clock=clock, synth_clock=True, rate=0.0, clock_rate_hz=100.0)
    _run(play, clock)
    assert clocks == [0, 10_000_000, 21_000_000]


def test_a_miscount_names_the_bag_and_reindex() -> None:
    a = _conn("/a", msgcount=5)
    clock = _Clock()
    play, _, _, _ = _playback([(a, 1, b"1")], clock=clock, rate=0.0)
    _run(play, clock)
    assert "played 1 of the 5 messages the bag's metadata lists" in (play.miscount() or "")


def test_header_stamp_steps_follow_the_stamps_not_the_log_times() -> None:
    pose, note = _conn("/ee_pose", POSE), _conn("/note")
    items = [(pose, 10, _stamped(2)), (note, 11, b"n2"), (pose, 12, _stamped(1)), (note, 13, b"n1")]
    assert [step_key(i, True, -1) for i in items] == [2_000_000_000, -1, 1_000_000_000, -1]
    assert step_key(items[0], False) == 10
    assert stamp_order(items) == [items[2], items[3], items[0], items[1]]  # unstamped ones keep their place
    assert step_key((pose, 0, b"\x00\x00\x00\x00" + struct.pack(">iI", 3, 5)), True) == 3_000_000_005  # big endian


# --------------------------------------------------------------------------- the player's selection and parameters


def test_selection_skips_the_lockstep_topic_and_keeps_the_first_type() -> None:
    conns = [_conn("/a"), _conn("/pose_target"), _conn("/b"), _conn("/a", "std_msgs/msg/Int32"), _conn("/c")]
    warnings: list[str] = []
    config = PlaybackConfig.from_params({**PLAYER_PARAMS, "lockstep": True, "topics": ["/[ab]", "/pose_.*"]}, "bag")
    chosen = select_connections(conns, config, 10, warnings.append)
    assert list(chosen) == ["/a", "/b"] and chosen["/a"] is conns[0]
    assert warnings == ["/a: bag has types std_msgs/msg/String and std_msgs/msg/Int32; playing only the first"]
    none = PlaybackConfig.from_params({**PLAYER_PARAMS, "topics": ["/x"]}, "bag")
    with pytest.raises(ValueError, match=r"nothing to play: the selection \(topics \['/x'\]\) matches none of the "
                                         r"bag's topics \['/a', '/b', '/c', '/pose_target'\]"):
        select_connections(conns, none, 10, warnings.append)
    assert select_connections(conns, none, 0, warnings.append) == {}  # an empty bag: nothing to say


@pytest.mark.parametrize("change, message", [
    ({"rate": -1.0}, "'rate' must be >= 0"),
    ({"ack_timeout_s": -1.0}, "'ack_timeout_s' must be >= 0"),
    ({"queue_depth": 0}, "'queue_depth' must be positive"),
    ({"step_by": "stamp"}, "'step_by' must be log_time or header_stamp"),
    ({"topics": ["("]}, "parameter 'topics': '\\(' is not a valid regex"),
])
def test_player_parameters_out_of_range_name_the_parameter(change: dict[str, Any], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        PlaybackConfig.from_params({**PLAYER_PARAMS, **change}, "bag")


def test_the_bag_argument_wins_over_the_parameter() -> None:
    assert PlaybackConfig.from_params({**PLAYER_PARAMS, "bag": "b"}, "a").bag == Path("a")
    assert PlaybackConfig.from_params({**PLAYER_PARAMS, "bag": "b"}).bag == Path("b")
    with pytest.raises(ValueError, match="no bag to play"):
        PlaybackConfig.from_params(PLAYER_PARAMS)


# --------------------------------------------------------------------------- the recorder's bookkeeping


def test_hidden_topics_are_what_rclpy_calls_hidden() -> None:
    from rclpy.topic_or_service_is_hidden import topic_or_service_is_hidden

    for name in ("/a", "/_a", "/a/_b", "/a_b", "/_", "/a/b_/c", "/__x/y", ""):
        assert is_hidden(name) == topic_or_service_is_hidden(name), name


def test_triage_records_new_topics_once_and_says_why_others_are_left_out() -> None:
    table = RecordingTable(compile_patterns("include", ["/skill/.*", "/rosout"]),
                           compile_patterns("exclude", ["/skill/secret"]))
    assert [table.triage(t) for t in ("/skill/a", "/skill/secret", "/other", "/skill/_hidden", "/rosout")] == [
        "new", "excluded", "excluded", "hidden", "new"]
    assert [table.triage(t) for t in ("/skill/secret", "/skill/_hidden")] == ["ignored", "ignored"]
    table.recordings["/skill/a"] = Recording.from_offers("/skill/a", "t", [(True, True)])
    assert table.triage("/skill/a") == "recording"
    assert TopicFilter([], compile_patterns("exclude", list(DEFAULT_EXCLUDE))).wanted("/ee_pose")


def test_qos_follows_the_weakest_offer_and_weakens_when_a_publisher_joins() -> None:
    rec = Recording.from_offers("/t", "t", [(True, True), (True, False)])
    assert (rec.reliable, rec.transient_local, rec.publishers) == (True, False, 2)
    assert rec.qos_text == "reliable, volatile"
    rec.last_seq = 7
    assert rec.adapt([(True, True), (True, False)]) is False and rec.last_seq is None  # several writers
    rec.last_seq = 7
    assert rec.adapt([(True, True)]) is False and rec.last_seq == 7
    assert rec.adapt([(True, True), (False, True)]) is True
    assert rec.qos_text == "best effort, volatile" and rec.publishers == 2


def test_stats_and_summary_count_per_topic() -> None:
    table = RecordingTable([], [])
    a = table.recordings["/a"] = Recording.from_offers("/a", "A", [(True, False)])
    b = table.recordings["/b"] = Recording.from_offers("/b", "B", [(False, False)])
    a.received, a.seq_gaps, b.received = 10, 2, 5
    stats = table.stats(Path("bag"), ["bag_0.mcap"], {"/a": 8}, 1.23456)
    assert stats == {"bag": "bag", "files": ["bag_0.mcap"], "elapsed_s": 1.235, "topics": {
        "/a": {"type": "A", "received": 10, "durable": 8, "seq_gaps": 2, "publishers": 1},
        "/b": {"type": "B", "received": 5, "durable": 0, "seq_gaps": 0, "publishers": 1}}}
    assert (table.received, table.seq_gaps) == (15, 2)
    assert table.summary(Path("bag"), 1).splitlines() == [
        "recorded 15 messages on 2 topics into bag (1 file(s))", "  /a: 10, 2 lost (sequence gaps)", "  /b: 5"]


@pytest.mark.parametrize("change, message", [
    ({"queue_depth": 0}, "'queue_depth' must be positive"),
    ({"max_duration_s": -1.0}, "'max_duration_s' must be positive"),
    ({"chunk_size_kb": 1 << 30}, "'chunk_size_kb' must be at most"),
    ({"stats_period_s": -1.0}, "'flush_period_s' and 'stats_period_s' must be >= 0"),
    ({"exclude": ["["]}, "parameter 'exclude': '\\[' is not a valid regex"),
])
def test_recorder_parameters_out_of_range_name_the_parameter(change: dict[str, Any], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        RecorderConfig.from_params({**RECORDER_PARAMS, **change})


def test_recorder_config_in_the_writer_units() -> None:
    c = RecorderConfig.from_params({**RECORDER_PARAMS, "max_bag_size_mb": 1.5, "max_duration_s": 2.0})
    assert (c.output, c.max_file_bytes, c.max_file_duration_ns, c.chunk_bytes) == (
        Path("out"), 1_500_000, 2_000_000_000, 768 * 1024)
    assert RecorderConfig.from_params({**RECORDER_PARAMS, "output": ""}).output.parent == Path("recordings")


# --------------------------------------------------------------------------- the nodes stay thin


@pytest.mark.parametrize("node", ["ros_nodes/player.py", "ros_nodes/recorder.py"])
def test_the_node_files_stay_thin(node: str) -> None:
    path = REPO / node
    text = path.read_text()
    assert len(text.splitlines()) <= 200, f"{node}: move mechanics to the core or ros_nodes/runtime"
    for fn in ast.walk(ast.parse(text)):
        if isinstance(fn, ast.FunctionDef | ast.AsyncFunctionDef):
            assert fn.end_lineno is not None
            assert fn.end_lineno - fn.lineno + 1 <= 80, f"{node}: {fn.name} is over 80 lines"
