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
* Files: ``max_bag_size_mb`` / ``max_duration_s`` start a new ``.mcap``; each file is a
  complete MCAP (summary + index) and ``metadata.yaml`` lists them all. The rosbags
  writer writes exactly one ``<dir>.mcap`` per bag, so the files are written with the
  ``mcap`` library's writer here and metadata.yaml is rendered the way rosbags does.
* Crash safety: MCAP chunks (``chunk_size_kb``) are written to the file unbuffered as
  soon as they are full, and the chunk in progress is finished every ``flush_period_s``;
  a SIGKILLed recorder therefore loses at most the last ``flush_period_s`` (or one
  chunk) of messages, and ``skillgraph-reindex`` rebuilds a readable bag from the rest.
  (Written means handed to the OS: it survives a killed process, not a power cut.)

Dropped messages. Each topic's received count is published on ``/recorder/stats``
(std_msgs/String, JSON) and written to ``stats.json`` inside the bag directory at
close; ``durable`` counts what is already in finished chunks. A drop is measured by
comparing ``received`` with the publisher's own count (the tests publish a known
number). In addition, when a topic has exactly one publisher the DDS publication
sequence numbers must be consecutive, and every gap is counted in ``seq_gaps``
(messages lost between that publisher and the recorder, including in the recorder's
own queue); with several publishers the numbers interleave and no gap is counted.

SIGINT/SIGTERM stop the recorder cleanly (see ``ros_nodes.node_main``): it first takes
what is still queued (until 0.1 s pass without a message, at most 1 s), then writes the
last chunk, every file's summary and index, ``metadata.yaml`` and ``stats.json``.

