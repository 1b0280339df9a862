"""Rosbag2 (MCAP) bags that span several files, and their recovery -- no ROS used here.

:class:`SplitBagWriter` writes raw CDR messages into a rosbag2 bag directory --
``metadata.yaml`` plus ``<name>_0.mcap``, ``<name>_1.mcap``, ... as ``ros2 bag record``
names them -- with ``ros2msg`` schemas and each topic's offered QoS, so ``ros2 bag
info``, Foxglove, the ``mcap`` CLI and ``rosbags`` read it. The recorder node
(``ros_nodes.recorder``) feeds it; nothing here needs rclpy.

* Files: ``max_file_bytes`` / ``max_file_duration_ns`` start a new ``.mcap``; each file
  is a complete MCAP (summary + index) and ``metadata.yaml`` lists them all.
* The MCAP records are written here (:class:`_McapFile`), not with the ``mcap``
  library's writer: that one builds a record object and goes through a BytesIO per
  message (~15 us; the whole write was ~28 us/message), while a recorder has to keep up
  with its publishers. A message is one ``struct`` pack and a copy into the chunk
  buffer; the chunk, its message indexes and the summary follow the MCAP spec as the
  ``mcap`` writer lays them out, except that schema and channel records go into the
  data section as soon as a topic is added (outside chunks), so a killed writer's file
  still has them ahead of the first chunk that uses them.
* Crash safety: chunks (``chunk_bytes``) are handed to the OS unbuffered as soon as
  they are full, and :meth:`SplitBagWriter.flush` finishes the chunk in progress (the
  recorder calls it every ``flush_period_s``); a SIGKILLed writer loses at most the
  chunk in progress, and :func:`reindex_bag` rebuilds a readable bag from the rest.
  (Handed to the OS means it survives a killed process, not a power cut.)

``skillgraph-reindex BAG`` (:func:`reindex_bag`): every ``.mcap`` of the bag that lacks
its footer/summary is read record by record (``mcap.stream_reader.StreamReader``),
every complete chunk (CRC-checked) is rewritten into a new valid ``.mcap`` under the
original name, the original is kept as ``<name>.mcap.broken``, and a new
``metadata.yaml`` covers all files. What is lost is what never reached a finished chunk
(at most the chunk in progress at the kill).
"""

from __future__ import annotations

import argparse
import io
import json
import os
import re
import shutil
import struct
import sys
import zlib
from array import array
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from typing import Any

from mcap.data_stream import RecordBuilder
from mcap.exceptions import EndOfFile, McapError, RecordLengthLimitExceeded
from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.records import (
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Message,
    Schema,
    Statistics,
    SummaryOffset,
)
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter
from rosbags.interfaces import Qos
from rosbags.rosbag2.metadata import dump_qos_v9
from rosbags.typesys import Stores, TypesysError, get_typestore
from ruamel.yaml import YAML
from ruamel.yaml.error import YAMLError

from skillgraph.errors import BagError, OutputExistsError

__all__ = [
    "MCAP_PROFILE",
    "FileReport",
    "ReindexReport",
    "SplitBagWriter",
    "reindex_bag",
    "reindex_main",
]

MCAP_MAGIC = b"\x89MCAP0\r\n"
MCAP_PROFILE = "ros2"
_LIBRARY = "skillgraph-recorder"
_MESSAGE_RECORD_OVERHEAD_B = 31  # opcode 1 + length 8 + channel 2 + sequence 4 + two stamps 16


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

    def write_all(self, parts: Sequence[bytes | bytearray | memoryview]) -> None:
        """Write ``parts`` in order, in one system call when the OS takes them all (writev)."""
        total = sum(len(p) for p in parts)
        done = os.writev(self._f.fileno(), parts)
        if done < total:  # a short write: the rest the slow way
            rest = b"".join(bytes(p) for p in parts)[done:]
            self._pos += done
            self.write(rest)
            return
        self._pos += total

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



_MESSAGE_PREFIX = struct.Struct("<BQHIQQ")  # opcode, length, channel id, sequence, log time, publish time
_CHUNK_PREFIX = struct.Struct("<BQQQQI")  # opcode, length, start, end, uncompressed size, uncompressed crc
_INDEX_PREFIX = struct.Struct("<BQHI")  # opcode, length, channel id, byte length of the (time, offset) pairs
_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")
_BIG_ENDIAN = sys.byteorder != "little"
_NO_TIME = 2**64 - 1
assert array("Q").itemsize == 8, "message indexes are built as arrays of uint64"


