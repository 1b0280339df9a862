"""Recorder, reindex and player: the bag files on their own, then topic-level tests.

Topic-level tests run the console scripts as separate processes in an isolated ROS
domain (tests/graph/ros_helpers.py) and talk to them from an in-process rclpy context.
Nodes run on wall time here (no /clock), so log times are receive times.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from collections import Counter
from contextlib import suppress
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader
from ruamel.yaml import YAML

from msgs_py import convert as cv
from msgs_py import topics as T
from msgs_py.qos import offered_qos, qos_for
from ros_helpers import RosDomain, ros_domain, script  # noqa: F401 - ros_domain is a fixture
from ros_nodes.recorder import LOG_TIME_KEY, STATS_TOPIC
from skillgraph.bags import mcap_records as rec
from skillgraph.bags.reindex import reindex_bag
from skillgraph.bags.rosbag import BagWriter
from skillgraph.bags.split import SplitBagWriter
from skillgraph.errors import BagError
from skillgraph_cli.reindex import main as reindex_main

pytestmark = [pytest.mark.timeout(60), pytest.mark.slow]  # slow: recorder and player processes on DDS

# Streams at 200 Hz in the tests, with each topic's contract QoS: the gripper camera and the
# robot state are reliable, the static camera best effort (sensor data).
STREAMS = (T.EE_POSE, T.JOINT_STATES, T.GRIPPER_IMAGE, T.STATIC_IMAGE)
LATCHED = T.SKILL_ACTIVE  # reliable, transient local: published once, before the recorder starts
RATE_HZ = 200
START_S = 15.0  # bound on a node's start-up + discovery


# --------------------------------------------------------------------------- helpers


def _pose_msg(i: int) -> Any:
    return cv.pose_to_msg(np.array([0.001 * i, 0.0, 0.5]), np.array([0.0, 0.0, 0.0, 1.0]), i + 1, "panda_link0")


def _stream_msgs() -> dict[str, Any]:
    names = [f"panda_joint{i}" for i in range(1, 8)] + ["panda_finger_joint1", "panda_finger_joint2"]
    rgb = np.random.default_rng(0).integers(0, 255, (64, 64, 3), dtype=np.uint8)
    return {
        T.EE_POSE: _pose_msg(0),
        T.JOINT_STATES: cv.joint_state_to_msg(names, np.zeros(9), np.zeros(9), np.zeros(9), stamp_ns=1),
        T.GRIPPER_IMAGE: cv.image_to_msg(rgb, 1, "gripper_camera"),
        T.STATIC_IMAGE: cv.image_to_msg(rgb[::-1], 1, "static_camera"),
    }


def _publishers(node: Any, topics: tuple[str, ...]) -> dict[str, Any]:
    return {t: node.create_publisher(T.msg_class(t), t, qos_for(t)) for t in topics}


def _publish_paced(ros: Any, pubs: dict[str, Any], msgs: dict[str, Any], n: int, rate_hz: float = RATE_HZ) -> None:
    """n messages on every topic of ``pubs`` at ``rate_hz``, spinning (not sleeping) between."""
    start = time.monotonic()
    for i in range(n):
        for topic, pub in pubs.items():
            pub.publish(msgs[topic])
        ros.spin_for(max(0.0, start + (i + 1) / rate_hz - time.monotonic()))


class StatsProbe:
    """Keeps the latest /recorder/stats message, as the dict stats.json holds."""

    def __init__(self, node: Any) -> None:
        from skillgraph_interfaces.msg import RecorderStats

        self.latest: dict[str, Any] = {}
        self.base: dict[str, int] = {}  # warm-up messages per topic (see _wait_subscribed)
        node.create_subscription(RecorderStats, STATS_TOPIC, self._on, 10)

    def _on(self, msg: Any) -> None:
        from msgs_py.recorder_msgs import msg_to_stats

        self.latest = msg_to_stats(msg)

    def received(self, topic: str) -> int:
        return int(self.latest.get("topics", {}).get(topic, {}).get("received", 0))

    def counted(self, topic: str) -> int:
        """Received after the warm-up."""
        return self.received(topic) - self.base.get(topic, 0)

    def durable(self, topic: str) -> int:
        return int(self.latest.get("topics", {}).get(topic, {}).get("durable", 0))


def _start_recorder(dom: RosDomain, out: Path, *params: str) -> Any:
    args = ["skillgraph-record", "--ros-args", "-p", f"output:={out}", "-p", "stats_period_s:=0.2"]
    for p in params:
        args += ["-p", p]
    return dom.start_node(args, name="recorder")


def _wait_subscribed(ros: Any, pubs: dict[str, Any], rec: Any, stats: StatsProbe | None = None,
                     warm_up: dict[str, Any] | None = None) -> None:
    """Wait until the recorder subscribed to every publisher in ``pubs``.

    The publisher sees the match first; a best-effort reader may take a little longer to
    accept its data, and best effort never repeats what it dropped. So for each
    best-effort publisher in ``warm_up`` (topic -> message) this sends one message at a
    time until the recorder counted one, and notes the count in ``stats.base``.
    """
    from rclpy.qos import ReliabilityPolicy

    def subscribed() -> bool:
        if rec.poll() is not None:
            raise AssertionError(f"the recorder exited with {rec.poll()}:\n{rec.output()}")
        return all(p.get_subscription_count() > 0 for p in pubs.values())

    try:
        ros.spin_until(subscribed, START_S, "the recorder to subscribe")
        for topic, msg in (warm_up or {}).items():
            if topic not in pubs or pubs[topic].qos_profile.reliability != ReliabilityPolicy.BEST_EFFORT:
                continue
            assert stats is not None
            deadline = time.monotonic() + START_S
            before = stats.received(topic)
            while stats.received(topic) == before:
                if time.monotonic() > deadline:
                    raise TimeoutError(f"no best-effort warm-up message on {topic} reached the recorder")
                pubs[topic].publish(msg)
                with suppress(TimeoutError):  # one at a time, so the count is exact
                    ros.spin_until(lambda t=topic, b=before: stats.received(t) > b, 0.5, "warm-up")
            stats.base[topic] = stats.received(topic) - before
    except TimeoutError as exc:
        raise AssertionError(f"{exc}\nrecorder output:\n{rec.output()}") from None


def _anyreader_counts(bag: Path) -> Counter[str]:
    with AnyReader([bag]) as reader:
        return Counter(conn.topic for conn, _, _ in reader.messages())


def _mcap_counts(bag: Path) -> tuple[Counter[str], dict[str, Any]]:
    """Counts per topic over every .mcap with the mcap library (decoding each message)."""
    counts: Counter[str] = Counter()
    schemas: dict[str, Any] = {}
    for f in sorted(bag.glob("*.mcap")):
        with f.open("rb") as fh:
            reader = make_reader(fh, decoder_factories=[DecoderFactory()])
            summary = reader.get_summary()
            assert summary is not None and summary.chunk_indexes, f"{f} has no summary/chunk index"
            for schema in summary.schemas.values():
                schemas[schema.name] = schema
            for _, channel, _, decoded in reader.iter_decoded_messages():
                counts[channel.topic] += 1
                if channel.topic in (T.GRIPPER_IMAGE, T.STATIC_IMAGE):
                    assert (decoded.height, decoded.width, decoded.encoding) == (64, 64, "rgb8")
    return counts, schemas


def _metadata(bag: Path) -> dict[str, Any]:
    return YAML(typ="safe").load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]


def _qos_of(meta: dict[str, Any], topic: str) -> list[dict[str, Any]]:
    for entry in meta["topics_with_message_count"]:
        if entry["topic_metadata"]["name"] == topic:
            return entry["topic_metadata"]["offered_qos_profiles"]
    raise KeyError(topic)


def _info(bag: Path) -> str:
    """``skillgraph-bag info BAG``'s output (exit 0 asserted)."""
    res = subprocess.run([script("skillgraph-bag"), "info", str(bag)], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    return res.stdout


def _killed_copy(live: Path, bag: Path) -> None:
    """``bag``: the files of the bag being written at ``live`` as they are now (what a kill leaves)."""
    bag.mkdir()
    for f in live.glob("*.mcap"):
        (bag / f.name).write_bytes(f.read_bytes())


def _write_bag_file(path: Path, n: int, *, chunk_bytes: int = 768 * 1024, **kw: Any) -> SplitBagWriter:
    w = SplitBagWriter(path, chunk_bytes=chunk_bytes, **kw).open()
    w.add_topic(T.EE_POSE, T.TOPIC_TYPES[T.EE_POSE], offered_qos(T.EE_POSE))
    w.add_topic(T.SKILL_ACTIVE, T.TOPIC_TYPES[T.SKILL_ACTIVE], offered_qos(T.SKILL_ACTIVE))
    for i in range(n):
        w.write(T.EE_POSE, 1_000_000 * (i + 1), cv.to_cdr(_pose_msg(i)))
        if i % 10 == 0:
            w.write(T.SKILL_ACTIVE, 1_000_000 * (i + 1), cv.to_cdr(cv.string_to_msg(f"s{i}")))
    return w


# --------------------------------------------------------------------------- bag files, no ROS graph


def test_record_layouts_match_the_mcap_library() -> None:
    # The hand-packed layouts must give the bytes the mcap library writes for the same record.
    from mcap.data_stream import RecordBuilder
    from mcap.opcode import Opcode as McapOpcode
    from mcap.records import Footer, Message, MessageIndex

    assert {op.name: int(op) for op in rec.Opcode} == {op.name: int(McapOpcode[op.name]) for op in rec.Opcode}

    def mcap_bytes(record: Any) -> bytes:
        builder = RecordBuilder()
        record.write(builder)
        return bytes(builder.end())

    data = b"\x00\x01\x00\x00payload"
    packed = rec.MESSAGE_HEAD.pack(rec.Opcode.MESSAGE, rec.record_length(rec.MESSAGE_HEAD, len(data)), 3, 0, 7, 7)
    assert packed + data == mcap_bytes(Message(channel_id=3, sequence=0, log_time=7, publish_time=7, data=data))
    pairs = rec.UINT64.pack(7) + rec.UINT64.pack(0)
    packed = rec.MESSAGE_INDEX_HEAD.pack(rec.Opcode.MESSAGE_INDEX,
                                         rec.record_length(rec.MESSAGE_INDEX_HEAD, len(pairs)), 3, len(pairs))
    assert packed + pairs == mcap_bytes(MessageIndex(channel_id=3, records=[(7, 0)]))
    head = rec.FOOTER_HEAD.pack(rec.Opcode.FOOTER, rec.record_length(rec.FOOTER_HEAD, rec.UINT32.size), 100, 200)
    assert head + rec.UINT32.pack(99) == mcap_bytes(Footer(summary_start=100, summary_offset_start=200, summary_crc=99))


def test_split_writer_splits_by_size_and_duration_and_reads_as_one_bag(tmp_path: Path) -> None:
    by_size = tmp_path / "by_size"
    w = _write_bag_file(by_size, 600, chunk_bytes=4096, max_file_bytes=20_000)
    w.close()
    files = sorted(p.name for p in by_size.glob("*.mcap"))
    assert len(files) >= 3
    assert _metadata(by_size)["relative_file_paths"] == [f"by_size_{i}.mcap" for i in range(len(files))]
    assert _anyreader_counts(by_size) == {T.EE_POSE: 600, T.SKILL_ACTIVE: 60}
    assert _mcap_counts(by_size)[0] == {T.EE_POSE: 600, T.SKILL_ACTIVE: 60}
    assert all((by_size / f).stat().st_size < 20_000 + 5_000 for f in files)  # a file stops near its limit

    by_time = tmp_path / "by_time"
    w = _write_bag_file(by_time, 100, max_file_duration_ns=25_000_000)  # messages every 1 ms
    w.close()
    meta = _metadata(by_time)
    assert [f["message_count"] for f in meta["files"]][:3] == [28, 27, 28]  # 25 poses + latched every 10th
    assert all(f["duration"]["nanoseconds"] < 25_000_000 for f in meta["files"])
    with AnyReader([by_time]) as reader:
        stamps = [t for _, t, _ in reader.messages()]
    assert stamps == sorted(stamps) and len(stamps) == 110


def test_reindex_recovers_every_complete_chunk_of_a_truncated_file(tmp_path: Path) -> None:
    w = _write_bag_file(tmp_path / "live", 300, chunk_bytes=2000)
    durable = w.durable_counts  # what sits in finished chunks at the moment of the "kill"
    assert durable[T.EE_POSE] < 300  # the chunk in progress is not in the file yet
    snapshot = (tmp_path / "live" / "live_0.mcap").read_bytes()
    w.close()
    for cut in (len(snapshot), len(snapshot) - 7, len(snapshot) // 2):
        bag = tmp_path / f"cut{cut}"
        bag.mkdir()
        (bag / "cut_0.mcap").write_bytes(snapshot[:cut])
        with pytest.raises(Exception):  # noqa: B017 - no metadata.yaml, no footer: unreadable as is
            AnyReader([bag]).open()
        report = reindex_bag(bag)
        assert report.files[0].status == "recovered"
        recovered = _anyreader_counts(bag)
        assert recovered == report.topics
        if cut == len(snapshot):
            assert recovered == durable  # exactly the finished chunks
        else:
            assert 0 < recovered[T.EE_POSE] <= durable[T.EE_POSE]
        assert (bag / "cut_0.mcap.broken").read_bytes() == snapshot[:cut]  # the original is kept
        again = reindex_bag(bag)  # idempotent: the recovered file is complete now
        assert again.files[0].status == "complete" and again.topics == report.topics
    # reindex also rebuilds the metadata of a complete bag whose metadata.yaml was lost
    (tmp_path / "live" / "metadata.yaml").unlink()
    assert reindex_bag(tmp_path / "live").files[0].status == "complete"
    assert _anyreader_counts(tmp_path / "live") == {T.EE_POSE: 300, T.SKILL_ACTIVE: 30}


def test_reindex_keeps_the_compression_and_the_recorders_custom_data(tmp_path: Path) -> None:
    # A recovered zstd bag was written uncompressed (314 KB -> 2.4 MB) and lost custom_data.
    from mcap.reader import make_reader

    live = tmp_path / "live"
    w = SplitBagWriter(live, chunk_bytes=4000, compress=True).open()
    w.set_metadata("recorded_by", "skillgraph test")
    w.add_topic(T.EE_POSE, T.TOPIC_TYPES[T.EE_POSE], offered_qos(T.EE_POSE))
    for i in range(400):
        w.write(T.EE_POSE, 1_000_000 * (i + 1), cv.to_cdr(_pose_msg(i)))
        if i == 100:
            w.set_metadata("task", "ABCD")  # set while recording, as the sequencer's task is
    snapshot = (live / "live_0.mcap").read_bytes()  # the "kill": no footer, no metadata.yaml
    durable = w.durable_counts[T.EE_POSE]
    w.close()
    bag = tmp_path / "killed"
    bag.mkdir()
    (bag / "killed_0.mcap").write_bytes(snapshot)
    report = reindex_bag(bag)
    assert report.files[0].status == "recovered" and report.topics == {T.EE_POSE: durable}
    custom = _metadata(bag)["custom_data"]
    assert custom == {"recorded_by": "skillgraph test", "task": "ABCD"}, custom
    with (bag / "killed_0.mcap").open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        names = [m.name for m in reader.iter_metadata()]
    assert {c.compression for c in summary.chunk_indexes} == {"zstd"}
    assert "rosbag2" in names  # what Jazzy's storage plugin reads ROS_DISTRO from
    assert (bag / "killed_0.mcap").stat().st_size < 1.5 * len(snapshot)
    # A complete bag whose metadata.yaml was lost gets its custom data back from the file too.
    (live / "metadata.yaml").unlink()
    reindex_bag(live)
    assert _metadata(live)["custom_data"] == {"recorded_by": "skillgraph test", "task": "ABCD"}


def test_reindex_keeps_which_clock_the_log_times_are_on(tmp_path: Path) -> None:
    # The recorder says so at the start (it used to at close only: a killed recorder's bag lacked it).
    live = tmp_path / "live"
    w = SplitBagWriter(live, chunk_bytes=2000).open()
    w.set_metadata(LOG_TIME_KEY, "sim")
    w.add_topic(T.EE_POSE, T.TOPIC_TYPES[T.EE_POSE], offered_qos(T.EE_POSE))
    for i in range(100):
        w.write(T.EE_POSE, 1_000_000 * (i + 1), cv.to_cdr(_pose_msg(i)))
    bag = tmp_path / "killed"
    _killed_copy(live, bag)
    w.close()
    reindex_bag(bag)
    assert _metadata(bag)["custom_data"] == {LOG_TIME_KEY: "sim"}
    assert "(simulated time)" in _info(bag)


def test_reindex_names_a_corrupt_or_foreign_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = tmp_path / "bag"
    _write_bag_file(bag, 20).close()
    junk = bag / "bag_1.mcap"
    junk.write_bytes(b"this is not an mcap file at all")
    before = sorted(p.name for p in bag.iterdir())
    with pytest.raises(BagError, match=r"bag_1\.mcap: not an MCAP file"):
        reindex_bag(bag)
    assert sorted(p.name for p in bag.iterdir()) == before  # refused before changing anything
    assert reindex_main([str(bag)]) == 1
    assert "bag_1.mcap: not an MCAP file" in capsys.readouterr().err

    text = tmp_path / "notes.txt"
    text.write_text("hello")
    with pytest.raises(BagError, match="notes.txt"):
        reindex_bag(text)
    with pytest.raises(BagError, match="no such bag"):
        reindex_bag(tmp_path / "missing")
    with pytest.raises(BagError, match=r"no \.mcap file"):
        reindex_bag(tmp_path)


# --------------------------------------------------------------------------- recorder on a live graph


def test_records_every_contract_stream_with_counts_qos_and_schemas(ros_domain: RosDomain, tmp_path: Path) -> None:
    out = tmp_path / "bag"
    n = RATE_HZ  # 1 s at 200 Hz on each of four streams
    with ros_domain.context() as ros:
        node = ros.node("publisher")
        stats = StatsProbe(node)
        pubs = _publishers(node, STREAMS + (LATCHED,))
        pubs[LATCHED].publish(cv.string_to_msg("A"))  # before the recorder exists: latched delivery
        rec = _start_recorder(ros_domain, out)
        msgs = _stream_msgs()
        _wait_subscribed(ros, pubs, rec, stats, msgs)
        _publish_paced(ros, {t: pubs[t] for t in STREAMS}, msgs, n)
        ros.spin_until(lambda: all(stats.counted(t) == n for t in STREAMS) and stats.received(LATCHED) == 1,
                       10, "the recorder to count every message")
        assert all(stats.latest["topics"][t]["seq_gaps"] == 0 for t in STREAMS)
    assert rec.stop() == 0, rec.output()

    expected = {**{t: n + stats.base.get(t, 0) for t in STREAMS}, LATCHED: 1}
    assert _anyreader_counts(out) == expected  # 0 drops at 200 msg/s per topic
    mcap_counts, schemas = _mcap_counts(out)
    assert mcap_counts == expected
    for topic in expected:
        schema = schemas[T.TOPIC_TYPES[topic]]
        assert schema.encoding == "ros2msg" and schema.data
    meta = _metadata(out)
    assert meta["storage_identifier"] == "mcap" and meta["version"] == 9
    assert {e["topic_metadata"]["name"]: e["message_count"] for e in meta["topics_with_message_count"]} == expected
    assert all(e["topic_metadata"]["type_description_hash"].startswith("RIHS01_")
               for e in meta["topics_with_message_count"])
    for topic in expected:  # the publishers' offers, as the contract sets them
        offered = _qos_of(meta, topic)[0]
        contract = qos_for(topic)
        assert (offered["reliability"], offered["durability"]) == \
            (contract.reliability.name.lower(), contract.durability.name.lower()), topic
    kinds = {(_qos_of(meta, t)[0]["reliability"], _qos_of(meta, t)[0]["durability"]) for t in expected}
    assert ("best_effort", "volatile") in kinds and ("reliable", "transient_local") in kinds
    with AnyReader([out]) as reader:
        conn = next(c for c in reader.connections if c.topic == LATCHED)
        assert conn.ext.offered_qos_profiles[0].durability.name == "TRANSIENT_LOCAL"
        raw = next(r for c, _, r in reader.messages(connections=[conn]))
        assert reader.deserialize(raw, conn.msgtype).data == "A"
    saved = json.loads((out / "stats.json").read_text())
    assert saved["closed"] and {t: v["received"] for t, v in saved["topics"].items()} == expected
    assert f"recorded {sum(expected.values())} messages on 5 topics" in rec.output()


def test_log_times_are_sim_time_under_use_sim_time(ros_domain: RosDomain, tmp_path: Path) -> None:
    out = tmp_path / "bag"
    sim_ns = 42_000_000_000
    with ros_domain.context() as ros:
        node = ros.node("sim")
        stats = StatsProbe(node)
        pubs = _publishers(node, (T.CLOCK, T.EE_POSE))
        rec = _start_recorder(ros_domain, out, "use_sim_time:=true")
        # the recorder's time source and its recording subscription both listen to /clock
        ros.spin_until(lambda: pubs[T.CLOCK].get_subscription_count() >= 2, START_S, "the time source")
        _wait_subscribed(ros, pubs, rec, stats, {T.CLOCK: cv.clock_to_msg(sim_ns)})
        for _ in range(5):
            pubs[T.CLOCK].publish(cv.clock_to_msg(sim_ns))
        ros.spin_until(lambda: stats.counted(T.CLOCK) == 5, 10, "the recorder to see /clock")
        for i in range(10):
            pubs[T.EE_POSE].publish(_pose_msg(i))
        ros.spin_until(lambda: stats.received(T.EE_POSE) == 10, 10, "stats")
        _killed_copy(out, tmp_path / "killed")  # what a kill would leave now
    assert rec.stop() == 0, rec.output()
    assert subprocess.run([script("skillgraph-reindex"), str(tmp_path / "killed")], capture_output=True,
                          timeout=30).returncode == 0
    assert _metadata(tmp_path / "killed")["custom_data"][LOG_TIME_KEY] == "sim"
    assert "(simulated time)" in _info(tmp_path / "killed") and "(simulated time)" in _info(out)
    with AnyReader([out]) as reader:
        stamps = [t for c, t, _ in reader.messages() if c.topic == T.EE_POSE]
    assert stamps == [sim_ns] * 10  # the sim is paused at 42 s: every receive time is 42 s


def test_include_and_exclude_filter_topics(ros_domain: RosDomain, tmp_path: Path) -> None:
    out = tmp_path / "bag"
    topics = (T.EE_POSE, T.JOINT_STATES, T.SKILL_ACTIVE, T.SKILL_STATUS)
    with ros_domain.context() as ros:
        node = ros.node("publisher")
        stats = StatsProbe(node)
        pubs = _publishers(node, topics)
        rec = _start_recorder(ros_domain, out, "include:=['/ee_pose', '/skill/.*']", "exclude:=['/skill/status']")
        wanted = {t: pubs[t] for t in (T.EE_POSE, T.SKILL_ACTIVE)}
        _wait_subscribed(ros, wanted, rec)
        # The recorder says when it decides against a topic: wait for that, not for time to pass.
        ros.spin_until(lambda: all(f"not recording {t} (include/exclude)" in rec.output()
                                   for t in (T.JOINT_STATES, T.SKILL_STATUS)), START_S, "the filter decisions")
        assert pubs[T.JOINT_STATES].get_subscription_count() == 0
        assert pubs[T.SKILL_STATUS].get_subscription_count() == 0
        for i in range(5):
            pubs[T.EE_POSE].publish(_pose_msg(i))
            pubs[T.JOINT_STATES].publish(_stream_msgs()[T.JOINT_STATES])
            pubs[T.SKILL_ACTIVE].publish(cv.string_to_msg(f"s{i}"))
        ros.spin_until(lambda: stats.received(T.EE_POSE) == 5 and stats.received(T.SKILL_ACTIVE) == 5, 10, "stats")
    assert rec.stop() == 0, rec.output()
    assert _anyreader_counts(out) == {T.EE_POSE: 5, T.SKILL_ACTIVE: 5}


def _set_recorder_param(ros: Any, node: Any, name: str, value: list[str]) -> Any:
    """``ros2 param set /recorder NAME VALUE`` from a plain client: the SetParametersResult."""
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter

    client = node.create_client(SetParameters, "/recorder/set_parameters")
    ros.spin_until(client.service_is_ready, START_S, "the recorder's parameter service")
    future = client.call_async(SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()]))
    ros.spin_until(future.done, 10, "the parameter answer")
    (result,) = future.result().results
    return result