``skillgraph-reindex BAG`` (:func:`reindex_bag`, uses no ROS): every ``.mcap`` of the bag
that lacks its footer/summary is read record by record
(``mcap.stream_reader.StreamReader``), every complete chunk (CRC-checked) is rewritten
into a new valid ``.mcap`` under the original name, the original is kept as
``<name>.mcap.broken``, and a new ``metadata.yaml`` covers all files. What is lost is
what never reached a finished chunk (at most the chunk in progress at the kill).
"""

from __future__ import annotations

import argparse
import io
import json
import re
import shutil
import struct
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from typing import Any

from mcap.exceptions import EndOfFile, McapError, RecordLengthLimitExceeded
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, Footer, Header, Message, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.topic_or_service_is_hidden import topic_or_service_is_hidden
from rosbags.interfaces import Qos
from rosbags.rosbag2.metadata import dump_qos_v9
from rosbags.typesys import Stores, TypesysError, get_typestore
from ruamel.yaml import YAML
from ruamel.yaml.error import YAMLError
from std_msgs.msg import String

from msgs_py.qos import COMMAND_QOS, to_rosbags_qos
from msgs_py.topics import RECORDER_STATS, msg_class
from ros_nodes.node_main import Param, ParameterError, declare_params, parse_cli, run_node
from skillgraph.errors import BagError, OutputExistsError

__all__ = [
    "DEFAULT_EXCLUDE",
    "PARAMS",
    "STATS_TOPIC",
    "FileReport",
    "ReindexReport",
    "SplitBagWriter",
    "main",
    "reindex_bag",
    "reindex_main",
]

# The recorder's own output; belongs in msgs_py.topics once the contract lists it.
STATS_TOPIC = RECORDER_STATS  # the name lives in the wire contract (skillgraph.topic_names)
# Recorded by default: everything but ROS's own chatter and the recorder's statistics.
DEFAULT_EXCLUDE = ("/rosout", "/parameter_events", STATS_TOPIC)

MCAP_MAGIC = b"\x89MCAP0\r\n"
MCAP_PROFILE = "ros2"
_LIBRARY = "skillgraph-recorder"
_MESSAGE_RECORD_OVERHEAD_B = 31  # opcode 1 + length 8 + channel 2 + sequence 4 + two stamps 16
_NS_PER_S = 1_000_000_000
_DRAIN_IDLE_S = 0.1  # at a stop: done once no message arrived for this long ...
_DRAIN_MAX_S = 1.0  # ... or after this long in any case


@cache
def _typestore() -> Any:
    # ~0.1 s to build; one per process.
    return get_typestore(Stores.ROS2_JAZZY)


def _yaml() -> YAML:
    yaml = YAML(typ="safe")
    yaml.default_flow_style = False
    return yaml


def _yaml_text(obj: Any) -> str:
    stream = io.StringIO()
    _yaml().dump(obj, stream)
    return stream.getvalue()


# --------------------------------------------------------------------------- bag files (no ROS used here)


class _AppendFile:
    """A write-only file with no user-space buffer: every ``write`` reaches the OS at once.

    The mcap writer wraps raw files in a BufferedWriter (whose tail a SIGKILL loses);
    this object is not a RawIOBase, so it is used as is. The writer issues a few writes
    per chunk, so the cost is a few system calls per chunk.
    """

    def __init__(self, path: Path) -> None:
        self._f = open(path, "xb", buffering=0)  # noqa: SIM115 - closed in close()
        self._pos = 0

    def write(self, data: bytes | bytearray | memoryview) -> int:
        view = memoryview(data)
        while view:
            n = self._f.write(view)
            view = view[n:]
        self._pos += len(data)
        return len(data)

    def tell(self) -> int:
        return self._pos

    def flush(self) -> None:
        pass  # nothing is buffered here

    def close(self) -> None:
        self._f.close()


@dataclass
class _TopicMeta:
    """What metadata.yaml says about one topic."""

    name: str
    msgtype: str
    qos: list[dict[str, Any]]  # offered QoS profiles, rosbag2 v9 form (rosbags dump_qos_v9)
    type_hash: str  # RIHS01, "" when unknown
    schema_encoding: str = "ros2msg"
    schema_text: str = ""
    count: int = 0

    def channel_metadata(self) -> dict[str, str]:
        # rosbag2's MCAP channel metadata: the offered QoS as a YAML string (rosbags and
        # rosbag2 read it back), plus the type hash as Jazzy writes it.
        meta = {"offered_qos_profiles": _yaml_text(self.qos).strip()}
        if self.type_hash:
            meta["type_description_hash"] = self.type_hash
        return meta


@dataclass
class _FileMeta:
    name: str
    start_ns: int = 0
    end_ns: int = 0
    count: int = 0

    def note(self, stamp_ns: int) -> None:
        if self.count == 0:
            self.start_ns = self.end_ns = stamp_ns
        else:
            self.start_ns = min(self.start_ns, stamp_ns)
            self.end_ns = max(self.end_ns, stamp_ns)
        self.count += 1


def _metadata(files: Sequence[_FileMeta], topics: Iterable[_TopicMeta], custom: dict[str, str]) -> dict[str, Any]:
    """The rosbag2 metadata.yaml document (version 9, mcap storage), as rosbags renders it."""
    used = [f for f in files if f.count]
    start = min((f.start_ns for f in used), default=0)
    end = max((f.end_ns for f in used), default=0)
    return {
        "rosbag2_bagfile_information": {
            "version": 9,
            "storage_identifier": "mcap",
            "relative_file_paths": [f.name for f in files],
            "duration": {"nanoseconds": end - start},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": sum(f.count for f in files),
            "topics_with_message_count": [
                {
                    "topic_metadata": {
                        "name": t.name,
                        "type": t.msgtype,
                        "serialization_format": "cdr",
                        "offered_qos_profiles": t.qos,
                        "type_description_hash": t.type_hash,
                    },
                    "message_count": t.count,
                }
                for t in topics
            ],
            "compression_format": "",  # chunk ("storage") compression is invisible here
            "compression_mode": "",
            "files": [
                {
                    "path": f.name,
                    "starting_time": {"nanoseconds_since_epoch": f.start_ns},
                    "duration": {"nanoseconds": f.end_ns - f.start_ns},
                    "message_count": f.count,
                }
                for f in files
            ],
            "custom_data": dict(custom) or None,
            "ros_distro": "jazzy",
        }
    }


def _write_metadata(bag_dir: Path, doc: dict[str, Any]) -> None:
    # Atomic: a reader (or a kill) never sees half a metadata.yaml.
    tmp = bag_dir / "metadata.yaml.tmp"
    tmp.write_text(_yaml_text(doc), encoding="utf-8")
    tmp.replace(bag_dir / "metadata.yaml")


def _prepare_output(path: Path, overwrite: bool) -> None:
    """Refuse an existing output unless ``overwrite``; then delete only a bag or an empty directory."""
    if not path.exists() and not path.is_symlink():
        return
    if not overwrite:
        raise OutputExistsError(f"bag output {path} exists; set overwrite to replace it")
    looks_like_bag = path.is_dir() and ((path / "metadata.yaml").exists() or any(path.glob("*.mcap")))
    if path.is_dir() and not path.is_symlink() and (looks_like_bag or not any(path.iterdir())):
        shutil.rmtree(path)
        return
    raise OutputExistsError(f"bag output {path} exists and is not a bag directory; refusing to delete it")


class SplitBagWriter:
    """Write raw CDR messages into a rosbag2 MCAP bag that may span several files.

    ``path`` is the bag directory; files are ``<name>_0.mcap``, ``<name>_1.mcap``, ...
    A new file starts before a message whose stamp is ``max_file_duration_ns`` or more
    after the current file's first message, or after the file reached
    ``max_file_bytes``; 0 disables either. Every finished file is a complete MCAP and
    metadata.yaml is rewritten to list it, so a kill loses only the current file's tail.

    Topics may be added at any time (the recorder discovers them); the schema comes
    from the Jazzy typestore. Use as a context manager or call :meth:`open` /
    :meth:`close`.
    """

    def __init__(
        self,
        path: str | Path,
        *,
        max_file_bytes: int = 0,
        max_file_duration_ns: int = 0,
        chunk_bytes: int = 768 * 1024,
        compress: bool = False,
        overwrite: bool = False,
    ) -> None:
        if max_file_bytes < 0 or max_file_duration_ns < 0 or chunk_bytes <= 0:
            raise ValueError("max_file_bytes and max_file_duration_ns must be >= 0 and chunk_bytes > 0")
        self._path = Path(path)
        self._max_bytes = int(max_file_bytes)
        self._max_ns = int(max_file_duration_ns)
        self._chunk_limit = int(chunk_bytes)
        self._compression = CompressionType.ZSTD if compress else CompressionType.NONE
        self._overwrite = bool(overwrite)
        self._topics: dict[str, _TopicMeta] = {}
        self._channel_ids: dict[str, int] = {}  # topic -> channel id in the current file
        self._files: list[_FileMeta] = []
        self._custom: dict[str, str] = {}
        self._durable: dict[str, int] = {}
        self._file: _AppendFile | None = None
        self._mcap: McapWriter | None = None
        self._chunk_pending = 0  # bytes of messages in the chunk in progress
        self._rotate_pending = False
        self._closed = False

    # ---- state

    @property
    def path(self) -> Path:
        """The bag directory."""
        return self._path

    @property
    def counts(self) -> dict[str, int]:
        """Messages written so far, per topic."""
        return {t: m.count for t, m in self._topics.items()}

    @property
    def durable_counts(self) -> dict[str, int]:
        """Messages per topic already in finished chunks (they survive a SIGKILL)."""
        return {t: self._durable.get(t, 0) for t in self._topics}

    @property
    def files(self) -> list[str]:
        """The bag's file names so far (relative to the bag directory)."""
        return [f.name for f in self._files]

    @property
    def topics(self) -> dict[str, str]:
        """Registered topics and their message types."""
        return {t: m.msgtype for t, m in self._topics.items()}

    # ---- life cycle

    def open(self) -> SplitBagWriter:
        """Create the bag directory and its first file; returns self."""
        if self._mcap is not None or self._closed:
            raise BagError(f"bag {self._path} was already opened")
        _prepare_output(self._path, self._overwrite)
        try:
            self._path.mkdir(parents=True)
        except OSError as exc:
            raise BagError(f"cannot create bag directory {self._path}: {exc}") from exc
        self._start_file()
        return self

    def __enter__(self) -> SplitBagWriter:
        return self.open()

    def __exit__(self, *exc_info: object) -> None:
        # Always finish the bag, even on an exception: a complete bag is the point.
        self.close()

    def _start_file(self) -> None:
        meta = _FileMeta(f"{self._path.name}_{len(self._files)}.mcap")
        try:
            self._file = _AppendFile(self._path / meta.name)
        except OSError as exc:
            raise BagError(f"cannot create {self._path / meta.name}: {exc}") from exc
        # Chunks are cut here (flush) rather than by the writer, so that durable_counts
        # knows exactly which messages sit in finished chunks.
        self._mcap = McapWriter(self._file, chunk_size=2**62, compression=self._compression)
        self._mcap.start(profile=MCAP_PROFILE, library=_LIBRARY)
        self._files.append(meta)
        self._channel_ids = {}
        self._chunk_pending = 0
        for topic in self._topics.values():
            self._register(topic)

    def _register(self, topic: _TopicMeta) -> None:
        assert self._mcap is not None
        schema_id = self._mcap.register_schema(topic.msgtype, topic.schema_encoding, topic.schema_text.encode())
        self._channel_ids[topic.name] = self._mcap.register_channel(
            topic.name, "cdr", schema_id, topic.channel_metadata()
        )

    def _finish_file(self) -> None:
        mcap, self._mcap = self._mcap, None
        f, self._file = self._file, None
        if mcap is None or f is None:
            return
        try:
            mcap.finish()
        finally:
            f.close()
        self._mark_durable()

    def _rotate(self) -> None:
        self._finish_file()
        # The finished files are complete: list them now, so a later kill keeps them readable.
        _write_metadata(self._path, _metadata(self._files, self._topics.values(), self._custom))
        self._start_file()
        self._rotate_pending = False

    def close(self) -> None:
        """Finish the current file and write metadata.yaml. Idempotent."""
        if self._closed or self._mcap is None:
            self._closed = True
            return
        self._closed = True
        try:
            self._finish_file()
        finally:
            _write_metadata(self._path, _metadata(self._files, self._topics.values(), self._custom))

    # ---- writing

    def set_metadata(self, key: str, value: str) -> None:
        """``key: value`` in metadata.yaml's custom_data."""
        if not isinstance(key, str) or not key or not isinstance(value, str):
            raise ValueError(f"custom_data needs a non-empty str key and a str value, got {key!r}: {value!r}")
        self._custom[key] = value

    def add_topic(self, topic: str, msgtype: str, offered_qos: Sequence[Qos] = ()) -> None:
        """Register ``topic`` of type ``msgtype`` ('pkg/msg/Name') with its publishers' QoS."""
        if self._mcap is None:
            raise BagError(f"bag {self._path} is not open")
        if topic in self._topics:
            raise BagError(f"bag {self._path}: topic {topic} is already registered")
        store = _typestore()
        try:
            text, _ = store.generate_msgdef(msgtype, ros_version=2)
            type_hash = store.hash_rihs01(msgtype)
        except (TypesysError, KeyError) as exc:
            raise BagError(f"bag {self._path}: type {msgtype!r} of {topic} is not in the Jazzy typestore: {exc}") from exc
        meta = _TopicMeta(topic, msgtype, dump_qos_v9(list(offered_qos)), type_hash, "ros2msg", text)
        self._topics[topic] = meta
        self._durable[topic] = 0
        self._register(meta)

    def write(self, topic: str, stamp_ns: int, data: bytes | bytearray | memoryview) -> None:
        """Append one serialised message on ``topic`` at log time ``stamp_ns`` (ns). Hot path."""
        mcap = self._mcap
        if mcap is None:
            raise BagError(f"bag {self._path} is {'closed' if self._closed else 'not open'}")
        meta = self._topics.get(topic)
        if meta is None:
            raise BagError(f"bag {self._path}: topic {topic} was not registered with add_topic")
        current = self._files[-1]
        if self._rotate_pending or (
            self._max_ns and current.count and stamp_ns - current.start_ns >= self._max_ns
        ):
            self._rotate()
            mcap = self._mcap
            assert mcap is not None
            current = self._files[-1]
        mcap.add_message(self._channel_ids[topic], stamp_ns, data, stamp_ns)
        meta.count += 1
        current.note(stamp_ns)
        self._chunk_pending += len(data) + _MESSAGE_RECORD_OVERHEAD_B
        if self._chunk_pending >= self._chunk_limit:
            self.flush()
        if self._max_bytes and self.file_bytes >= self._max_bytes:
            # Lazily: the next message opens the next file, so no empty file trails the bag.
            self._rotate_pending = True

    @property
    def file_bytes(self) -> int:
        """Size of the current file so far, counting the chunk in progress."""
        return (self._file.tell() if self._file is not None else 0) + self._chunk_pending

    def flush(self) -> None:
        """Finish the chunk in progress and hand it to the OS (no fsync)."""
        if self._mcap is None or not self._chunk_pending:
            return
        self._mcap.flush()
        self._chunk_pending = 0
        self._mark_durable()

    def _mark_durable(self) -> None:
        for t, m in self._topics.items():
            self._durable[t] = m.count


