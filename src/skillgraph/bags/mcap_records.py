"""MCAP records as the recorder writes them: opcodes, byte layouts, and the file writer.

:class:`McapFile` writes one MCAP file record by record onto an :class:`AppendFile`.
It does not use the ``mcap`` library's writer for messages: that one builds a record
object and goes through a BytesIO per message (~15 us; the whole write was ~28
us/message), while a recorder has to keep up with its publishers. A message here is
one ``struct`` pack (:data:`MESSAGE_HEAD`) and a copy into the chunk buffer; the
chunk, its message indexes and the summary follow the MCAP spec
(https://mcap.dev/spec) as the ``mcap`` writer lays them out, except that schema and
channel records go into the data section as soon as a topic is added (outside
chunks), so a killed writer's file still has them ahead of the first chunk that uses
them. The records written rarely (header, schema, channel, data end, statistics,
summary offsets) go through ``mcap``'s own record classes.

Layouts are little-endian ``struct`` formats named for their record. Every record
starts with :data:`RECORD_PREFIX` (opcode, record length), and the record length
counts the bytes after that prefix: :func:`record_length` derives it from a layout's
``size`` and the payload, so no length is counted by hand.

Reading: every reader (rosbags, the ``mcap`` readers) decompresses a chunk whole, as much
as it holds, before it compares that with the size the chunk declares, so a few KB of zstd
can take gigabytes. :func:`decompress_chunk` decompresses within the declared size and
:data:`MAX_CHUNK_BYTES`; :func:`check_file_chunks` checks every chunk of a file that way
(in pieces, nothing kept) before a file goes to such a reader.
"""

from __future__ import annotations

import enum
import io
import os
import struct
import sys
import zlib
from array import array
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import IO, Any

from mcap.data_stream import RecordBuilder
from mcap.exceptions import McapError, RecordLengthLimitExceeded
from mcap.reader import make_reader
from mcap.records import (
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)
from mcap.stream_reader import StreamReader

from skillgraph.errors import BagError, ChunkSizeError

__all__ = [
    "CHUNK_HEAD",
    "FOOTER_HEAD",
    "LIBRARY",
    "MAX_CHUNK_BYTES",
    "MCAP_MAGIC",
    "MCAP_PROFILE",
    "MESSAGE_HEAD",
    "MESSAGE_INDEX_HEAD",
    "RECORD_PREFIX",
    "UINT32",
    "UINT64",
    "AppendFile",
    "McapFile",
    "Opcode",
    "check_chunk_size",
    "check_file_chunks",
    "decompress_chunk",
    "record_length",
]

MCAP_MAGIC = b"\x89MCAP0\r\n"  # at the start and at the end of every MCAP file
MCAP_PROFILE = "ros2"  # the header's profile: ROS 2 CDR messages with ros2msg schemas
LIBRARY = "skillgraph-recorder"  # the header's library field


class Opcode(enum.IntEnum):
    """MCAP record opcodes (spec values) of the records written or read here."""

    HEADER = 0x01
    FOOTER = 0x02
    SCHEMA = 0x03
    CHANNEL = 0x04
    MESSAGE = 0x05
    CHUNK = 0x06
    MESSAGE_INDEX = 0x07
    CHUNK_INDEX = 0x08
    STATISTICS = 0x0B
    METADATA = 0x0C
    METADATA_INDEX = 0x0D
    SUMMARY_OFFSET = 0x0E
    DATA_END = 0x0F


# rosbag2 (Jazzy) writes one Metadata record "rosbag2" with the ROS distribution per file.
ROSBAG2_METADATA_NAME = "rosbag2"
ROS_DISTRO = "jazzy"
# metadata.yaml's custom_data, also written into each file as it is set (Metadata records of
# this name, outside chunks): a recorder killed before metadata.yaml keeps it for reindex.
CUSTOM_DATA_METADATA_NAME = "skillgraph.custom_data"