def test_include_and_exclude_change_live_and_the_bag_keeps_what_was_recorded(ros_domain: RosDomain,
                                                                               tmp_path: Path) -> None:
    out = tmp_path / "bag"
    msgs = _stream_msgs()
    with ros_domain.context() as ros:
        node = ros.node("publisher")
        stats = StatsProbe(node)
        pubs = _publishers(node, (T.EE_POSE, T.JOINT_STATES))

        def burst(n: int, want: dict[str, int]) -> None:
            for _ in range(n):
                for topic, pub in pubs.items():
                    pub.publish(msgs[topic])
            ros.spin_until(lambda: all(stats.received(t) == c for t, c in want.items()), 10, f"the counts {want}")

        rec = _start_recorder(ros_domain, out, "include:=['/ee_pose']")
        _wait_subscribed(ros, {T.EE_POSE: pubs[T.EE_POSE]}, rec)
        ros.spin_until(lambda: f"not recording {T.JOINT_STATES} (include/exclude)" in rec.output(), START_S,
                       "the filter decision")
        burst(3, {T.EE_POSE: 3})
        bad = _set_recorder_param(ros, node, "include", ["/ee_pose", "/joint_(states"])
        assert not bad.successful and "'/joint_(states' is not one" in bad.reason, bad.reason
        ok = _set_recorder_param(ros, node, "include", ["/ee_pose", "/joint_states"])
        assert ok.successful, ok.reason
        _wait_subscribed(ros, pubs, rec)  # subscribed while recording, no restart
        burst(4, {T.EE_POSE: 7, T.JOINT_STATES: 4})
        ok = _set_recorder_param(ros, node, "exclude", ["/ee_pose"])
        assert ok.successful, ok.reason
        ros.spin_until(lambda: pubs[T.EE_POSE].get_subscription_count() == 0, START_S, "/ee_pose unsubscribed")
        burst(5, {T.EE_POSE: 7, T.JOINT_STATES: 9})  # the stopped topic's count stays in the statistics
        bad = _set_recorder_param(ros, node, "exclude", ["[a-"])
        assert not bad.successful and "exclude" in bad.reason
        assert f"not recording {T.EE_POSE} any more" in rec.output()
    assert rec.stop() == 0, rec.output()
    expected = {T.EE_POSE: 7, T.JOINT_STATES: 9}
    assert _anyreader_counts(out) == expected
    assert {e["topic_metadata"]["name"]: e["message_count"] for e in _metadata(out)["topics_with_message_count"]} \
        == expected  # metadata.yaml lists the topic recorded before the change too
    saved = json.loads((out / "stats.json").read_text())["topics"]
    assert {t: v["received"] for t, v in saved.items()} == expected


