"""Recovery of a bag whose recorder was killed: :func:`reindex_bag` -- no ROS used here.

Every ``.mcap`` of the bag that lacks its footer/summary is read record by record
(``mcap.stream_reader.StreamReader``), every complete chunk (CRC-checked) is rewritten
into a new valid ``.mcap`` under the original name, the original is kept as
``<name>.mcap.broken``, and a new ``metadata.yaml`` covers all files. What is lost is
what never reached a finished chunk (at most the chunk in progress at the kill; see
:mod:`skillgraph.bags.split`). The command is ``skillgraph-reindex``
(:mod:`skillgraph_cli.reindex`).

A chunk that declares, or decompresses to, more than
:data:`~skillgraph.bags.mcap_records.MAX_CHUNK_BYTES` (a decompression bomb) is never
decompressed past that: it is skipped and counted, and a file with a footer that holds one
is recovered like a killed recorder's, so that what remains is a bag every reader takes.
"""

from __future__ import annotations

import dataclasses
import json
import re
import struct
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

from mcap.exceptions import EndOfFile, McapError, RecordLengthLimitExceeded
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, Footer, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter
from rosbags.typesys import TypesysError
from ruamel.yaml.error import YAMLError

from skillgraph.bags.mcap_records import (
    CUSTOM_DATA_METADATA_NAME,
    LIBRARY,
    MAX_CHUNK_BYTES,
    MCAP_MAGIC,
    MCAP_PROFILE,
    ROS_DISTRO,
    ROSBAG2_METADATA_NAME,
    AppendFile,
    check_file_chunks,
    decompress_chunk,
)
from skillgraph.bags.metadata import FileMeta, TopicMeta, safe_yaml, write_metadata
from skillgraph.bags.typestore import typestore
from skillgraph.errors import BagError, ChunkSizeError

__all__ = ["FileReport", "ReindexReport", "reindex_bag"]

_HEADER_READ_LIMIT_B = 2**20  # a header record is small; more means a garbled length field


@dataclass
class FileReport:
    """What reindex found in one ``.mcap`` file."""

    name: str
    status: str  # "complete" (footer and summary present, kept as is) or "recovered"
    messages: int
    bad_chunks: int = 0  # chunks that failed their CRC or did not decompress (skipped)
    oversized_chunks: int = 0  # chunks over MAX_CHUNK_BYTES or bigger than they declare (skipped undecompressed)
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
                if f.oversized_chunks:
                    line += (f"; {f.oversized_chunks} chunks over the {MAX_CHUNK_BYTES >> 20} MiB size cap skipped "
                             "(declared or decompressed size)")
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
            first = next(iter(StreamReader(f, emit_chunks=True, record_size_limit=_HEADER_READ_LIMIT_B).records))
    except (McapError, struct.error, ValueError, EOFError, UnicodeDecodeError, StopIteration) as exc:
        raise BagError(f"{path}: MCAP header is truncated or corrupt ({type(exc).__name__}: {exc})") from exc
    if not isinstance(first, Header):
        raise BagError(f"{path}: MCAP file does not start with a header record")
    if first.profile != MCAP_PROFILE:
        raise BagError(f"{path}: MCAP profile is {first.profile!r}, not {MCAP_PROFILE!r} (not a ROS 2 bag)")


def _topic_from_channel(channel: Channel, schema: Schema | None, where: Path) -> TopicMeta:
    if channel.message_encoding != "cdr":
        raise BagError(f"{where}: channel {channel.topic} has message encoding {channel.message_encoding!r}, not cdr")
    qos_text = channel.metadata.get("offered_qos_profiles", "")
    try:
        qos = safe_yaml().load(qos_text) if qos_text.strip() else []
    except YAMLError as exc:
        raise BagError(f"{where}: channel {channel.topic} has unreadable offered_qos_profiles: {exc}") from exc
    msgtype = schema.name if schema is not None else ""
    # Jazzy's key; files written before it matched rosbag2 used the metadata.yaml field name.
    type_hash = channel.metadata.get("topic_type_hash") or channel.metadata.get("type_description_hash", "")
    if not type_hash and msgtype:
        try:
            type_hash = typestore().hash_rihs01(msgtype)
        except (TypesysError, KeyError):
            type_hash = ""
    return TopicMeta(
        channel.topic,
        msgtype,
        list(qos or []),
        type_hash,
        schema.encoding if schema is not None else "",
        schema.data.decode("utf-8", "replace") if schema is not None else "",
    )