# --------------------------------------------------------------------------- reindex (no ROS used here)


@dataclass
class FileReport:
    """What reindex found in one ``.mcap`` file."""

    name: str
    status: str  # "complete" (footer and summary present, kept as is) or "recovered"
    messages: int
    bad_chunks: int = 0  # chunks that failed their CRC or did not decompress (skipped)
    lost_bytes: int = 0  # bytes after the last complete record (the truncated tail)
    stopped_by: str = ""  # why reading stopped early, if it did
    orphan_messages: int = 0  # messages whose channel record was lost (dropped)


@dataclass
class ReindexReport:
    """Result of :func:`reindex_bag`: per-file status and per-topic message counts."""

    bag: Path
    files: list[FileReport]
    topics: dict[str, int]
    broken_kept: list[str] = field(default_factory=list)  # originals renamed to *.mcap.broken

    def summary(self) -> str:
        lines = [f"bag: {self.bag}"]
        for f in self.files:
            line = f"  {f.name}: {f.status}, {f.messages} messages"
            if f.status == "recovered":
                line += f"; {f.lost_bytes} bytes after the last complete record lost"
                if f.bad_chunks:
                    line += f"; {f.bad_chunks} corrupt chunks skipped"
                if f.orphan_messages:
                    line += f"; {f.orphan_messages} messages without a channel dropped"
                if f.stopped_by:
                    line += f" ({f.stopped_by})"
            lines.append(line)
        width = max((len(t) for t in self.topics), default=0)
        lines.append("messages per topic:")
        lines += [f"  {t:<{width}}  {n}" for t, n in sorted(self.topics.items())]
        if self.broken_kept:
            lines.append("originals kept as: " + ", ".join(self.broken_kept))
        return "\n".join(lines)