def test_qos_follows_the_publishers_of_a_topic_outside_the_contract(ros_domain: RosDomain, tmp_path: Path) -> None:
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String

    out, topic = tmp_path / "bag", "/extra/state"
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    best_effort = QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT, durability=DurabilityPolicy.VOLATILE)
    with ros_domain.context() as ros:
        node = ros.node("publisher")
        stats = StatsProbe(node)
        first = node.create_publisher(String, topic, latched)
        first.publish(String(data="first"))  # before the recorder: only a transient-local subscription gets it
        rec = _start_recorder(ros_domain, out)
        _wait_subscribed(ros, {topic: first}, rec)
        ros.spin_until(lambda: stats.received(topic) == 1, 10, "the latched message")
        # A best-effort publisher joins: the recorder must re-subscribe with what it offers.
        second = node.create_publisher(String, topic, best_effort)
        _wait_subscribed(ros, {topic: second}, rec, stats, {topic: String(data="warm-up")})
        ros.spin_until(lambda: first.get_subscription_count() > 0, 5, "the first publisher to stay matched")
        second.publish(String(data="second"))
        first.publish(String(data="third"))
        ros.spin_until(lambda: stats.counted(topic) == 3, 10, "all three messages")
    assert rec.stop() == 0, rec.output()
    assert "re-subscribed best effort, volatile" in rec.output()
    with AnyReader([out]) as reader:
        conn = next(c for c in reader.connections if c.topic == topic)
        assert conn.ext.offered_qos_profiles[0].durability.name == "TRANSIENT_LOCAL"  # the first offer
        got = [reader.deserialize(r, c.msgtype).data for c, _, r in reader.messages()]
    assert sorted(x for x in got if x != "warm-up") == ["first", "second", "third"]


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_stopped_recorder_leaves_a_complete_bag_while_messages_flow(
    ros_domain: RosDomain, tmp_path: Path, sig: int
) -> None:
    out = tmp_path / "bag"
    with ros_domain.context() as ros:
        node = ros.node("publisher")
        stats = StatsProbe(node)
        pubs = _publishers(node, STREAMS)
        rec = _start_recorder(ros_domain, out)
        msgs = _stream_msgs()
        _wait_subscribed(ros, pubs, rec, stats, msgs)
        _publish_paced(ros, pubs, msgs, 40)
        ros.spin_until(lambda: all(stats.counted(t) == 40 for t in STREAMS), 10, "stats")
        rec.send_signal(sig)  # and keep publishing while it shuts down
        start = time.monotonic()
        while rec.poll() is None and time.monotonic() - start < 10:
            _publish_paced(ros, pubs, msgs, 1)
    assert rec.stop() == 0, rec.output()
    counts = _anyreader_counts(out)
    assert all(counts[t] >= 40 for t in STREAMS)
    assert {e["topic_metadata"]["name"]: e["message_count"] for e in _metadata(out)["topics_with_message_count"]} \
        == dict(counts)
    assert _mcap_counts(out)[0] == counts
    assert f"{signal.Signals(sig).name}: shutting down" in rec.output()