def _complete_file_topics(path: Path, custom: dict[str, str]) -> tuple[FileMeta, list[tuple[TopicMeta, int]]] | None:
    """Topics and counts of a file with a valid footer, summary and statistics, and no chunk over
    the size cap; None otherwise. The recorder's custom data found in the file goes into ``custom``."""
    try:
        check_file_chunks(path)
    except ChunkSizeError:
        return None  # recovered instead, without the chunks over the cap: as is, every reader refuses it
    try:
        with path.open("rb") as f:
            reader = make_reader(f)
            summary = reader.get_summary()
            if summary is not None and summary.statistics is not None:
                for record in reader.iter_metadata():
                    if record.name == CUSTOM_DATA_METADATA_NAME:
                        custom.update(record.metadata)
    except (McapError, struct.error, ValueError, OSError, EOFError):
        return None
    if summary is None or summary.statistics is None:
        return None
    stats = summary.statistics
    meta = FileMeta(path.name, stats.message_start_time, stats.message_end_time, stats.message_count)
    topics = [
        (_topic_from_channel(ch, summary.schemas.get(ch.schema_id), path), stats.channel_message_counts.get(cid, 0))
        for cid, ch in summary.channels.items()
    ]
    return meta, topics


_COMPRESSION = {"": CompressionType.NONE, "zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4}


class _LazyWriter:
    """An MCAP writer started at the first chunk, so the recovered file keeps the original's
    chunk compression (a zstd bag recovered uncompressed grew 314 KB -> 2.4 MB)."""

    def __init__(self, out: AppendFile) -> None:
        self._out = out
        self.writer: McapWriter | None = None

    def get(self, compression: str = "") -> McapWriter:
        if self.writer is None:
            # mcap annotates the output as str | IO | BufferedWriter but only writes to it and asks
            # its position; AppendFile is deliberately not an IO (see its docstring)
            self.writer = McapWriter(self._out,  # type: ignore[arg-type]
                                     compression=_COMPRESSION.get(compression, CompressionType.NONE))
            self.writer.start(profile=MCAP_PROFILE, library=f"{LIBRARY} reindex")
        return self.writer


def _chunk_records(chunk: Chunk, where: str) -> list[Any]:
    """The records in ``chunk``, decompressed within its declared size and the cap (else
    ChunkSizeError), CRC checked."""
    raw = decompress_chunk(chunk, where)
    return breakup_chunk(dataclasses.replace(chunk, compression="", data=raw), validate_crc=True)


class _Recovery:
    """One file's recovery under way: the records kept so far and the new file's writer."""

    def __init__(self, src: Path, out: AppendFile) -> None:
        self.src = src
        self.report = FileReport(src.name, "recovered", 0)
        self.meta = FileMeta(src.name)
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, tuple[int, TopicMeta]] = {}  # source channel id -> (new id, topic)
        self.counts: dict[int, int] = {}
        self.new_schema_ids: dict[int, int] = {}
        self.found_custom: dict[str, str] = {}
        self.lazy = _LazyWriter(out)
        self.pending: list[Any] = []  # schemas and channels before the first chunk says the compression

    def start(self, compression: str) -> None:
        """Start the writer with ``compression`` and write the records held back until now."""
        self.lazy.get(compression)
        pending, self.pending = self.pending, []
        for early in pending:
            self.handle(early)

    def handle(self, rec: Any) -> None:
        """Copy one record into the new file (held back until the writer is started)."""
        if self.lazy.writer is None:
            self.pending.append(rec)
            return
        writer = self.lazy.writer
        if isinstance(rec, Metadata) and rec.name == CUSTOM_DATA_METADATA_NAME:
            self.found_custom.update(rec.metadata)
            writer.add_metadata(rec.name, dict(rec.metadata))
        elif isinstance(rec, Schema) and rec.id not in self.schemas:
            self.schemas[rec.id] = rec
            self.new_schema_ids[rec.id] = writer.register_schema(rec.name, rec.encoding, rec.data)
        elif isinstance(rec, Channel) and rec.id not in self.channels:
            topic = _topic_from_channel(rec, self.schemas.get(rec.schema_id), self.src)
            new_id = writer.register_channel(rec.topic, rec.message_encoding,
                                             self.new_schema_ids.get(rec.schema_id, 0), dict(rec.metadata))
            self.channels[rec.id] = (new_id, topic)
            self.counts[rec.id] = 0
        elif isinstance(rec, Message):
            entry = self.channels.get(rec.channel_id)
            if entry is None:
                self.report.orphan_messages += 1
                return
            writer.add_message(entry[0], rec.log_time, rec.data, rec.publish_time, rec.sequence)
            self.counts[rec.channel_id] += 1
            self.meta.note(rec.log_time)

    def copy_chunk(self, chunk: Chunk, offset: int) -> None:
        """Copy the records of a chunk that decompresses within the cap and passes its CRC; count
        it as oversized or bad otherwise. The first chunk starts the writer with its compression."""
        if self.lazy.writer is None:
            self.start(chunk.compression)
        try:
            inner = _chunk_records(chunk, f"{self.src}: chunk at offset {offset}")
        except ChunkSizeError:
            self.report.oversized_chunks += 1
            return
        except Exception:  # noqa: BLE001 - CRC mismatch, bad compression, garbled records
            self.report.bad_chunks += 1
            return
        for r in inner:
            self.handle(r)

    def finish(self) -> None:
        if self.lazy.writer is None:  # no chunk survived: an uncompressed file with what there is
            self.start("")
        writer = self.lazy.get()  # started by now: at the first chunk, or just above
        writer.add_metadata(ROSBAG2_METADATA_NAME, {"ROS_DISTRO": ROS_DISTRO})
        writer.finish()  # type: ignore[no-untyped-call]  # mcap leaves Writer.finish unannotated

    def topics(self) -> list[tuple[TopicMeta, int]]:
        return [(topic, self.counts[cid]) for cid, (_, topic) in self.channels.items()]