def _natural_key(p: Path) -> tuple[str, int, str]:
    # rosbag2 order: name_2.mcap before name_10.mcap.
    m = re.match(r"^(.*?)(\d+)\.mcap$", p.name)
    return (m.group(1), int(m.group(2)), "") if m else (p.name, -1, p.name)


def _check_magic(path: Path) -> None:
    try:
        with path.open("rb") as f:
            head = f.read(len(MCAP_MAGIC))
    except OSError as exc:
        raise BagError(f"{path}: cannot read: {exc}") from exc
    if head != MCAP_MAGIC:
        what = "is empty" if not head else f"starts with {head!r}, not the MCAP magic"
        raise BagError(f"{path}: not an MCAP file ({what})")
    try:
        with path.open("rb") as f:
            first = next(iter(StreamReader(f, emit_chunks=True, record_size_limit=2**20).records))
    except (McapError, struct.error, ValueError, EOFError, UnicodeDecodeError, StopIteration) as exc:
        raise BagError(f"{path}: MCAP header is truncated or corrupt ({type(exc).__name__}: {exc})") from exc
    if not isinstance(first, Header):
        raise BagError(f"{path}: MCAP file does not start with a header record")
    if first.profile != MCAP_PROFILE:
        raise BagError(f"{path}: MCAP profile is {first.profile!r}, not {MCAP_PROFILE!r} (not a ROS 2 bag)")