def test_stop_takes_the_queued_backlog_first(ros_domain: RosDomain, tmp_path: Path) -> None:
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String

    out, topic, n = tmp_path / "bag", "/extra/burst", 3000
    with ros_domain.context() as ros:
        node = ros.node("publisher")
        pub = node.create_publisher(String, topic, QoSProfile(depth=n, reliability=ReliabilityPolicy.RELIABLE))
        rec = _start_recorder(ros_domain, out, f"queue_depth:={n}")  # room for the whole burst
        _wait_subscribed(ros, {topic: pub}, rec)
        payload = "x" * 1000
        for i in range(n):  # as fast as we can: the recorder falls behind
            pub.publish(String(data=f"{i:05d}{payload}"))
        rec.send_signal(signal.SIGINT)  # while it still has a backlog
        start = time.monotonic()
        while rec.poll() is None and time.monotonic() - start < 10:
            ros.spin_once(0.01)  # keep this participant alive: reliable resends come from here
    assert rec.stop() == 0, rec.output()
    with AnyReader([out]) as reader:
        got = [reader.deserialize(r, c.msgtype).data[:5] for c, _, r in reader.messages()]
    assert got == [f"{i:05d}" for i in range(n)]


def test_sigkilled_recorder_is_recovered_by_reindex(ros_domain: RosDomain, tmp_path: Path) -> None:
    out = tmp_path / "bag"
    n = 100
    with ros_domain.context() as ros:
        node = ros.node("publisher")
        stats = StatsProbe(node)
        pubs = _publishers(node, STREAMS)
        # Small chunks and no periodic flush: several chunks reach the file, the last one
        # is still in memory when the process dies.
        rec = _start_recorder(ros_domain, out, "chunk_size_kb:=64", "flush_period_s:=0.0")
        _wait_subscribed(ros, pubs, rec, stats, _stream_msgs())
        _publish_paced(ros, pubs, _stream_msgs(), n, rate_hz=400)
        # A few small messages last, so the chunk in progress is never empty at the kill.
        _publish_paced(ros, {T.EE_POSE: pubs[T.EE_POSE]}, _stream_msgs(), 5, rate_hz=400)
        sent = {t: n + (5 if t == T.EE_POSE else 0) + stats.base.get(t, 0) for t in STREAMS}
        try:
            ros.spin_until(lambda: all(stats.received(t) == sent[t] for t in STREAMS), 10, "stats")
        except TimeoutError:  # say which topic lost what (and whether DDS saw a gap)
            raise AssertionError(f"sent {sent}; the recorder's stats: {json.dumps(stats.latest)}") from None
        durable = {t: stats.durable(t) for t in STREAMS}
    rec.kill()
    assert not (out / "metadata.yaml").exists()
    assert 0 < sum(durable.values()) < sum(sent.values())

    assert subprocess.run([script("skillgraph-reindex"), str(out)], capture_output=True, timeout=30).returncode == 0
    recovered = _anyreader_counts(out)
    # Every message of a finished chunk comes back; what is lost sat in the chunk in progress
    # (at most one chunk of 64 KiB: here the last few messages).
    assert all(durable[t] <= recovered[t] <= sent[t] for t in STREAMS), (durable, recovered)
    sizes = {t: len(cv.to_cdr(m)) for t, m in _stream_msgs().items()}
    lost_bytes = sum((sent[t] - recovered[t]) * sizes[t] for t in STREAMS)
    assert lost_bytes <= 64 * 1024 + 2 * sizes[T.GRIPPER_IMAGE], (sent, recovered)
    assert (out / "bag_0.mcap.broken").exists()
    # The recorder wrote which clock its log times are on at the start: the recovered bag says it too.
    assert _metadata(out)["custom_data"][LOG_TIME_KEY] == "wall"
    assert "(wall time, as received)" in _info(out)


