"""ROS-free rosbag2 (MCAP) writing and reading, on ``rosbags`` only (no rclpy).

Bags are rosbag2 directories (``metadata.yaml`` + one ``.mcap``) with ROS 2 CDR
payloads and embedded ``ros2msg`` schemas, so ``ros2 bag info``, Foxglove, the
``mcap`` CLI and ``rosbags`` all read them.

* :class:`BagWriter` writes already-serialised CDR bytes (no decode/encode on the
  hot path) and always leaves a complete, indexed bag when its ``with`` block ends,
  even through an exception or KeyboardInterrupt.
* :func:`read_bag` deserialises with the types embedded in the bag and returns
  ``rosbags`` message dataclasses (numeric arrays come back as numpy arrays).
* :func:`rgb8_image` turns an image message read back into a numpy array.
* :func:`check_bag_chunks` refuses a bag with a chunk over the size cap (a decompression
  bomb) before rosbags decompresses it whole; :func:`read_bag` calls it first.

Demonstrations as numpy arrays (``read_demo``) are :mod:`skillgraph.bags.demo`; the
recorder's multi-file writer is :mod:`skillgraph.bags.split`.

Stamps are integer nanoseconds of simulated time: the bag's log time of each
message, which the recorder sets to the sim time of the sample.
"""

from __future__ import annotations

import logging
import shutil
import struct
from collections.abc import Iterable, Sequence
from pathlib import Path, PurePath
from types import TracebackType
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.rosbag2 import ReaderError, StoragePlugin, Writer, WriterError
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode
from rosbags.serde import SerdeError
from rosbags.typesys import TypesysError
from ruamel.yaml import YAML
from ruamel.yaml.error import YAMLError

from skillgraph.bags.mcap_records import check_file_chunks
from skillgraph.bags.typestore import typestore
from skillgraph.errors import BagError, OutputExistsError
from skillgraph.wire import topics as tn

if TYPE_CHECKING:
    from rosbags.interfaces import Connection, Qos

__all__ = [
    "BagWriter",
    "bag_custom_data",
    "check_bag_chunks",
    "read_bag",
    "read_bag_and_custom_data",
    "rgb8_image",
]

logger = logging.getLogger(__name__)

# Every way a damaged bag surfaces from rosbags: its own errors, plus the low-level ones
# its MCAP parser lets through on truncated or garbled records.
_READ_ERRORS: tuple[type[BaseException], ...] = (
    AnyReaderError,
    ReaderError,
    SerdeError,
    TypesysError,
    OSError,
    EOFError,
    struct.error,
    KeyError,
    ValueError,
    IndexError,
    TypeError,
    AttributeError,
    UnicodeDecodeError,
)
# ... and a metadata.yaml that is not YAML.
_YAML_READ_ERRORS: tuple[type[BaseException], ...] = (YAMLError, *_READ_ERRORS)


def _looks_like_bag(path: Path) -> bool:
    return path.is_dir() and ((path / "metadata.yaml").exists() or any(path.glob("*.mcap")))


# --------------------------------------------------------------------------- writing