def _topic_from_channel(channel: Channel, schema: Schema | None, where: Path) -> _TopicMeta:
    if channel.message_encoding != "cdr":
        raise BagError(f"{where}: channel {channel.topic} has message encoding {channel.message_encoding!r}, not cdr")
    qos_text = channel.metadata.get("offered_qos_profiles", "")
    try:
        qos = _yaml().load(qos_text) if qos_text.strip() else []
    except YAMLError as exc:
        raise BagError(f"{where}: channel {channel.topic} has unreadable offered_qos_profiles: {exc}") from exc
    msgtype = schema.name if schema is not None else ""
    type_hash = channel.metadata.get("type_description_hash", "")
    if not type_hash and msgtype:
        try:
            type_hash = _typestore().hash_rihs01(msgtype)
        except (TypesysError, KeyError):
            type_hash = ""
    return _TopicMeta(
        channel.topic,
        msgtype,
        list(qos or []),
        type_hash,
        schema.encoding if schema is not None else "",
        schema.data.decode("utf-8", "replace") if schema is not None else "",
    )


def _complete_file_topics(path: Path) -> tuple[_FileMeta, list[tuple[_TopicMeta, int]]] | None:
    """Topics and counts of a file with a valid footer, summary and statistics; None otherwise."""
    try:
        with path.open("rb") as f:
            summary = make_reader(f).get_summary()
    except (McapError, struct.error, ValueError, OSError, EOFError):
        return None
    if summary is None or summary.statistics is None:
        return None
    stats = summary.statistics
    meta = _FileMeta(path.name, stats.message_start_time, stats.message_end_time, stats.message_count)
    topics = [
        (_topic_from_channel(ch, summary.schemas.get(ch.schema_id), path), stats.channel_message_counts.get(cid, 0))
        for cid, ch in summary.channels.items()
    ]
    return meta, topics