def test_recorder_splits_files_by_size(ros_domain: RosDomain, tmp_path: Path) -> None:
    out = tmp_path / "bag"
    n = 100  # 100 images of 12.3 kB: ~1.2 MB in files of 0.3 MB
    with ros_domain.context() as ros:
        node = ros.node("publisher")
        stats = StatsProbe(node)
        pubs = _publishers(node, (T.GRIPPER_IMAGE,))
        rec = _start_recorder(ros_domain, out, "max_bag_size_mb:=0.3", "chunk_size_kb:=64")
        _wait_subscribed(ros, pubs, rec, stats, _stream_msgs())
        _publish_paced(ros, pubs, _stream_msgs(), n, rate_hz=400)
        ros.spin_until(lambda: stats.counted(T.GRIPPER_IMAGE) == n, 10, "stats")
        n += stats.base.get(T.GRIPPER_IMAGE, 0)
    assert rec.stop() == 0, rec.output()
    files = _metadata(out)["relative_file_paths"]
    assert len(files) >= 4 and files == [f"bag_{i}.mcap" for i in range(len(files))]
    assert sorted(p.name for p in out.glob("*.mcap")) == sorted(files)
    assert _anyreader_counts(out) == {T.GRIPPER_IMAGE: n}
    assert _mcap_counts(out)[0] == {T.GRIPPER_IMAGE: n}