class BagWriter:
    """Write serialised CDR messages to a new rosbag2 MCAP bag (metadata version 9).

    Use as a context manager::

        with BagWriter(path) as bag:
            bag.add_topic("/ee_pose", "geometry_msgs/msg/PoseStamped", offered_qos=...)
            bag.write("/ee_pose", stamp_ns, cdr_bytes)

    ``path`` is the bag directory; it must not exist unless ``overwrite=True``, and then
    only an existing *bag* directory (one with ``metadata.yaml`` or ``*.mcap``) or an
    empty directory is removed -- anything else is refused rather than deleted.
    """

    def __init__(self, path: str | Path, *, overwrite: bool = False, compress: bool = False) -> None:
        self._path = Path(path)
        self._overwrite = bool(overwrite)
        # zstd-compressed MCAP chunks ("storage" compression): ros2 bag, Foxglove, rosbags
        # and the mcap reader all read them; demonstrations shrink about 4x.
        self._compress = bool(compress)
        self._writer: Writer | None = None
        self._closed = False
        self._connections: dict[str, Connection] = {}
        self._counts: dict[str, int] = {}
        self._custom: dict[str, str] = {}

    @property
    def path(self) -> Path:
        """The bag directory."""
        return self._path

    @property
    def counts(self) -> dict[str, int]:
        """Messages written so far, per topic (a copy)."""
        return dict(self._counts)

    @property
    def topics(self) -> dict[str, str]:
        """Registered topics and their message types."""
        return {t: c.msgtype for t, c in self._connections.items()}

    def _prepare_path(self) -> None:
        p = self._path
        if not p.exists() and not p.is_symlink():
            return
        if not self._overwrite:
            raise OutputExistsError(f"bag output {p} exists; pass overwrite=True to replace it")
        if p.is_symlink() or not p.is_dir():
            raise OutputExistsError(f"bag output {p} exists and is not a directory (or is a symlink); "
                                    "refusing to replace it")
        if _looks_like_bag(p):
            logger.info("overwriting existing bag %s", p)
            shutil.rmtree(p)
        elif not any(p.iterdir()):
            p.rmdir()  # an empty directory holds nothing to lose
        else:
            raise OutputExistsError(
                f"bag output {p} exists but does not look like a bag (no metadata.yaml or *.mcap); "
                "refusing to delete it even with overwrite=True"
            )

    def open(self) -> BagWriter:
        """Create the bag directory and start the MCAP file; returns self."""
        if self._writer is not None or self._closed:
            raise BagError(f"bag {self._path} was already opened")
        self._prepare_path()
        try:
            writer = Writer(self._path, version=9, storage_plugin=StoragePlugin.MCAP)
            if self._compress:
                writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
            writer.open()
        except (WriterError, OSError) as exc:
            raise BagError(f"cannot create bag {self._path}: {exc}") from exc
        self._writer = writer
        return self

    def _require_open(self) -> Writer:
        if self._writer is None:
            state = "closed" if self._closed else "not open"
            raise BagError(f"bag {self._path} is {state}")
        return self._writer

    def add_topic(self, topic: str, msgtype: str, offered_qos: Sequence[Qos] = ()) -> None:
        """Register a topic of ROS 2 type ``msgtype`` ('pkg/msg/Name').

        The ``ros2msg`` schema and RIHS01 hash come from the Jazzy typestore.
        ``offered_qos`` is a sequence of ``rosbags.interfaces.Qos`` (what
        ``msgs_py.qos.offered_qos`` returns); empty records no QoS.
        """
        writer = self._require_open()
        if topic in self._connections:
            raise BagError(f"bag {self._path}: topic {topic} is already registered")
        try:
            conn = writer.add_connection(
                topic,
                msgtype,
                typestore=typestore(),
                offered_qos_profiles=list(offered_qos),
            )
        except (WriterError, TypesysError, KeyError) as exc:
            raise BagError(f"bag {self._path}: cannot add topic {topic} of type {msgtype!r}: {exc}") from exc
        self._connections[topic] = conn
        self._counts[topic] = 0

    def write(self, topic: str, stamp_ns: int, data: bytes | bytearray | memoryview) -> None:
        """Append one serialised (CDR) message on ``topic`` at log time ``stamp_ns`` (ns)."""
        writer = self._require_open()
        conn = self._connections.get(topic)
        if conn is None:
            raise BagError(f"bag {self._path}: topic {topic} was not registered with add_topic")
        if isinstance(stamp_ns, bool) or not isinstance(stamp_ns, (int, np.integer)) or stamp_ns < 0:
            raise ValueError(f"stamp_ns must be a non-negative integer (ns), got {stamp_ns!r}")
        if not isinstance(data, (bytes, bytearray, memoryview)):
            raise TypeError(f"data must be serialised bytes, got {type(data).__name__}")
        # rosbags annotates bytes | memoryview, but compresses and writes any buffer (bytearray too)
        writer.write(conn, int(stamp_ns), data)  # type: ignore[arg-type]
        self._counts[topic] += 1

    def set_metadata(self, key: str, value: str) -> None:
        """Store ``key: value`` in ``custom_data`` of metadata.yaml (written on close)."""
        if not isinstance(key, str) or not key:
            raise ValueError(f"custom_data key must be a non-empty string, got {key!r}")
        if not isinstance(value, str):
            raise TypeError(f"custom_data value for {key!r} must be a str, got {type(value).__name__}")
        self._custom[key] = value

    def close(self) -> None:
        """Finish the MCAP (summary, index) and write metadata.yaml. Idempotent."""
        writer, self._writer = self._writer, None
        if writer is None:
            return
        self._closed = True
        # Never an empty custom_data: rosbags writes that as `null`, which rosbag2 refuses.
        for key, value in (self._custom or {"skillgraph.writer": "skillgraph BagWriter"}).items():
            writer.set_custom_data(key, value)
        try:
            writer.close()
        except BaseException:
            # Release the file handle at least; the bag is then incomplete.
            try:
                writer.abort()
            except Exception:  # noqa: BLE001 - the original error matters more
                logger.exception("aborting bag %s failed", self._path)
            raise
        logger.debug("closed bag %s: %s", self._path, self._counts)

    def __enter__(self) -> BagWriter:
        return self.open()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> Literal[False]:
        if exc_type is None:
            self.close()
            return False
        # Unlike rosbags' own Writer (which aborts), finish the bag: a recorder stopped
        # by an error or Ctrl-C must still leave a complete, readable bag.
        try:
            self.close()
        except Exception:  # noqa: BLE001 - never mask the exception that got us here
            logger.exception("closing bag %s after %s failed", self._path, exc_type.__name__)
        return False