def _recover_file(src: Path, dst: Path) -> tuple[FileReport, _FileMeta, list[tuple[_TopicMeta, int]]]:
    """Stream every complete record of ``src`` into a new valid MCAP at ``dst``."""
    report = FileReport(src.name, "recovered", 0)
    meta = _FileMeta(src.name)
    schemas: dict[int, Schema] = {}
    channels: dict[int, tuple[int, _TopicMeta]] = {}  # source channel id -> (new id, topic)
    counts: dict[int, int] = {}
    new_schema_ids: dict[int, int] = {}
    size = src.stat().st_size
    with src.open("rb") as f, _open_new(dst) as out:
        writer = McapWriter(out, compression=CompressionType.NONE)
        writer.start(profile=MCAP_PROFILE, library=f"{_LIBRARY} reindex")
        reader = StreamReader(f, emit_chunks=True, validate_crcs=False, record_size_limit=size)
        records = iter(reader.records)
        good_end = f.tell()

        def handle(rec: Any) -> None:
            if isinstance(rec, Schema) and rec.id not in schemas:
                schemas[rec.id] = rec
                new_schema_ids[rec.id] = writer.register_schema(rec.name, rec.encoding, rec.data)
            elif isinstance(rec, Channel) and rec.id not in channels:
                topic = _topic_from_channel(rec, schemas.get(rec.schema_id), src)
                new_id = writer.register_channel(rec.topic, rec.message_encoding,
                                                 new_schema_ids.get(rec.schema_id, 0), dict(rec.metadata))
                channels[rec.id] = (new_id, topic)
                counts[rec.id] = 0
            elif isinstance(rec, Message):
                entry = channels.get(rec.channel_id)
                if entry is None:
                    report.orphan_messages += 1
                    return
                writer.add_message(entry[0], rec.log_time, rec.data, rec.publish_time, rec.sequence)
                counts[rec.channel_id] += 1
                meta.note(rec.log_time)

        while True:
            try:
                rec = next(records)
            except StopIteration:
                break
            except (EndOfFile, RecordLengthLimitExceeded, struct.error, EOFError):
                report.stopped_by = "truncated: the file ends inside a record"
                break
            except (McapError, ValueError, UnicodeDecodeError, MemoryError) as exc:
                report.stopped_by = f"corrupt record: {type(exc).__name__}: {exc}"
                break
            if isinstance(rec, Chunk):
                try:
                    inner = breakup_chunk(rec, validate_crc=True)
                except Exception:  # noqa: BLE001 - CRC mismatch, bad compression, garbled records
                    report.bad_chunks += 1
                    good_end = f.tell()
                    continue
                for r in inner:
                    handle(r)
            else:
                handle(rec)
            good_end = f.tell()
            if isinstance(rec, Footer):
                break
        writer.finish()
    report.messages = meta.count
    report.lost_bytes = max(0, size - good_end)
    if not report.lost_bytes and report.stopped_by.startswith("truncated"):
        report.stopped_by = "no footer: the writer never finished the file"
    topics = [(topic, counts[cid]) for cid, (_, topic) in channels.items()]
    return report, meta, topics


