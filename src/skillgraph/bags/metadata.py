"""The rosbag2 ``metadata.yaml`` of the recorder's bags: what it says per topic and per file, and its writer.

The document is rosbag2 metadata version 9 with ``mcap`` storage, laid out the way
``rosbags`` renders it, so ``ros2 bag info`` and ``rosbags`` read it. Times are
integer nanoseconds (the messages' log times).
"""

from __future__ import annotations

import io
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ruamel.yaml import YAML

__all__ = ["METADATA_VERSION", "FileMeta", "TopicMeta", "metadata_document", "safe_yaml", "write_metadata", "yaml_text"]

METADATA_VERSION = 9


def safe_yaml() -> YAML:
    """A safe (no arbitrary objects) YAML loader/dumper in block style, as rosbag2 writes."""
    yaml = YAML(typ="safe")
    yaml.default_flow_style = False
    return yaml


def yaml_text(obj: Any) -> str:
    """``obj`` as a block-style YAML document."""
    stream = io.StringIO()
    safe_yaml().dump(obj, stream)
    return stream.getvalue()


@dataclass
class TopicMeta:
    """What metadata.yaml (and the MCAP channel record) says about one topic."""

    name: str
    msgtype: str
    qos: Sequence[Mapping[str, Any]]  # offered QoS profiles, rosbag2 v9 form (rosbags dump_qos_v9)
    type_hash: str  # RIHS01, "" when unknown
    schema_encoding: str = "ros2msg"
    schema_text: str = ""
    count: int = 0

    def channel_metadata(self) -> dict[str, str]:
        """rosbag2's MCAP channel metadata: the offered QoS as a YAML string, and the type hash.

        rosbags and rosbag2 read the QoS back from it; the hash goes under ``topic_type_hash``,
        the key Jazzy's MCAP storage plugin writes and reads (rosbag2_storage_mcap's
        mcap_storage.cpp; the metadata.yaml field is ``type_description_hash``).
        """
        meta = {"offered_qos_profiles": yaml_text(self.qos).strip()}
        if self.type_hash:
            meta["topic_type_hash"] = self.type_hash
        return meta


@dataclass
class FileMeta:
    """One ``.mcap`` file of a bag: its name (relative to the bag), time range (ns) and message count."""

    name: str
    start_ns: int = 0
    end_ns: int = 0
    count: int = 0

    def note(self, stamp_ns: int) -> None:
        """Count one more message at log time ``stamp_ns`` (ns)."""
        if self.count == 0:
            self.start_ns = self.end_ns = stamp_ns
        else:
            self.start_ns = min(self.start_ns, stamp_ns)
            self.end_ns = max(self.end_ns, stamp_ns)
        self.count += 1


def metadata_document(files: Sequence[FileMeta], topics: Iterable[TopicMeta], custom: dict[str, str]) -> dict[str, Any]:
    """The rosbag2 metadata.yaml document (version 9, mcap storage), as rosbags renders it."""
    used = [f for f in files if f.count]
    start = min((f.start_ns for f in used), default=0)
    end = max((f.end_ns for f in used), default=0)
    return {
        "rosbag2_bagfile_information": {
            "version": METADATA_VERSION,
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
            "custom_data": dict(custom),  # a mapping, even empty: rosbag2 refuses null ("bad conversion")
            "ros_distro": "jazzy",
        }
    }


def write_metadata(bag_dir: Path, files: Sequence[FileMeta], topics: Iterable[TopicMeta],
                   custom: dict[str, str]) -> None:
    """Write ``bag_dir/metadata.yaml`` for ``files`` and ``topics`` (see :func:`metadata_document`)."""
    # Atomic: a reader (or a kill) never sees half a metadata.yaml.
    tmp = bag_dir / "metadata.yaml.tmp"
    tmp.write_text(yaml_text(metadata_document(files, topics, custom)), encoding="utf-8")
    tmp.replace(bag_dir / "metadata.yaml")
