"""The recorder's rosbag2 (MCAP) bag writer, whose bag may span several files -- no ROS used here.

:class:`SplitBagWriter` writes raw CDR messages into a rosbag2 bag directory --
``metadata.yaml`` plus ``<name>_0.mcap``, ``<name>_1.mcap``, ... as ``ros2 bag record``
names them -- with ``ros2msg`` schemas and each topic's offered QoS, so ``ros2 bag
info``, Foxglove, the ``mcap`` CLI and ``rosbags`` read it. The recorder node
(``ros_nodes.recorder``) feeds it; nothing here needs rclpy.

* Files: ``max_file_bytes`` / ``max_file_duration_ns`` start a new ``.mcap``; each file
  is a complete MCAP (summary + index) and ``metadata.yaml``
  (:mod:`skillgraph.bags.metadata`) lists them all.
* Records: written by :class:`skillgraph.bags.mcap_records.McapFile` (one ``struct``
  pack per message, not the ``mcap`` library's writer; the reason is there).
* Crash safety: chunks (``chunk_bytes``) are handed to the OS unbuffered as soon as
  they are full, and :meth:`SplitBagWriter.flush` finishes the chunk in progress (the
  recorder calls it every ``flush_period_s``); a SIGKILLed writer loses at most the
  chunk in progress, and :func:`skillgraph.bags.reindex.reindex_bag` rebuilds a
  readable bag from the rest. (Handed to the OS means it survives a killed process,
  not a power cut.)
"""

from __future__ import annotations

import shutil
from collections.abc import Sequence
from pathlib import Path

from mcap.records import Channel, Schema
from rosbags.interfaces import Qos
from rosbags.rosbag2.metadata import dump_qos_v9
from rosbags.typesys import TypesysError

from skillgraph.bags.mcap_records import CUSTOM_DATA_METADATA_NAME, LIBRARY, MAX_CHUNK_BYTES, AppendFile, McapFile
from skillgraph.bags.metadata import FileMeta, TopicMeta, write_metadata
from skillgraph.bags.typestore import typestore
from skillgraph.errors import BagError, OutputExistsError

__all__ = ["MAX_CHUNK_TARGET_BYTES", "SplitBagWriter"]

# The largest chunk_bytes: a chunk is written once it reaches chunk_bytes, so it also holds the
# message that filled it, and the readers refuse a chunk over MAX_CHUNK_BYTES.
MAX_CHUNK_TARGET_BYTES = MAX_CHUNK_BYTES // 4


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
        if chunk_bytes > MAX_CHUNK_TARGET_BYTES:
            raise ValueError(f"chunk_bytes must be at most {MAX_CHUNK_TARGET_BYTES} (readers refuse chunks over "
                             f"{MAX_CHUNK_BYTES} bytes), got {chunk_bytes}")
        self._path = Path(path)
        self._max_bytes = int(max_file_bytes)
        self._max_ns = int(max_file_duration_ns)
        self._chunk_limit = int(chunk_bytes)
        self._compression = "zstd" if compress else ""
        self._overwrite = bool(overwrite)
        self._topics: dict[str, TopicMeta] = {}
        self._channel_ids: dict[str, int] = {}  # topic -> channel id (the same in every file)
        self._topic_of: dict[int, TopicMeta] = {}
        self._schema_ids: dict[str, int] = {}  # msgtype -> schema id
        self._files: list[FileMeta] = []
        self._custom: dict[str, str] = {}
        self._out: AppendFile | None = None
        self._mcap: McapFile | None = None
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
        meta = FileMeta(f"{self._path.name}_{len(self._files)}.mcap")
        try:
            self._out = AppendFile(self._path / meta.name)
        except OSError as exc:
            raise BagError(f"cannot create {self._path / meta.name}: {exc}") from exc
        self._mcap = McapFile(self._out, compression=self._compression, library=LIBRARY,
                               chunk_bytes=self._chunk_limit)
        self._files.append(meta)
        self._file_first_ns = None
        written: set[int] = set()
        for topic in self._topics.values():  # every file is complete on its own
            sid = self._schema_ids[topic.msgtype]
            self._register(topic, sid not in written)
            written.add(sid)
        if self._custom:
            self._mcap.add_metadata(CUSTOM_DATA_METADATA_NAME, self._custom)

    def _register(self, topic: TopicMeta, with_schema: bool) -> None:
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

    def _note_chunk(self, counts: dict[int, int], mcap: McapFile) -> None:
        # Per-topic and per-file counts advance when a chunk is written (durable_counts).
        for cid, n in counts.items():
            self._topic_of[cid].count += n
        f = self._files[-1]
        f.count, f.start_ns, f.end_ns = mcap.message_count, mcap.start_ns, mcap.end_ns

    def _rotate(self) -> None:
        self._finish_file()
        # The finished files are complete: list them now, so a later kill keeps them readable.
        write_metadata(self._path, self._files, self._topics.values(), self._custom)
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
            write_metadata(self._path, self._files, self._topics.values(), self._custom)

    # ---- writing

    def set_metadata(self, key: str, value: str) -> None:
        """``key: value`` in metadata.yaml's custom_data."""
        if not isinstance(key, str) or not key or not isinstance(value, str):
            raise ValueError(f"custom_data needs a non-empty str key and a str value, got {key!r}: {value!r}")
        self._custom[key] = value
        if self._mcap is not None:  # into the file now: reindex recovers it after a kill
            self._mcap.add_metadata(CUSTOM_DATA_METADATA_NAME, {key: value})

    def add_topic(self, topic: str, msgtype: str, offered_qos: Sequence[Qos] = ()) -> None:
        """Register ``topic`` of type ``msgtype`` ('pkg/msg/Name') with its publishers' QoS."""
        if self._mcap is None:
            raise BagError(f"bag {self._path} is not open")
        if topic in self._topics:
            raise BagError(f"bag {self._path}: topic {topic} is already registered")
        store = typestore()
        try:
            text, _ = store.generate_msgdef(msgtype, ros_version=2)
            type_hash = store.hash_rihs01(msgtype)
        except (TypesysError, KeyError) as exc:
            raise BagError(f"bag {self._path}: type {msgtype!r} of {topic} is not in the Jazzy typestore: "
                           f"{exc}") from exc
        meta = TopicMeta(topic, msgtype, dump_qos_v9(list(offered_qos)), type_hash, "ros2msg", text)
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