# --------------------------------------------------------------------------- reading


def _check_bag_dir(path: Path) -> None:
    if not path.exists():
        raise BagError(f"bag {path} does not exist")
    if not path.is_dir():
        raise BagError(f"bag {path} is not a directory (a rosbag2 bag is a directory)")
    if not (path / "metadata.yaml").is_file():
        raise BagError(f"bag {path} has no metadata.yaml (an interrupted recording? recover it with "
                       f"skillgraph-reindex {path})")


def _deserialize(reader: AnyReader, raw: bytes, msgtype: str) -> Any:
    """Deserialise one CDR message, tolerating junk after its end.

    rosbags refuses messages with more than 3 bytes past the last field, but
    ``rclpy.serialization.serialize_message`` (rmw_serialize) emits its *estimated*
    size, e.g. 8 extra bytes for a JointState with empty velocity/effort; Fast CDR and
    every ROS reader ignore them, so bags written that way by other tools must read too.
    """
    try:
        return reader.deserialize(raw, msgtype)
    except AnyReaderError as exc:
        if len(raw) < 4 or bytes(raw[:2]) not in {b"\x00\x00", b"\x00\x01"}:
            raise
        msgdef = reader.typestore.get_msgdef(msgtype)
        func = msgdef.deserialize_cdr_le if raw[1] else msgdef.deserialize_cdr_be
        try:
            msg, _ = func(raw[4:], 0, msgdef.cls, reader.typestore)
        except Exception:  # noqa: BLE001 - really malformed: report rosbags' own error
            raise exc from None
        return msg


def _custom_from_metadata(p: Path) -> dict[str, str]:
    # Parsed here rather than taken from the rosbags reader: where rosbags keeps it
    # (``Reader.storage.metadata.custom`` in 0.11) is internal and moved between versions.
    meta = p / "metadata.yaml"
    try:
        doc = YAML(typ="safe").load(meta.read_text(encoding="utf-8"))
        info = doc["rosbag2_bagfile_information"]
        custom = info.get("custom_data") or {}
        if not isinstance(custom, dict):
            raise TypeError(f"custom_data is a {type(custom).__name__}, not a mapping")
    except _YAML_READ_ERRORS as exc:
        raise BagError(f"bag {p}: cannot read custom_data from {meta}: {type(exc).__name__}: {exc}") from exc
    return {str(k): str(v) for k, v in custom.items()}