class _open_new:
    """Context manager: a new unbuffered output file, removed again if writing fails."""

    def __init__(self, path: Path) -> None:
        self._path = path

    def __enter__(self) -> _AppendFile:
        self._path.unlink(missing_ok=True)
        self._f = _AppendFile(self._path)
        return self._f

    def __exit__(self, exc_type: type[BaseException] | None, *rest: object) -> None:
        self._f.close()
        if exc_type is not None:
            self._path.unlink(missing_ok=True)


def _old_custom_data(bag_dir: Path) -> dict[str, str]:
    try:
        doc = _yaml().load((bag_dir / "metadata.yaml").read_text(encoding="utf-8"))
        custom = doc["rosbag2_bagfile_information"].get("custom_data") or {}
        return {str(k): str(v) for k, v in custom.items()}
    except Exception:  # noqa: BLE001 - a missing or damaged metadata.yaml is why we are here
        return {}


def reindex_bag(path: str | Path) -> ReindexReport:
    """Rebuild a readable bag from the ``.mcap`` files of ``path`` (a bag directory or one of its files).

    Files with a footer and summary are kept as they are. Every other file is
    recovered: its complete records are rewritten into a new MCAP under the original
    name, and the original is kept as ``<name>.mcap.broken``. Then metadata.yaml is
    written for all files (custom_data of an old, readable metadata.yaml is kept).

    Raises BagError naming the file when a path does not exist, a bag has no ``.mcap``
    file, or a file is not MCAP at all (nothing is changed then).
    """
    p = Path(path)
    if not p.exists():
        raise BagError(f"{p}: no such bag or file")
    if p.is_file():
        if p.suffix != ".mcap":
            _check_magic(p)  # names the file in the error when it is not MCAP either
            raise BagError(f"{p}: an MCAP file must be inside a bag directory and end in .mcap")
        bag_dir, paths = p.parent, [p]
    else:
        bag_dir = p
        paths = sorted((x for x in p.glob("*.mcap") if x.is_file()), key=_natural_key)
        if not paths:
            raise BagError(f"{p}: no .mcap file in this directory (is it a bag?)")
    for f in paths:
        _check_magic(f)  # all of them first: refuse before changing anything

    custom = _old_custom_data(bag_dir)
    topics: dict[tuple[str, str, str], _TopicMeta] = {}
    files: list[_FileMeta] = []
    reports: list[FileReport] = []
    broken: list[str] = []
    for f in paths:
        complete = _complete_file_topics(f)
        if complete is not None:
            fmeta, ftopics = complete
            report = FileReport(f.name, "complete", fmeta.count)
        else:
            tmp = f.with_name(f.name + ".recovering")
            report, fmeta, ftopics = _recover_file(f, tmp)
            kept = f.with_name(f.name + ".broken")
            f.replace(kept)
            tmp.replace(f)
            broken.append(kept.name)
        files.append(fmeta)
        reports.append(report)
        for topic, count in ftopics:
            key = (topic.name, topic.msgtype, json.dumps(topic.qos, sort_keys=True, default=str))
            merged = topics.setdefault(key, topic)
            if merged is not topic:
                merged.count += count
            else:
                merged.count = count
    _write_metadata(bag_dir, _metadata(files, topics.values(), custom))
    per_topic: dict[str, int] = {}
    for t in topics.values():
        per_topic[t.name] = per_topic.get(t.name, 0) + t.count
    return ReindexReport(bag_dir, reports, per_topic, broken)