# opcode (uint8), record length (uint64): the bytes of the record after these two fields
RECORD_PREFIX = struct.Struct("<BQ")
# opcode, record length, channel id (uint16), sequence (uint32), log time (uint64 ns),
# publish time (uint64 ns); then the message data to the end of the record
MESSAGE_HEAD = struct.Struct("<BQHIQQ")
# opcode, record length, message start time, message end time (uint64 ns), uncompressed
# size (uint64), uncompressed CRC32 (uint32); then compression (a string: UINT32 length
# and UTF-8 bytes) and the records (UINT64 length and bytes)
CHUNK_HEAD = struct.Struct("<BQQQQI")
# opcode, record length, channel id (uint16), byte length of the pairs (uint32); then the
# (log time, offset into the chunk's records) uint64 pairs
MESSAGE_INDEX_HEAD = struct.Struct("<BQHI")
# opcode, record length, summary start, summary offset start (uint64 file offsets); then
# the summary CRC32 (UINT32), which covers the summary and these four fields
FOOTER_HEAD = struct.Struct("<BQQQ")
UINT32 = struct.Struct("<I")  # string length prefix; a CRC32
UINT64 = struct.Struct("<Q")  # byte-array length prefix

NO_TIME = 2**64 - 1  # a chunk's start time before its first message (any stamp is lower)
_BIG_ENDIAN = sys.byteorder != "little"
assert array("Q").itemsize == 8, "message indexes are built as arrays of uint64"


def record_length(head: struct.Struct, payload_b: int = 0) -> int:
    """The record length field of a record laid out as ``head`` followed by ``payload_b`` bytes."""
    return head.size - RECORD_PREFIX.size + payload_b


# The hot path's constants, bound once: a message record is MESSAGE_HEAD then the data.
_MESSAGE_OPCODE = int(Opcode.MESSAGE)
_MESSAGE_HEAD_B = MESSAGE_HEAD.size
_MESSAGE_LENGTH_WITHOUT_DATA = record_length(MESSAGE_HEAD)
_FOOTER_LENGTH = record_length(FOOTER_HEAD, UINT32.size)