def test_bad_parameters_and_existing_output_fail_clearly(ros_domain: RosDomain, tmp_path: Path) -> None:
    rec = ros_domain.start_node(["skillgraph-record", "--ros-args", "-p", f"output:={tmp_path / 'b'}",
                                 "-p", "include:=['(']"], name="bad-regex")
    assert rec.wait(30) == 2 and "parameter 'include'" in rec.output()
    rec = ros_domain.start_node(["skillgraph-record", "--ros-args", "-p", f"output:={tmp_path}",
                                 "-p", "chunk_size_kb:=big"], name="bad-type")
    assert rec.wait(30) == 2 and "parameter 'chunk_size_kb' must be a int" in rec.output()
    rec = ros_domain.start_node(["skillgraph-record", "--ros-args", "-p", f"output:={tmp_path / 'b'}",
                                 "-p", "chunk_size_kb:=1000000"], name="huge-chunks")  # more than the readers take
    assert rec.wait(30) == 2 and "parameter 'chunk_size_kb' must be at most 16384" in rec.output()
    assert not (tmp_path / "b").exists()
    rec = ros_domain.start_node(["skillgraph-record", "--ros-args", "-p", f"output:={tmp_path}"], name="exists")
    assert rec.wait(30) == 1 and "exists" in rec.output()


# --------------------------------------------------------------------------- player


def _replay_bag(path: Path, n: int, *, camera: bool = False) -> dict[str, list[bytes]]:
    """A bag written with the project's BagWriter: n steps of pose + target (reliable), one latched
    message first, and with ``camera`` a best-effort 8x8 static camera image every step."""
    topics = [T.SKILL_ACTIVE, T.EE_POSE, T.POSE_TARGET] + ([T.STATIC_IMAGE] if camera else [])
    sent: dict[str, list[bytes]] = {t: [] for t in topics}
    records = [(T.SKILL_ACTIVE, 1_000_000, cv.string_to_msg("B"))]
    for i in range(n):
        stamp = 1_000_000 * (i + 2)
        records += [(T.EE_POSE, stamp, _pose_msg(i)), (T.POSE_TARGET, stamp, _pose_msg(1000 + i))]
        if camera:
            records.append((T.STATIC_IMAGE, stamp, cv.image_to_msg(np.full((8, 8, 3), i % 256, np.uint8), stamp, "c")))
    with BagWriter(path) as bag:
        for topic in topics:
            bag.add_topic(topic, T.TOPIC_TYPES[topic], offered_qos(topic))
        for topic, stamp, msg in records:
            raw = cv.to_cdr(msg)
            bag.write(topic, stamp, raw)
            sent[topic].append(raw)
    return sent


def _raw_sink(node: Any, topics: list[str]) -> dict[str, list[tuple[float, bytes]]]:
    from rclpy.qos import QoSProfile

    got: dict[str, list[tuple[float, bytes]]] = {t: [] for t in topics}
    for topic in topics:
        qos = qos_for(topic)
        qos = QoSProfile(history=qos.history, depth=1000, reliability=qos.reliability, durability=qos.durability)
        node.create_subscription(T.msg_class(T.TOPIC_TYPES[topic]), topic,
                                 lambda raw, t=topic: got[t].append((time.monotonic(), raw)), qos, raw=True)
    return got