def reindex_main(args: Sequence[str] | None = None) -> int:
    """``skillgraph-reindex BAG``: exit 0 with a report, 1 with an error naming the file."""
    parser = argparse.ArgumentParser(
        prog="skillgraph-reindex",
        description=(
            "Rebuild metadata.yaml and a valid MCAP for a bag whose recorder was killed. "
            "Every complete chunk is recovered; a recovered file replaces the original, "
            "which is kept as <name>.mcap.broken."
        ),
    )
    parser.add_argument("bag", type=Path, help="the bag directory (or one of its .mcap files)")
    ns = parser.parse_args(list(args) if args is not None else None)
    try:
        report = reindex_bag(ns.bag)
    except (BagError, OSError) as exc:
        print(f"skillgraph-reindex: error: {exc}", file=sys.stderr)
        return 1
    print(report.summary())
    return 0


# --------------------------------------------------------------------------- the recorder node

PARAMS = (
    Param("output", "", "bag directory to create; empty = recordings/rosbag2_<date-time> under the working directory"),
    Param("overwrite", False, "replace an existing bag at output (never deletes a non-bag directory)"),
    Param("include", [], "regexes (matched against the whole topic name) of topics to record; empty = all"),
    Param("exclude", list(DEFAULT_EXCLUDE), "regexes of topics never to record; wins over include"),
    Param("max_bag_size_mb", 0.0, "start a new .mcap file when the current one reaches this many MB (1e6 B); 0 = never"),
    Param("max_duration_s", 0.0, "start a new .mcap file when the current one spans this many seconds; 0 = never"),
    Param("chunk_size_kb", 768, "MCAP chunk size in KiB; a SIGKILL loses at most the chunk in progress"),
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
        self._ignored: set[str] = set()
        self._ros_clock = self.get_clock()  # ROS time: /clock under use_sim_time, else wall time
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

    # ---- discovery

    def _wanted(self, topic: str) -> bool:
        if topic_or_service_is_hidden(topic):
            return False
        if self._include and not any(r.fullmatch(topic) for r in self._include):
            return False
        return not any(r.fullmatch(topic) for r in self._exclude)

    def _discover(self) -> None:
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
        now = self._ros_clock.now
        topic = rec.topic

        def on_message(data: bytes, info: dict[str, Any]) -> None:
            # The hot path: a stamp, a write of the raw bytes, two counters.
            stamp = now().nanoseconds
            write(topic, stamp, data)
            rec.received += 1
            seq = info.get("publication_sequence_number")
            if seq is not None:
                last = rec.last_seq
                if last is not None and seq > last + 1 and rec.publishers == 1:
                    rec.seq_gaps += seq - last - 1
                rec.last_seq = seq

        return self.create_subscription(cls, topic, on_message, qos, raw=True)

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
        self._bag.close()
        stats = self.stats()
        stats["closed"] = True
        (self._bag.path / "stats.json").write_text(json.dumps(stats, indent=2) + "\n", encoding="utf-8")
        total = sum(r.received for r in self._recordings.values())
        lines = [f"recorded {total} messages on {len(self._recordings)} topics into {self._bag.path} "
                 f"({len(self._bag.files)} file(s))"]
        for t, r in sorted(self._recordings.items()):
            gaps = f", {r.seq_gaps} lost (sequence gaps)" if r.seq_gaps else ""
            lines.append(f"  {t}: {r.received}{gaps}")
        self.get_logger().info("\n".join(lines))

    def destroy_node(self) -> None:
        try:
            self.close_bag()
        finally:
            super().destroy_node()


def main(args: Sequence[str] | None = None) -> int:
    """Console script ``skillgraph-record``."""
    argv = list(sys.argv if args is None else args)
    parse_cli(argv, DESCRIPTION, PARAMS, prog="skillgraph-record")
    return run_node(Recorder, argv)


if __name__ == "__main__":
    sys.exit(main())