class AppendFile:
    """A write-only file with no user-space buffer: every ``write`` reaches the OS at once.

    The mcap writer wraps raw files in a BufferedWriter (whose tail a SIGKILL loses);
    this object is not a RawIOBase, so it is used as is. :class:`McapFile` issues a few
    writes per chunk, so the cost is a few system calls per chunk. (Reaching the OS
    means surviving a killed process, not a power cut: there is no fsync.)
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
        """Bytes written so far (the file offset of the next write)."""
        return self._pos

    def flush(self) -> None:
        pass  # nothing is buffered here

    def close(self) -> None:
        self._f.close()


class McapFile:
    """One MCAP file, written record by record (see the module docstring).

    Layout: magic, Header, then Schema/Channel records as topics are added, Chunk
    records (each followed by its MessageIndex records), and at :meth:`finish` DataEnd,
    the summary (schemas, channels, statistics, chunk indexes), summary offsets, Footer
    and magic -- what ``mcap.writer.Writer`` writes, so every MCAP reader takes it.
    File statistics are counted per chunk from its message indexes, not per message.
    Times are the messages' log times in integer nanoseconds.
    """

    def __init__(self, out: AppendFile, *, compression: str, library: str, chunk_bytes: int) -> None:
        self._out = out
        self._compression = compression  # "" or "zstd" (the MCAP chunk compression names)
        self._schemas: list[Schema] = []
        self._channels: list[Channel] = []
        self._chunk_indexes: list[ChunkIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self.channel_counts: dict[int, int] = {}  # messages in finished chunks, per channel id
        self.message_count = 0
        self.start_ns = self.end_ns = 0
        # The chunk in progress: message records in a reused buffer, their (time, offset)
        # per channel, and the time range.
        self._buf = bytearray(chunk_bytes + 64 * 1024)
        self._pos = 0
        self._index: dict[int, array[int]] = {}
        self._lo, self._hi = NO_TIME, 0
        self._write(Header(MCAP_PROFILE, library), prefix=MCAP_MAGIC)

    def _write(self, *records: Any, prefix: bytes = b"") -> None:
        builder = RecordBuilder()
        for record in records:
            record.write(builder)
        body: bytes = builder.end()  # type: ignore[no-untyped-call]  # mcap leaves RecordBuilder.end unannotated
        self._out.write(prefix + body)

    def add_schema(self, schema: Schema) -> None:
        """Write a Schema record into the data section (outside any chunk) and list it in the summary."""
        self._schemas.append(schema)
        self._write(schema)

    def add_channel(self, channel: Channel) -> None:
        """Write a Channel record into the data section (outside any chunk) and list it in the summary."""
        self._channels.append(channel)
        self._write(channel)

    def add_metadata(self, name: str, metadata: dict[str, str]) -> None:
        """Write a Metadata record into the data section now (outside any chunk) and index it."""
        start = self._out.tell()
        self._write(Metadata(name=name, metadata=dict(metadata)))
        self._metadata_indexes.append(MetadataIndex(offset=start, length=self._out.tell() - start, name=name))

    @property
    def pending_bytes(self) -> int:
        """Bytes of message records in the chunk in progress."""
        return self._pos

    def pending_counts(self) -> dict[int, int]:
        """Messages per channel id in the chunk in progress."""
        return {cid: len(idx) // 2 for cid, idx in self._index.items()}

    def add(self, channel_id: int, log_ns: int, data: bytes | bytearray | memoryview) -> int:
        """Append one message record (log time = publish time = ``log_ns``) to the chunk in progress.

        Returns the chunk's bytes so far. Hot path: one pack, one copy, two appends.
        """
        n = len(data)
        pos = self._pos
        end = pos + _MESSAGE_HEAD_B + n
        buf = self._buf
        if end > len(buf):
            buf.extend(bytes(max(end - len(buf), len(buf) // 2)))
        MESSAGE_HEAD.pack_into(buf, pos, _MESSAGE_OPCODE, _MESSAGE_LENGTH_WITHOUT_DATA + n, channel_id, 0,
                               log_ns, log_ns)
        buf[pos + _MESSAGE_HEAD_B:end] = data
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
        length = record_length(CHUNK_HEAD, UINT32.size + len(comp) + UINT64.size + len(data))
        head = (CHUNK_HEAD.pack(Opcode.CHUNK, length, self._lo, self._hi, size, crc)
                + UINT32.pack(len(comp)) + comp + UINT64.pack(len(data)))
        chunk_start = self._out.tell()
        chunk_length = RECORD_PREFIX.size + length
        parts: list[bytes | memoryview] = [head, data]
        offsets: dict[int, int] = {}
        counts: dict[int, int] = {}
        index_at = chunk_start + chunk_length
        for cid, idx in self._index.items():
            if _BIG_ENDIAN:
                idx.byteswap()
            pairs = idx.tobytes()
            offsets[cid] = index_at
            index_length = record_length(MESSAGE_INDEX_HEAD, len(pairs))
            parts.append(MESSAGE_INDEX_HEAD.pack(Opcode.MESSAGE_INDEX, index_length, cid, len(pairs)))
            parts.append(pairs)
            index_at += RECORD_PREFIX.size + index_length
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
        self._lo, self._hi = NO_TIME, 0
        return counts

    def finish(self) -> dict[int, int]:
        """Last chunk, DataEnd, summary, footer; returns the last chunk's messages per channel id."""
        last = self.flush_chunk()
        # The record rosbag2's MCAP storage plugin writes (and reads ROS_DISTRO from).
        self.add_metadata(ROSBAG2_METADATA_NAME, {"ROS_DISTRO": ROS_DISTRO})
        self._write(DataEnd(0))  # 0: no data CRC, as the mcap writer's default
        summary_start = self._out.tell()
        builder = RecordBuilder()
        offsets: list[SummaryOffset] = []
        stats = Statistics(
            attachment_count=0, channel_count=len(self._channels), channel_message_counts=dict(self.channel_counts),
            chunk_count=len(self._chunk_indexes), message_count=self.message_count,
            message_end_time=self.end_ns, message_start_time=self.start_ns, metadata_count=len(self._metadata_indexes),
            schema_count=len(self._schemas))
        groups: list[tuple[Opcode, Sequence[Any]]] = [
            (Opcode.SCHEMA, self._schemas), (Opcode.CHANNEL, self._channels), (Opcode.STATISTICS, [stats]),
            (Opcode.CHUNK_INDEX, self._chunk_indexes), (Opcode.METADATA_INDEX, self._metadata_indexes)]
        for opcode, group in groups:
            if not group:
                continue
            start = builder.count
            for record in group:
                record.write(builder)
            offsets.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + start,
                                         group_length=builder.count - start))
        summary_offset_start = summary_start + builder.count
        for offset in offsets:
            offset.write(builder)
        summary: bytes = builder.end()  # type: ignore[no-untyped-call]  # mcap leaves RecordBuilder.end unannotated
        footer_head = FOOTER_HEAD.pack(Opcode.FOOTER, _FOOTER_LENGTH, summary_start, summary_offset_start)
        crc = zlib.crc32(footer_head, zlib.crc32(summary))
        self._out.write_all([summary, footer_head, UINT32.pack(crc), MCAP_MAGIC])
        return last