def _listed_files(p: Path) -> list[Path]:
    # The files rosbags opens: metadata.yaml's relative_file_paths, by name, inside the bag.
    try:
        doc = YAML(typ="safe").load((p / "metadata.yaml").read_text(encoding="utf-8"))
        return [p / PurePath(str(name)).name for name in doc["rosbag2_bagfile_information"]["relative_file_paths"]]
    except _YAML_READ_ERRORS:
        return []  # the reader reports a damaged metadata.yaml itself


def check_bag_chunks(path: str | Path) -> None:
    """Refuse the bag at ``path`` (ChunkSizeError, a BagError naming the file and chunk) when a
    chunk of one of its files declares, or decompresses to, more than
    :data:`~skillgraph.bags.mcap_records.MAX_CHUNK_BYTES`, or more than it declares.

    rosbags decompresses a chunk whole before it compares the size (64 KB of zstd can hold
    2 GiB): call this before handing a bag to it. Every chunk is decompressed once, in pieces.
    """
    p = Path(path)
    for f in _listed_files(p):
        if f.is_file():
            check_file_chunks(f)


def read_bag_and_custom_data(
    path: str | Path, topics: Iterable[str] | None = None
) -> tuple[dict[str, list[tuple[int, Any]]], dict[str, str]]:
    """:func:`read_bag` and :func:`bag_custom_data` of one bag, in one call.

    Returns (messages per topic as (log time ns, rosbags message) in time order, custom
    data). Raises BagError naming the bag as :func:`read_bag` does.
    """
    p = Path(path)
    _check_bag_dir(p)
    wanted = None if topics is None else set(topics)
    out: dict[str, list[tuple[int, Any]]] = {}
    try:
        check_bag_chunks(p)
        with AnyReader([p]) as reader:
            conns = [c for c in reader.connections if wanted is None or c.topic in wanted]
            for c in conns:
                out.setdefault(c.topic, [])
            # messages(connections=[]) means "all"; an empty selection must read nothing.
            if conns:
                for conn, stamp, raw in reader.messages(connections=conns):
                    out[conn.topic].append((int(stamp), _deserialize(reader, raw, conn.msgtype)))
    except BagError:
        raise
    except _READ_ERRORS as exc:
        raise BagError(f"cannot read bag {p}: {type(exc).__name__}: {exc}") from exc
    return out, _custom_from_metadata(p)


def read_bag(path: str | Path, topics: Iterable[str] | None = None) -> dict[str, list[tuple[int, Any]]]:
    """All messages of a bag, per topic, as (log time ns, rosbags message) in time order.

    ``topics`` restricts the result to those topics; a requested topic that the bag
    lacks is simply absent from the result. Raises BagError naming the bag when it is
    missing, has no or corrupt metadata.yaml, or its MCAP is truncated/corrupt, and
    naming the file when a chunk is over the size cap (:func:`check_bag_chunks`).
    """
    return read_bag_and_custom_data(path, topics)[0]


def bag_custom_data(path: str | Path) -> dict[str, str]:
    """The ``custom_data`` map of a bag's metadata.yaml ({} when there is none)."""
    p = Path(path)
    _check_bag_dir(p)
    return _custom_from_metadata(p)


def rgb8_image(bag: Path, index: int, msg: Any, topic: str = tn.GRIPPER_IMAGE) -> np.ndarray:
    """The pixels of a ``sensor_msgs/msg/Image`` as read by :func:`read_bag`: (H, W, 3) uint8, RGB.

    Row padding (``step`` > 3 W) is dropped. ``bag``, ``topic`` and ``index`` (the
    message's position on the topic) only name the message in the BagError raised when
    it is not a valid ``rgb8`` image.
    """
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    data = np.asarray(msg.data, dtype=np.uint8)
    if msg.encoding != "rgb8" or step < 3 * w or data.size != h * step:
        raise BagError(
            f"bag {bag}: {topic} message {index} is not a valid rgb8 image "
            f"(encoding={msg.encoding!r}, {h}x{w}, step={step}, {data.size} bytes)"
        )
    return data.reshape(h, step)[:, : 3 * w].reshape(h, w, 3)
