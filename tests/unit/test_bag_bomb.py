"""Decompression bombs: an MCAP chunk that declares, or decompresses to, far more than any writer
of ours makes (a few KB of zstd can hold 2 GiB of zeros) is refused by file name by
``skillgraph-bag info`` and skipped and counted by ``skillgraph-reindex``, both in bounded memory.

The commands run as child processes; the peak RSS of each is that one child's, from ``wait4`` in a
small wrapper process.
"""

from __future__ import annotations

import dataclasses
import functools
import subprocess
import sys
import tempfile
import zlib
from pathlib import Path

import lz4.frame
import pytest
import zstandard
from mcap.data_stream import RecordBuilder
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, ChunkIndex, DataEnd, Footer, Header, Message, MessageIndex, Schema, Statistics

from msgs_py import convert as cv
from msgs_py import topics as T
from msgs_py.qos import offered_qos
from skillgraph.bags.mcap_records import MAX_CHUNK_BYTES, MCAP_MAGIC, MCAP_PROFILE, check_file_chunks, decompress_chunk
from skillgraph.bags.rosbag import read_bag
from skillgraph.bags.split import SplitBagWriter
from skillgraph.errors import BagError, ChunkSizeError

BOMB_B = 2 * 2**30  # what the bomb chunk decompresses to: 2 GiB of zeros
PEAK_RSS_LIMIT_KB = 512 * 1024  # each command must stay under this on a bomb
GOOD_MESSAGES = 3  # in the valid chunk ahead of the bomb
_PIECE = bytes(2**20)


def _script(name: str) -> str:
    return str(Path(sys.executable).parent / name)


# Runs the command given after the result file and writes "exit code, peak RSS in KiB" of that
# child into it. A child's ru_maxrss starts at the RSS of the process that forked it (Linux keeps
# the high-water mark across exec), so the fork comes from this small process, not from pytest.
_MEASURE = """
import os, subprocess, sys, threading
child = subprocess.Popen(sys.argv[2:])
timer = threading.Timer(100, child.kill)  # a hung command fails the test and is not left running
timer.start()
_, status, usage = os.wait4(child.pid, 0)
timer.cancel()
child.returncode = os.waitstatus_to_exitcode(status)
with open(sys.argv[1], "w") as f:
    f.write(f"{child.returncode} {usage.ru_maxrss}")
"""


def _run_measured(name: str, *args: str) -> tuple[int, str, str, int]:
    """Run console script ``name``: its exit code, stdout, stderr and peak RSS in KiB (that child's only)."""
    with tempfile.TemporaryDirectory() as tmp:
        result = Path(tmp) / "result"
        res = subprocess.run([sys.executable, "-c", _MEASURE, str(result), _script(name), *args],
                             capture_output=True, text=True, timeout=120)
        assert res.returncode == 0 and result.exists(), res.stderr
        rc, peak_kb = (int(x) for x in result.read_text().split())
    return rc, res.stdout, res.stderr, peak_kb