# --------------------------------------------------------------------------- reading chunks, bounded

# The most a chunk may hold decompressed. A reader holds a chunk whole (rosbags two or three
# copies of it) and 64 KB of zstd can hold 2 GiB, so a bigger chunk is refused, not read. The
# recorder's chunks are chunk_size_kb (768 KiB by default, at most a quarter of this) plus the
# message that filled them; the largest chunk under recordings/ holds 371 KiB.
MAX_CHUNK_BYTES = 64 * 2**20
# A chunk's compressed data is at most its records plus frame overhead: a longer record is
# garbled or hostile, and is not read into memory.
_MAX_RECORD_BYTES = 2 * MAX_CHUNK_BYTES
_PIECE_BYTES = 2**20  # decompressed per step
_MIB = 2**20
# What parsing a damaged (not oversized) file raises: the reader reports that damage itself.
_DAMAGE_ERRORS = (McapError, struct.error, ValueError, EOFError, UnicodeDecodeError)


def check_chunk_size(declared_b: int, where: str) -> None:
    """Raise ChunkSizeError (``where`` names the file and chunk) when ``declared_b`` is over MAX_CHUNK_BYTES."""
    if declared_b > MAX_CHUNK_BYTES:
        raise ChunkSizeError(f"{where} declares {declared_b} bytes decompressed, over the cap of "
                             f"{MAX_CHUNK_BYTES} bytes ({MAX_CHUNK_BYTES // _MIB} MiB) a reader may hold")


def _zstd_pieces(data: bytes) -> Iterator[bytes]:
    import zstandard  # only when reading zstd

    # Every frame, as the readers decompress them; each read returns at most a piece.
    reader = zstandard.ZstdDecompressor().stream_reader(io.BytesIO(data), read_across_frames=True)
    while piece := reader.read(_PIECE_BYTES):
        yield piece


def _lz4_pieces(data: bytes) -> Iterator[bytes]:
    import lz4.frame  # only when reading lz4

    rest = data
    while rest:  # every frame: the readers take the first, but more frames are no excuse to grow
        frame = lz4.frame.LZ4FrameDecompressor()
        piece = frame.decompress(rest, max_length=_PIECE_BYTES)
        while piece:
            yield piece
            if frame.eof:
                break
            piece = frame.decompress(b"", max_length=_PIECE_BYTES)
        if not frame.eof:
            raise ValueError("the lz4 frame ends early")
        rest = frame.unused_data


def _pieces(compression: str, data: bytes) -> Iterator[bytes]:
    if compression == "":
        yield data
    elif compression == "zstd":
        yield from _zstd_pieces(data)
    elif compression == "lz4":
        yield from _lz4_pieces(data)
    else:
        raise ValueError(f"unknown chunk compression {compression!r}")


def _bounded(chunk: Chunk, where: str) -> Iterator[bytes]:
    """The chunk's records decompressed, in pieces; ChunkSizeError as soon as they pass its declared size."""
    check_chunk_size(chunk.uncompressed_size, where)
    total = 0
    try:
        for piece in _pieces(chunk.compression, chunk.data):
            total += len(piece)
            if total > chunk.uncompressed_size:
                raise ChunkSizeError(
                    f"{where} decompresses to more than the {chunk.uncompressed_size} bytes it declares "
                    f"(stopped there; a chunk may hold neither more than it declares nor over "
                    f"{MAX_CHUNK_BYTES // _MIB} MiB)")
            yield piece
    except ChunkSizeError:
        raise
    except Exception as exc:  # noqa: BLE001 - zstd and lz4 errors, a truncated frame, an unknown compression
        raise BagError(f"{where} does not decompress ({type(exc).__name__}: {exc})") from exc


def decompress_chunk(chunk: Chunk, where: str) -> bytes:
    """The records of ``chunk``, decompressed to no more than it declares, which may be at most MAX_CHUNK_BYTES.

    ``where`` names the file and chunk in the errors: ChunkSizeError for a size over the cap or
    data that decompresses to more than declared (stopped there), BagError for data that does
    not decompress or to fewer bytes than declared.
    """
    raw = b"".join(_bounded(chunk, where))
    if len(raw) != chunk.uncompressed_size:
        raise BagError(f"{where} decompresses to {len(raw)} bytes, not the {chunk.uncompressed_size} bytes it declares")
    return raw