def _next_record(records: Iterator[Any], report: FileReport) -> Any | None:
    """The next record, or None at the end of the file or where it stops being readable (noted in ``report``)."""
    try:
        return next(records)
    except StopIteration:
        return None
    except (EndOfFile, RecordLengthLimitExceeded, struct.error, EOFError):
        report.stopped_by = "truncated: the file ends inside a record"
    except (McapError, ValueError, UnicodeDecodeError, MemoryError) as exc:
        report.stopped_by = f"corrupt record: {type(exc).__name__}: {exc}"
    return None


def _copy_records(f: BinaryIO, size: int, recovery: _Recovery) -> int:
    """Read ``f`` record by record into ``recovery``; return the offset after the last complete record."""
    reader = StreamReader(f, emit_chunks=True, validate_crcs=False, record_size_limit=size)
    records = iter(reader.records)
    good_end = f.tell()
    while (rec := _next_record(records, recovery.report)) is not None:
        if isinstance(rec, Chunk):
            recovery.copy_chunk(rec, good_end)  # good_end: where the chunk starts
        else:
            recovery.handle(rec)
        good_end = f.tell()
        if isinstance(rec, Footer):
            return min(size, good_end + len(MCAP_MAGIC))  # the closing magic follows it
    return good_end


def _recover_file(src: Path, dst: Path,
                  custom: dict[str, str]) -> tuple[FileReport, FileMeta, list[tuple[TopicMeta, int]]]:
    """Stream every complete record of ``src`` into a new valid MCAP at ``dst``; the recorder's
    custom data found in it goes into ``custom`` (and into the new file)."""
    size = src.stat().st_size
    with src.open("rb") as f, _open_new(dst) as out:
        recovery = _Recovery(src, out)
        good_end = _copy_records(f, size, recovery)
        recovery.finish()
    custom.update(recovery.found_custom)
    report = recovery.report
    report.messages = recovery.meta.count
    report.lost_bytes = max(0, size - good_end)
    if not report.lost_bytes and report.stopped_by.startswith("truncated"):
        report.stopped_by = "no footer: the writer never finished the file"
    return report, recovery.meta, recovery.topics()


class _open_new:
    """Context manager: a new unbuffered output file, removed again if writing fails."""

    def __init__(self, path: Path) -> None:
        self._path = path

    def __enter__(self) -> AppendFile:
        self._path.unlink(missing_ok=True)
        self._f = AppendFile(self._path)
        return self._f

    def __exit__(self, exc_type: type[BaseException] | None, *rest: object) -> None:
        self._f.close()
        if exc_type is not None:
            self._path.unlink(missing_ok=True)


def _old_custom_data(bag_dir: Path) -> dict[str, str]:
    try:
        doc = safe_yaml().load((bag_dir / "metadata.yaml").read_text(encoding="utf-8"))
        custom = doc["rosbag2_bagfile_information"].get("custom_data") or {}
        return {str(k): str(v) for k, v in custom.items()}
    except Exception:  # noqa: BLE001 - a missing or damaged metadata.yaml is why we are here
        return {}


def reindex_bag(path: str | Path) -> ReindexReport:
    """Rebuild a readable bag from the ``.mcap`` files of ``path`` (a bag directory or one of its files).

    Files with a footer and summary are kept as they are. Every other file is
    recovered: its complete records are rewritten into a new MCAP under the original
    name, and the original is kept as ``<name>.mcap.broken``. Then metadata.yaml is
    written for all files. custom_data comes from the files (the recorder writes each entry
    into the file as it sets it) and from an old, readable metadata.yaml, which wins. A
    recovered file keeps the original's chunk compression.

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

    custom: dict[str, str] = {}  # from the files' own records, then metadata.yaml's (if readable) wins
    topics: dict[tuple[str, str, str], TopicMeta] = {}
    files: list[FileMeta] = []
    reports: list[FileReport] = []
    broken: list[str] = []
    for f in paths:
        complete = _complete_file_topics(f, custom)
        if complete is not None:
            fmeta, ftopics = complete
            report = FileReport(f.name, "complete", fmeta.count)
        else:
            tmp = f.with_name(f.name + ".recovering")
            report, fmeta, ftopics = _recover_file(f, tmp, custom)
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
    custom.update(_old_custom_data(bag_dir))
    write_metadata(bag_dir, files, topics.values(), custom)
    per_topic: dict[str, int] = {}
    for t in topics.values():
        per_topic[t.name] = per_topic.get(t.name, 0) + t.count
    return ReindexReport(bag_dir, reports, per_topic, broken)