def test_player_replays_every_message_in_order_as_fast_as_possible(ros_domain: RosDomain, tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    sent = _replay_bag(bag, 100, camera=True)
    with ros_domain.context() as ros:
        node = ros.node("listener")
        got = _raw_sink(node, [*sent, T.CLOCK])
        # start_delay_s: the best-effort camera topic's reader may accept data a little after
        # the player already sees the match (see the player's docs); under load that lag grows.
        player = ros_domain.start_node(["skillgraph-play", str(bag), "--ros-args", "-p", "rate:=0.0",
                                        "-p", "wait_for_subscribers:=true", "-p", "start_delay_s:=0.5"],
                                       name="player")
        ros.spin_until(lambda: player.poll() is not None, START_S, "the player to finish")
        ros.spin_for(0.2)  # what is still in flight
    assert player.wait(10) == 0, player.output()
    for topic, raws in sent.items():
        # The same messages in the same order (compared decoded: DDS pads the CDR to 4 bytes).
        cls = T.msg_class(T.TOPIC_TYPES[topic])
        received = [cv.from_cdr(r, cls) for _, r in got[topic]]
        expected = [cv.from_cdr(r, cls) for r in raws]
        if qos_for(topic).reliability.name == "RELIABLE":
            assert received == expected, topic
        else:
            # Best effort guarantees order, not delivery: the first samples can go before
            # this reader accepted the player (the player only sees its own side match).
            assert received and received == expected[len(expected) - len(received):], topic
    clock = [cv.msg_to_clock(cv.from_cdr(raw, T.TOPIC_TYPES[T.CLOCK])) for _, raw in got[T.CLOCK]]
    assert clock and clock == sorted(clock) and clock[-1] <= 1_000_000 * 101  # synthesised from log times
    assert "played 301 messages" in player.output()


def test_player_keeps_the_recorded_timing_scaled_by_rate(ros_domain: RosDomain, tmp_path: Path) -> None:
    if qos_for(T.EE_POSE).reliability.name != "RELIABLE":
        pytest.skip("the timing check needs every message: /ee_pose is not reliable in the contract")
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    bag, rate = tmp_path / "bag", 2.0
    period_ns, n = 20_000_000, 26  # 0.5 s of bag time, played in 0.25 s
    with BagWriter(bag) as w:
        w.add_topic(T.EE_POSE, T.TOPIC_TYPES[T.EE_POSE], offered_qos(T.EE_POSE))
        for i in range(n):
            w.write(T.EE_POSE, 5 * 10**9 + i * period_ns, cv.to_cdr(_pose_msg(i)))
    with ros_domain.context() as ros:
        node = ros.node("listener")
        got = _raw_sink(node, [T.CLOCK])
        # When the player published each pose (the DDS source stamp), not when this process got
        # to it: under load a late first arrival made the received span look short (0.16 s).
        published: list[int] = []
        node.create_subscription(T.msg_class(T.TOPIC_TYPES[T.EE_POSE]), T.EE_POSE,
                                 lambda raw, info: published.append(info["source_timestamp"]),
                                 QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE), raw=True)
        player = ros_domain.start_node(["skillgraph-play", str(bag), "--ros-args", "-p", f"rate:={rate}",
                                        "-p", "wait_for_subscribers:=true", "-p", "clock_rate_hz:=0.0"], name="player")
        ros.spin_until(lambda: player.poll() is not None and len(published) == n, START_S, "the player")
    assert player.wait(10) == 0, player.output()
    sent_at = np.array(published) / 1e9
    expected = (n - 1) * period_ns / 1e9 / rate
    assert 0.95 * expected <= sent_at[-1] - sent_at[0] <= expected + 0.5, (sent_at[-1] - sent_at[0], expected)
    assert np.median(np.diff(sent_at)) == pytest.approx(period_ns / 1e9 / rate, abs=0.005)
    # /clock is synthesised from the bag's log times: one per new time with clock_rate_hz:=0
    # (best effort: the first ones may go before this reader accepted the player)
    clock = [cv.msg_to_clock(cv.from_cdr(raw, T.TOPIC_TYPES[T.CLOCK])) for _, raw in got[T.CLOCK]]
    times = [5 * 10**9 + i * period_ns for i in range(n)]
    assert clock and clock == times[len(times) - len(clock):]