class _McapFile:
    """One MCAP file, written record by record (see the module docstring).

    Layout: magic, Header, then Schema/Channel records as topics are added, Chunk
    records (each followed by its MessageIndex records), and at :meth:`finish` DataEnd,
    the summary (schemas, channels, statistics, chunk indexes), summary offsets, Footer
    and magic -- what ``mcap.writer.Writer`` writes, so every MCAP reader takes it.
    File statistics are counted per chunk from its message indexes, not per message.
    """

    def __init__(self, out: _AppendFile, *, compression: str, library: str, chunk_bytes: int) -> None:
        self._out = out
        self._compression = compression  # "" or "zstd" (the MCAP chunk compression names)
        self._schemas: list[Schema] = []
        self._channels: list[Channel] = []
        self._chunk_indexes: list[ChunkIndex] = []
        self.channel_counts: dict[int, int] = {}  # messages in finished chunks, per channel id
        self.message_count = 0
        self.start_ns = self.end_ns = 0
        # The chunk in progress: message records in a reused buffer, their (time, offset)
        # per channel, and the time range.
        self._buf = bytearray(chunk_bytes + 64 * 1024)
        self._pos = 0
        self._index: dict[int, array[int]] = {}
        self._lo, self._hi = _NO_TIME, 0
        self._write(Header(MCAP_PROFILE, library), prefix=MCAP_MAGIC)

    def _write(self, *records: Any, prefix: bytes = b"") -> None:
        builder = RecordBuilder()
        for record in records:
            record.write(builder)
        self._out.write(prefix + builder.end())

    def add_schema(self, schema: Schema) -> None:
        self._schemas.append(schema)
        self._write(schema)

    def add_channel(self, channel: Channel) -> None:
        self._channels.append(channel)
        self._write(channel)

    @property
    def pending_bytes(self) -> int:
        """Bytes of message records in the chunk in progress."""
        return self._pos

    def pending_counts(self) -> dict[int, int]:
        """Messages per channel id in the chunk in progress."""
        return {cid: len(idx) // 2 for cid, idx in self._index.items()}

    def add(self, channel_id: int, log_ns: int, data: bytes | bytearray | memoryview) -> int:
        """Append one message record to the chunk in progress; returns the chunk's bytes. Hot path."""
        n = len(data)
        pos = self._pos
        end = pos + _MESSAGE_RECORD_OVERHEAD_B + n
        buf = self._buf
        if end > len(buf):
            buf.extend(bytes(max(end - len(buf), len(buf) // 2)))
        _MESSAGE_PREFIX.pack_into(buf, pos, 5, 22 + n, channel_id, 0, log_ns, log_ns)
        buf[pos + _MESSAGE_RECORD_OVERHEAD_B:end] = data
        self._pos = end
        idx = self._index.get(channel_id)
        if idx is None:
            idx = self._index[channel_id] = array("Q")
        idx.append(log_ns)
        idx.append(pos)
        if log_ns < self._lo:
            self._lo = log_ns
        if log_ns > self._hi:
            self._hi = log_ns
        return end

    def flush_chunk(self) -> dict[int, int]:
        """Write the chunk in progress and its message indexes; returns its messages per channel id."""
        size = self._pos
        if not size:
            return {}
        records = memoryview(self._buf)[:size]
        crc = zlib.crc32(records)
        if self._compression == "zstd":
            import zstandard  # only when compressing

            data: bytes | memoryview = zstandard.compress(records)
        else:
            data = records
        comp = self._compression.encode()
        length = 8 + 8 + 8 + 4 + 4 + len(comp) + 8 + len(data)
        head = _CHUNK_PREFIX.pack(Opcode.CHUNK, length, self._lo, self._hi, size, crc) + _U32.pack(len(comp)) \
            + comp + _U64.pack(len(data))
        chunk_start = self._out.tell()
        chunk_length = 1 + 8 + length
        parts: list[bytes | memoryview] = [head, data]
        offsets: dict[int, int] = {}
        counts: dict[int, int] = {}
        index_at = chunk_start + chunk_length
        for cid, idx in self._index.items():
            if _BIG_ENDIAN:
                idx.byteswap()
            pairs = idx.tobytes()
            offsets[cid] = index_at
            parts.append(_INDEX_PREFIX.pack(Opcode.MESSAGE_INDEX, 6 + len(pairs), cid, len(pairs)))
            parts.append(pairs)
            index_at += 15 + len(pairs)
            counts[cid] = len(idx) // 2
        self._out.write_all(parts)
        self._chunk_indexes.append(ChunkIndex(
            message_start_time=self._lo, message_end_time=self._hi, chunk_start_offset=chunk_start,
            chunk_length=chunk_length, message_index_offsets=offsets,
            message_index_length=index_at - chunk_start - chunk_length, compression=self._compression,
            compressed_size=len(data), uncompressed_size=size))
        n = sum(counts.values())
        if not self.message_count:
            self.start_ns, self.end_ns = self._lo, self._hi
        else:
            self.start_ns, self.end_ns = min(self.start_ns, self._lo), max(self.end_ns, self._hi)
        self.message_count += n
        for cid, k in counts.items():
            self.channel_counts[cid] = self.channel_counts.get(cid, 0) + k
        self._pos = 0
        self._index = {}
        self._lo, self._hi = _NO_TIME, 0
        return counts

    def finish(self) -> dict[int, int]:
        """Last chunk, DataEnd, summary, footer; returns the last chunk's messages per channel id."""
        last = self.flush_chunk()
        self._write(DataEnd(0))  # 0: no data CRC, as the mcap writer's default
        summary_start = self._out.tell()
        builder = RecordBuilder()
        offsets: list[SummaryOffset] = []
        stats = Statistics(
            attachment_count=0, channel_count=len(self._channels), channel_message_counts=dict(self.channel_counts),
            chunk_count=len(self._chunk_indexes), message_count=self.message_count,
            message_end_time=self.end_ns, message_start_time=self.start_ns, metadata_count=0,
            schema_count=len(self._schemas))
        groups: list[tuple[Opcode, Sequence[Any]]] = [
            (Opcode.SCHEMA, self._schemas), (Opcode.CHANNEL, self._channels), (Opcode.STATISTICS, [stats]),
            (Opcode.CHUNK_INDEX, self._chunk_indexes)]
        for opcode, records in groups:
            if not records:
                continue
            start = builder.count
            for record in records:
                record.write(builder)
            offsets.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + start,
                                         group_length=builder.count - start))
        summary_offset_start = summary_start + builder.count
        for offset in offsets:
            offset.write(builder)
        summary = builder.end()
        crc = zlib.crc32(summary)
        crc = zlib.crc32(struct.pack("<BQQQ", Opcode.FOOTER, 8 + 8 + 4, summary_start, summary_offset_start), crc)
        footer = RecordBuilder()
        Footer(summary_start=summary_start, summary_offset_start=summary_offset_start, summary_crc=crc).write(footer)
        self._out.write_all([summary, footer.end(), MCAP_MAGIC])
        return last


class SplitBagWriter:
    """Write raw CDR messages into a rosbag2 MCAP bag that may span several files.

    ``path`` is the bag directory; files are ``<name>_0.mcap``, ``<name>_1.mcap``, ...
    A new file starts before a message whose stamp is ``max_file_duration_ns`` or more
    after the current file's first message, or after the file reached
    ``max_file_bytes``; 0 disables either. Every finished file is a complete MCAP and
    metadata.yaml is rewritten to list it, so a kill loses only the current file's tail.

    Topics may be added at any time (the recorder discovers them); the schema comes
    from the Jazzy typestore. A topic keeps its channel id (and its type its schema id)
    in every file. Use as a context manager or call :meth:`open` / :meth:`close`.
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
        self._compression = "zstd" if compress else ""
        self._overwrite = bool(overwrite)
        self._topics: dict[str, _TopicMeta] = {}
        self._channel_ids: dict[str, int] = {}  # topic -> channel id (the same in every file)
        self._topic_of: dict[int, _TopicMeta] = {}
        self._schema_ids: dict[str, int] = {}  # msgtype -> schema id
        self._files: list[_FileMeta] = []
        self._custom: dict[str, str] = {}
        self._out: _AppendFile | None = None
        self._mcap: _McapFile | None = None
        self._file_first_ns: int | None = None  # earliest stamp in the current file (duration split)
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
        pending = self._mcap.pending_counts() if self._mcap is not None else {}
        return {t: m.count + pending.get(self._channel_ids[t], 0) for t, m in self._topics.items()}

    @property
    def durable_counts(self) -> dict[str, int]:
        """Messages per topic already in finished chunks (they survive a SIGKILL)."""
        return {t: m.count for t, m in self._topics.items()}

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
            self._out = _AppendFile(self._path / meta.name)
        except OSError as exc:
            raise BagError(f"cannot create {self._path / meta.name}: {exc}") from exc
        self._mcap = _McapFile(self._out, compression=self._compression, library=_LIBRARY,
                               chunk_bytes=self._chunk_limit)
        self._files.append(meta)
        self._file_first_ns = None
        written: set[int] = set()
        for topic in self._topics.values():  # every file is complete on its own
            sid = self._schema_ids[topic.msgtype]
            self._register(topic, sid not in written)
            written.add(sid)

    def _register(self, topic: _TopicMeta, with_schema: bool) -> None:
        """Write the topic's channel (and its schema, the first time in this file) into the current file."""
        assert self._mcap is not None
        sid = self._schema_ids[topic.msgtype]
        if with_schema:
            self._mcap.add_schema(Schema(id=sid, name=topic.msgtype, encoding=topic.schema_encoding,
                                         data=topic.schema_text.encode()))
        self._mcap.add_channel(Channel(id=self._channel_ids[topic.name], topic=topic.name, message_encoding="cdr",
                                       schema_id=sid, metadata=topic.channel_metadata()))

    def _finish_file(self) -> None:
        mcap, self._mcap = self._mcap, None
        out, self._out = self._out, None
        if mcap is None or out is None:
            return
        try:
            self._note_chunk(mcap.finish(), mcap)
        finally:
            out.close()

    def _note_chunk(self, counts: dict[int, int], mcap: _McapFile) -> None:
        # Per-topic and per-file counts advance when a chunk is written (durable_counts).
        for cid, n in counts.items():
            self._topic_of[cid].count += n
        f = self._files[-1]
        f.count, f.start_ns, f.end_ns = mcap.message_count, mcap.start_ns, mcap.end_ns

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
        cid = len(self._topics) + 1
        self._topics[topic] = meta
        self._channel_ids[topic] = cid
        self._topic_of[cid] = meta
        new_type = msgtype not in self._schema_ids
        if new_type:
            self._schema_ids[msgtype] = len(self._schema_ids) + 1
        self._register(meta, new_type)

    def write(self, topic: str, stamp_ns: int, data: bytes | bytearray | memoryview) -> None:
        """Append one serialised message on ``topic`` at log time ``stamp_ns`` (ns). Hot path."""
        cid = self._channel_ids.get(topic)
        mcap = self._mcap
        if cid is None or mcap is None:
            if mcap is None:
                raise BagError(f"bag {self._path} is {'closed' if self._closed else 'not open'}")
            raise BagError(f"bag {self._path}: topic {topic} was not registered with add_topic")
        if self._max_ns:
            first = self._file_first_ns
            if first is None or stamp_ns < first:
                self._file_first_ns = first = stamp_ns
            elif stamp_ns - first >= self._max_ns:
                self._rotate_pending = True
        if self._rotate_pending:
            self._rotate()
            mcap = self._mcap
            assert mcap is not None
            if self._max_ns:
                self._file_first_ns = stamp_ns
        if mcap.add(cid, stamp_ns, data) >= self._chunk_limit:
            self.flush()
        if self._max_bytes and self.file_bytes >= self._max_bytes:
            # Lazily: the next message opens the next file, so no empty file trails the bag.
            self._rotate_pending = True

    @property
    def file_bytes(self) -> int:
        """Size of the current file so far, counting the chunk in progress."""
        if self._out is None or self._mcap is None:
            return 0
        return self._out.tell() + self._mcap.pending_bytes

    def flush(self) -> None:
        """Finish the chunk in progress and hand it to the OS (no fsync)."""
        if self._mcap is None or not self._mcap.pending_bytes:
            return
        self._note_chunk(self._mcap.flush_chunk(), self._mcap)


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