def _checked_chunk(chunk: Chunk, where: str) -> tuple[str, int, int]:
    """Decompress ``chunk`` within its sizes, dropping every piece; its (compression, compressed
    size, declared size). Raises ChunkSizeError only: other damage is the reader's to report."""
    try:
        for _ in _bounded(chunk, where):
            pass
    except ChunkSizeError:
        raise
    except BagError:
        pass  # the reader fails on it too, after no more output than was counted here
    return chunk.compression, len(chunk.data), chunk.uncompressed_size


def _refuse_long_record(f: IO[bytes], path: Path, offset: int, size: int) -> None:
    """After RecordLengthLimitExceeded at ``offset``: ChunkSizeError if the file holds that long a record."""
    f.seek(offset)
    _, length = RECORD_PREFIX.unpack(f.read(RECORD_PREFIX.size))
    if length <= size - offset - RECORD_PREFIX.size:  # longer than the file is damage, not size
        raise ChunkSizeError(f"{path}: the record at offset {offset} is {length} bytes long, over the "
                             f"{_MAX_RECORD_BYTES} bytes ({_MAX_RECORD_BYTES // _MIB} MiB) a reader may hold")


def _records(f: IO[bytes], path: Path, size: int, start: int = 0) -> Iterator[tuple[int, Any]]:
    """(offset, record) of every record from file offset ``start`` (0: the magic first), chunks not
    opened; stops quietly at damage."""
    f.seek(start)
    reader = StreamReader(f, skip_magic=start > 0, emit_chunks=True, record_size_limit=_MAX_RECORD_BYTES)
    records = iter(reader.records)
    start = start or len(MCAP_MAGIC)
    while True:
        try:
            record = next(records)
        except StopIteration:
            return
        except RecordLengthLimitExceeded:
            _refuse_long_record(f, path, start, size)
            return
        except _DAMAGE_ERRORS:
            return
        yield start, record
        start = f.tell()  # the stream reader reads no further than the record it returned


def _chunk_at(f: IO[bytes], path: Path, size: int, offset: int) -> tuple[str, int, int] | None:
    """The checked chunk record at ``offset``, or None when there is none."""
    for _, record in _records(f, path, size, offset):
        return _checked_chunk(record, f"{path}: chunk at offset {offset}") if isinstance(record, Chunk) else None
    return None


def _chunk_indexes(f: IO[bytes]) -> list[ChunkIndex]:
    try:
        summary = make_reader(f).get_summary()
    except _DAMAGE_ERRORS:
        return []  # no readable summary: the readers scan the chunk records, checked already
    return summary.chunk_indexes if summary is not None else []


def check_file_chunks(path: Path) -> None:
    """Refuse the MCAP file ``path`` (ChunkSizeError naming it and the chunk's offset) when a chunk
    in it, or its summary's index entry, declares more than MAX_CHUNK_BYTES decompressed, or a
    chunk decompresses to more than it declares.

    Run before a reader that trusts those sizes (rosbags, the ``mcap`` readers). Every chunk is
    decompressed in pieces that are dropped at once; an index entry must agree with the chunk it
    points at, which is checked too. Damage that is no size problem (a garbled record, a bad
    CRC, a truncated file) is left to the reader to report.
    """
    size = path.stat().st_size
    with path.open("rb") as f:
        checked: dict[int, tuple[str, int, int]] = {}  # chunk offset -> (compression, compressed, declared size)
        for offset, record in _records(f, path, size):
            if isinstance(record, Chunk):
                checked[offset] = _checked_chunk(record, f"{path}: chunk at offset {offset}")
            elif isinstance(record, Footer):
                break
        for index in _chunk_indexes(f):
            where = f"{path}: chunk at offset {index.chunk_start_offset} (by the summary's chunk index)"
            check_chunk_size(index.uncompressed_size, where)
            found = checked.get(index.chunk_start_offset) or _chunk_at(f, path, size, index.chunk_start_offset)
            listed = (index.compression, index.compressed_size, index.uncompressed_size)
            if found != listed:  # a reader going by the index would decompress what was not checked
                raise ChunkSizeError(f"{where}: the index says {listed[0]!r}, {listed[1]} bytes compressed, "
                                     f"{listed[2]} decompressed; the file holds "
                                     + ("no chunk record there" if found is None else
                                        f"{found[0]!r}, {found[1]} bytes compressed, {found[2]} decompressed"))