def test_player_lockstep_waits_for_the_lockstep_topic(ros_domain: RosDomain, tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    n = 12
    _replay_bag(bag, n)  # step 0: /skill/active; steps 1..n: /ee_pose (the recorded targets are not replayed)
    reply_delay_s = 0.03
    with ros_domain.context() as ros:
        node = ros.node("responder")
        target_pub = node.create_publisher(T.msg_class(T.POSE_TARGET), T.POSE_TARGET, qos_for(T.POSE_TARGET))
        got = _raw_sink(node, [T.SKILL_ACTIVE, T.EE_POSE, T.POSE_TARGET, T.CLOCK])
        player = ros_domain.start_node(["skillgraph-play", str(bag), "--ros-args", "-p", "lockstep:=true",
                                        "-p", "lockstep_timeout_s:=5.0", "-p", "wait_for_subscribers:=true"],
                                       name="player")
        ros.spin_until(lambda: target_pub.get_subscription_count() > 0, START_S, "the player's lockstep subscription")
        # A slow responder: it answers each step 30 ms after the step arrived. A player that
        # did not wait would deliver several steps before the first answer.
        answers_at_arrival: list[int] = []
        due: list[float] = []
        answers = 0
        deadline = time.monotonic() + 20
        while player.poll() is None and time.monotonic() < deadline:
            ros.spin_once(0.002)
            arrived = len(got[T.SKILL_ACTIVE]) + len(got[T.EE_POSE])
            while len(answers_at_arrival) < arrived:
                answers_at_arrival.append(answers)
                due.append(time.monotonic() + reply_delay_s)
            if due and time.monotonic() >= due[0]:
                due.pop(0)
                target_pub.publish(_pose_msg(answers))
                answers += 1
    assert player.wait(10) == 0, player.output()
    assert answers_at_arrival == list(range(n + 1))  # step k arrived after exactly k answers
    assert len(got[T.POSE_TARGET]) == n + 1  # only our answers: the player never replays its lockstep topic
    assert f"lockstep: {n + 1} steps, 0 timed out" in player.output()
    assert "timed out" not in player.output().split("lockstep:")[0]  # no start-up wait ran out either


def test_player_lockstep_advances_on_timeout(ros_domain: RosDomain, tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    _replay_bag(bag, 4)
    start = time.monotonic()
    player = ros_domain.start_node(["skillgraph-play", str(bag), "--ros-args", "-p", "lockstep:=true",
                                    "-p", "lockstep_timeout_s:=0.1", "-p", "start_timeout_s:=0.3"], name="player")
    assert player.wait(20) == 0, player.output()
    assert "lockstep: 5 steps, 5 timed out" in player.output()
    assert time.monotonic() - start >= 0.5  # five 0.1 s waits


def test_player_reports_a_bag_it_cannot_read(ros_domain: RosDomain, tmp_path: Path) -> None:
    (tmp_path / "killed").mkdir()
    player = ros_domain.start_node(["skillgraph-play", str(tmp_path / "killed")], name="player")
    assert player.wait(30) == 1
    assert "no metadata.yaml" in player.output() and "skillgraph-reindex" in player.output()


# --------------------------------------------------------------------------- command lines


@pytest.mark.parametrize(
    ("name", "expected"),
    [
        ("skillgraph-record", ["output", "include", "exclude", "max_bag_size_mb", "max_duration_s", "use_sim_time"]),
        ("skillgraph-play", ["rate", "lockstep", "lockstep_topic", "lockstep_timeout_s", "publish_clock", "bag"]),
        ("skillgraph-reindex", ["bag", ".mcap.broken"]),
    ],
)
def test_help_lists_the_parameters(name: str, expected: list[str]) -> None:
    res = subprocess.run([script(name), "--help"], capture_output=True, text=True, timeout=30)
    assert res.returncode == 0, res.stderr
    for word in expected:
        assert word in res.stdout, (word, res.stdout)


def test_parse_cli_leaves_ros_arguments_to_rclpy() -> None:
    from ros_nodes.runtime.node_main import Param, parse_cli

    params = (Param("rate", 1.0, "r"),)
    ns = parse_cli(["prog", "bag1", "--ros-args", "-p", "rate:=2", "-r", "/a:=/b"], "d", params,
                   configure=lambda p: p.add_argument("bag"))
    assert ns.bag == "bag1"
    with pytest.raises(SystemExit) as exc:
        parse_cli(["prog", "--bogus"], "d", params)
    assert exc.value.code == 2


def test_declare_params_coerces_and_rejects(ros_domain: RosDomain) -> None:
    from rclpy.parameter import Parameter

    from ros_nodes.runtime.node_main import Param, ParameterError, declare_params

    params = (Param("rate", 1.0, "r"), Param("topics", [], "t"), Param("depth", 10, "d"), Param("on", False, "b"))
    with ros_domain.context() as ros:
        node = ros.node("p1", parameter_overrides=[Parameter("rate", value=2), Parameter("topics", value="/x")])
        assert declare_params(node, params) == {"rate": 2.0, "topics": ["/x"], "depth": 10, "on": False}
        node = ros.node("p2", parameter_overrides=[Parameter("depth", value=2.5)])
        with pytest.raises(ParameterError, match="'depth' must be a int"):
            declare_params(node, params)


if __name__ == "__main__":
    sys.exit(pytest.main([__file__, "-q"]))


def test_player_says_when_it_played_other_than_the_bag_lists(ros_domain: RosDomain, tmp_path: Path) -> None:
    import yaml

    bag = tmp_path / "bag"
    _replay_bag(bag, 4)
    meta_path = bag / "metadata.yaml"
    meta = yaml.safe_load(meta_path.read_text())
    for entry in meta["rosbag2_bagfile_information"]["topics_with_message_count"]:
        if entry["topic_metadata"]["name"] == T.EE_POSE:
            entry["message_count"] += 61  # the metadata promises 65 poses; the file holds 4
    meta_path.write_text(yaml.safe_dump(meta, sort_keys=False))
    player = ros_domain.start_node(["skillgraph-play", str(bag), "--ros-args", "-p", "rate:=0.0"], name="player")
    assert player.wait(30) == 1, player.output()
    assert "played 9 of the 70 messages the bag's metadata lists" in player.output()
    nothing = ros_domain.start_node(["skillgraph-play", str(bag), "--ros-args", "-p", "topics:=/no_such_topic"],
                                    name="player-nothing")
    assert nothing.wait(30) == 2, nothing.output()
    assert "nothing to play" in nothing.output()


def test_bag_info_counts_the_files_and_says_when_the_metadata_disagrees(tmp_path: Path, capsys) -> None:
    import yaml

    from skillgraph_cli import bag as bag_cli

    bag = tmp_path / "bag"
    _replay_bag(bag, 4)
    meta_path = bag / "metadata.yaml"
    meta = yaml.safe_load(meta_path.read_text())
    assert isinstance(meta["rosbag2_bagfile_information"]["custom_data"], dict)  # rosbag2 refuses null
    for entry in meta["rosbag2_bagfile_information"]["topics_with_message_count"]:
        if entry["topic_metadata"]["name"] == T.EE_POSE:
            entry["message_count"] = 65
    meta_path.write_text(yaml.safe_dump(meta, sort_keys=False))
    assert bag_cli.main(["info", str(bag)]) == 0
    out = capsys.readouterr().out
    assert f"WARNING: {T.EE_POSE}: metadata.yaml lists 65 messages, the files hold 4" in out
    assert "messages:  9" in out and "(log time)" in out  # no recorder said which clock: no claim


def test_recorded_files_carry_what_rosbag2_jazzy_writes_and_reads(tmp_path: Path) -> None:
    """Checked against rosbag2's own MCAP storage plugin (rosbag2_storage_mcap, mcap_storage.cpp):
    channel metadata ``offered_qos_profiles`` and ``topic_type_hash``, and a Metadata record
    ``rosbag2`` with ``ROS_DISTRO`` in every file."""
    bag = tmp_path / "bag"
    _write_bag_file(bag, 30).close()
    (path,) = bag.glob("*.mcap")
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        channels = list(summary.channels.values())
        assert channels and all(set(c.metadata) == {"offered_qos_profiles", "topic_type_hash"} for c in channels)
        assert all(c.metadata["topic_type_hash"].startswith("RIHS01_") for c in channels)
        metadata = list(reader.iter_metadata())
    assert [(m.name, m.metadata) for m in metadata] == [("rosbag2", {"ROS_DISTRO": "jazzy"})]
    assert summary.statistics.metadata_count == 1
    # The reindexer reads the hash back from the Jazzy key into metadata.yaml.
    (bag / "metadata.yaml").unlink()
    reindex_bag(bag)
    topics = _metadata(bag)["topics_with_message_count"]
    assert topics and all(t["topic_metadata"]["type_description_hash"].startswith("RIHS01_") for t in topics)