@functools.cache
def _compressed_zeros(compression: str, size_b: int) -> bytes:
    """``size_b`` zero bytes as one zstd or lz4 frame, compressed piece by piece (never all in memory)."""
    pieces = [_PIECE] * (size_b // len(_PIECE)) + [bytes(size_b % len(_PIECE))]
    out = bytearray()
    if compression == "zstd":
        comp = zstandard.ZstdCompressor().compressobj()
        for piece in pieces:
            out += comp.compress(piece)
        return bytes(out + comp.flush())
    lz4_comp = lz4.frame.LZ4FrameCompressor()
    out += lz4_comp.begin()
    for piece in pieces:
        out += lz4_comp.compress(piece)
    return bytes(out + lz4_comp.flush())


def _good_chunk(channel_id: int) -> Chunk:
    """A valid zstd chunk of GOOD_MESSAGES /ee_pose messages at 1, 2, 3 ms."""
    builder = RecordBuilder()
    for i in range(GOOD_MESSAGES):
        ns = 1_000_000 * (i + 1)
        pose = cv.pose_to_msg([0.3, 0.0, 0.5 + 0.01 * i], [0.0, 0.0, 0.0, 1.0], ns)
        Message(channel_id=channel_id, sequence=i, log_time=ns, publish_time=ns, data=cv.to_cdr(pose)).write(builder)
    records = bytes(builder.end())
    return Chunk(compression="zstd", data=zstandard.compress(records), message_start_time=1_000_000,
                 message_end_time=1_000_000 * GOOD_MESSAGES, uncompressed_size=len(records),
                 uncompressed_crc=zlib.crc32(records))


def _bomb_chunk(compression: str, declared_b: int, actual_b: int) -> Chunk:
    """A chunk whose data decompresses to ``actual_b`` zeros and which says it holds ``declared_b`` bytes."""
    ns = 1_000_000 * (GOOD_MESSAGES + 1)
    return Chunk(compression=compression, data=_compressed_zeros(compression, actual_b), message_start_time=ns,
                 message_end_time=ns, uncompressed_size=declared_b, uncompressed_crc=0)


def _mcap_file(schema: Schema, channel: Channel, chunks: list[Chunk], *, complete: bool,
               index_lies: dict[str, int] | None = None) -> bytes:
    """An MCAP file of ``chunks``, each with its message index (one message), and with complete=True
    the summary (schema, channel, statistics, chunk indexes) and footer; without, cut after the last
    chunk as a killed recorder leaves it. ``index_lies``: fields the last chunk's index entry gets
    instead of the true ones."""
    b = RecordBuilder()
    at = len(MCAP_MAGIC)  # file offset of the builder's first byte
    Header(profile=MCAP_PROFILE, library="skillgraph bomb test").write(b)
    schema.write(b)
    channel.write(b)
    indexes = []
    for chunk in chunks:
        start = at + b.count
        chunk.write(b)
        index_at = at + b.count
        MessageIndex(channel_id=channel.id, records=[(chunk.message_start_time, 0)]).write(b)
        indexes.append(ChunkIndex(
            message_start_time=chunk.message_start_time, message_end_time=chunk.message_end_time,
            chunk_start_offset=start, chunk_length=index_at - start, message_index_offsets={channel.id: index_at},
            message_index_length=at + b.count - index_at, compression=chunk.compression,
            compressed_size=len(chunk.data), uncompressed_size=chunk.uncompressed_size))
    indexes[-1] = dataclasses.replace(indexes[-1], **(index_lies or {}))
    if not complete:
        return MCAP_MAGIC + bytes(b.end())
    DataEnd(data_section_crc=0).write(b)
    summary_start = at + b.count
    schema.write(b)
    channel.write(b)
    Statistics(message_count=GOOD_MESSAGES + 1, schema_count=1, channel_count=1, attachment_count=0,
               metadata_count=0, chunk_count=len(chunks), message_start_time=chunks[0].message_start_time,
               message_end_time=chunks[-1].message_end_time,
               channel_message_counts={channel.id: GOOD_MESSAGES + 1}).write(b)
    for index in indexes:
        index.write(b)
    Footer(summary_start=summary_start, summary_offset_start=0, summary_crc=0).write(b)
    return MCAP_MAGIC + bytes(b.end()) + MCAP_MAGIC


def _bomb_bag(tmp_path: Path, compression: str, declared_b: int, actual_b: int = BOMB_B, *,
              complete: bool = True, index_lies: dict[str, int] | None = None) -> Path:
    """A bag written by the recorder's writer (metadata.yaml, schema, channel), whose one file is
    then replaced by: a valid chunk of GOOD_MESSAGES messages, then the bomb chunk."""
    bag = tmp_path / "bomb"
    with SplitBagWriter(bag, compress=True) as w:
        w.add_topic(T.EE_POSE, T.TOPIC_TYPES[T.EE_POSE], offered_qos(T.EE_POSE))
    (path,) = bag.glob("*.mcap")
    with path.open("rb") as f:
        summary = make_reader(f).get_summary()
    (channel,) = summary.channels.values()
    schema = summary.schemas[channel.schema_id]
    chunks = [_good_chunk(channel.id), _bomb_chunk(compression, declared_b, actual_b)]
    path.write_bytes(_mcap_file(schema, channel, chunks, complete=complete, index_lies=index_lies))
    return bag


def _assert_one_line_error(rc: int, err: str, bag: Path, *words: str) -> None:
    assert rc != 0
    assert "Traceback" not in err, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert str(bag / "bomb_0.mcap") in lines[0], err
    for word in words:
        assert word in lines[0], err


# --------------------------------------------------------------------------- the checks on their own


@pytest.mark.parametrize("compression", ["zstd", "lz4"])
def test_decompress_chunk_stops_at_the_declared_size_and_the_cap(compression: str) -> None:
    where = "f.mcap: chunk at offset 9"
    honest = _bomb_chunk(compression, 4096, 4096)
    assert decompress_chunk(honest, where) == bytes(4096)
    with pytest.raises(ChunkSizeError, match=r"^f\.mcap: chunk at offset 9 declares 2147483648 bytes decompressed, "
                                             r"over the cap of 67108864 bytes \(64 MiB\)"):
        decompress_chunk(_bomb_chunk(compression, BOMB_B, BOMB_B), where)  # refused before decompressing
    with pytest.raises(ChunkSizeError, match=r"^f\.mcap: .* decompresses to more than the 4096 bytes it declares"):
        decompress_chunk(_bomb_chunk(compression, 4096, BOMB_B), where)  # stopped after the first piece
    with pytest.raises(BagError, match=r"^f\.mcap: .* decompresses to 4096 bytes, not the 8192 bytes it declares"):
        decompress_chunk(_bomb_chunk(compression, 8192, 4096), where)
    with pytest.raises(BagError, match=r"^f\.mcap: .* does not decompress"):
        decompress_chunk(Chunk(compression, b"garbage!garbage!", 0, 0, 0, 100), where)


def test_the_cap_is_far_above_what_the_recorder_writes() -> None:
    # The recorder's chunks are chunk_size_kb (768 KiB by default) plus the message that filled it.
    assert MAX_CHUNK_BYTES >= 64 * 768 * 1024
    with pytest.raises(ValueError, match="chunk_bytes"):
        SplitBagWriter("unused", chunk_bytes=MAX_CHUNK_BYTES)


def test_check_file_chunks_passes_a_recorded_file_and_names_a_bomb(tmp_path: Path) -> None:
    with SplitBagWriter(tmp_path / "ok", chunk_bytes=4096, compress=True) as w:
        w.add_topic(T.EE_POSE, T.TOPIC_TYPES[T.EE_POSE], offered_qos(T.EE_POSE))
        for i in range(200):
            w.write(T.EE_POSE, i + 1, cv.to_cdr(cv.pose_to_msg([0.3, 0.0, 0.5], [0.0, 0.0, 0.0, 1.0], i + 1)))
    check_file_chunks(tmp_path / "ok" / "ok_0.mcap")
    bag = _bomb_bag(tmp_path, "zstd", 4096)
    with pytest.raises(ChunkSizeError, match="bomb_0.mcap"):
        check_file_chunks(bag / "bomb_0.mcap")
    with pytest.raises(BagError, match=r"bomb_0\.mcap: chunk at offset \d+ decompresses to more than"):
        read_bag(bag)  # the project's readers check first


@pytest.mark.parametrize(("lie", "message"), [
    ({"uncompressed_size": BOMB_B}, r"\(by the summary's chunk index\) declares 2147483648 bytes decompressed"),
    ({"compressed_size": 10**6}, r"the index says 'zstd', 1000000 bytes compressed, 4096 decompressed; the file "
                                 r"holds 'zstd', \d+ bytes compressed, 4096 decompressed"),
    ({"chunk_start_offset": 20}, "no chunk record there"),
])
def test_a_chunk_index_entry_must_agree_with_its_chunk(tmp_path: Path, lie: dict[str, int], message: str) -> None:
    # rosbags reads a chunk by its index entry's offset and sizes, not by the chunk record's.
    bag = _bomb_bag(tmp_path, "zstd", 4096, 4096, index_lies=lie)
    with pytest.raises(ChunkSizeError, match=r"bomb_0\.mcap: chunk at offset \d+ .*" + message):
        check_file_chunks(bag / "bomb_0.mcap")


def test_a_record_longer_than_a_reader_may_hold_is_refused_and_a_garbled_length_is_not(tmp_path: Path) -> None:
    path = tmp_path / "long.mcap"
    header = RecordBuilder()
    Header(profile=MCAP_PROFILE, library="skillgraph bomb test").write(header)
    head = MCAP_MAGIC + bytes(header.end())
    long_b = 2 * MAX_CHUNK_BYTES + 1
    path.write_bytes(head + bytes([0x06]) + long_b.to_bytes(8, "little"))  # a chunk record this long ...
    with path.open("r+b") as f:
        f.truncate(len(head) + 9 + long_b)  # ... that the file holds (sparse: no disk used)
    with pytest.raises(ChunkSizeError, match=rf"long\.mcap: the record at offset {len(head)} is {long_b} bytes long"):
        check_file_chunks(path)
    with path.open("r+b") as f:
        f.truncate(len(head) + 9 + 1000)  # the same length in a file far shorter: damage, the reader's to report
    check_file_chunks(path)


# --------------------------------------------------------------------------- the commands, in bounded memory


@pytest.mark.parametrize("compression", ["zstd", "lz4"])
@pytest.mark.parametrize("declared", ["huge", "lying"])
def test_bag_info_refuses_a_bomb_by_file_name_in_bounded_memory(tmp_path: Path, compression: str,
                                                                declared: str) -> None:
    # "huge": the chunk says what it holds (2 GiB); "lying": it says 4 KiB and still holds 2 GiB.
    bag = _bomb_bag(tmp_path, compression, BOMB_B if declared == "huge" else 4096)
    rc, out, err, peak_kb = _run_measured("skillgraph-bag", "info", str(bag))
    _assert_one_line_error(rc, err, bag, "over the cap of 67108864 bytes" if declared == "huge"
                           else "decompresses to more than the 4096 bytes it declares")
    assert rc == 2 and not out
    assert peak_kb < PEAK_RSS_LIMIT_KB, f"peak RSS {peak_kb} KiB"


@pytest.mark.parametrize("complete", [True, False], ids=["complete", "killed"])
@pytest.mark.parametrize("declared", ["huge", "lying"])
def test_reindex_skips_and_counts_a_bomb_chunk_in_bounded_memory(tmp_path: Path, complete: bool,
                                                                 declared: str) -> None:
    bag = _bomb_bag(tmp_path, "zstd", BOMB_B if declared == "huge" else 4096, complete=complete)
    rc, out, err, peak_kb = _run_measured("skillgraph-reindex", str(bag))
    assert rc == 0, err
    assert "Traceback" not in err and not err, err
    (line,) = [x for x in out.splitlines() if "bomb_0.mcap:" in x]
    assert f"recovered, {GOOD_MESSAGES} messages" in line, out
    assert f"1 chunks over the {MAX_CHUNK_BYTES >> 20} MiB size cap skipped" in line, out
    assert peak_kb < PEAK_RSS_LIMIT_KB, f"peak RSS {peak_kb} KiB"
    assert (bag / "bomb_0.mcap.broken").exists()  # the original is kept
    # What is left is the valid chunk, and every reader takes it.
    assert len(read_bag(bag)[T.EE_POSE]) == GOOD_MESSAGES
    rc, out, err, _ = _run_measured("skillgraph-bag", "info", str(bag))
    assert rc == 0 and f"messages:  {GOOD_MESSAGES}" in out, (out, err)


def test_tf_and_the_player_refuse_a_bomb_before_rosbags_opens_it(tmp_path: Path) -> None:
    from ros_nodes.player import Player
    from skillgraph.bags.tf import add_tf
    from skillgraph.errors import ChunkSizeError

    bag = _bomb_bag(tmp_path, "zstd", BOMB_B)
    with pytest.raises(ChunkSizeError, match="over the cap"):
        add_tf(bag, tmp_path / "with_tf")
    with pytest.raises(ChunkSizeError, match="over the cap"):
        Player._open(bag)
    assert not (tmp_path / "with_tf").exists()
