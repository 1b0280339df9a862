"""The recorder's statistics (``/recorder/stats``, skillgraph_interfaces/RecorderStats).

The recorder keeps them as the dict it also saves as ``stats.json``
(``skillgraph.bags.recording.RecordingTable.stats``: bag, files, elapsed_s, closed, and per
topic type/received/durable/seq_gaps/publishers); these turn it into the message and back.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from skillgraph_interfaces.msg import RecordedTopic, RecorderStats

__all__ = ["msg_to_stats", "stats_to_msg"]

_COUNTS = ("received", "durable", "seq_gaps", "publishers")


def stats_to_msg(stats: Mapping[str, Any]) -> RecorderStats:
    topics = [RecordedTopic(topic=t, type=v["type"], **{k: int(v[k]) for k in _COUNTS})
              for t, v in sorted(stats["topics"].items())]
    return RecorderStats(bag=str(stats["bag"]), files=[str(f) for f in stats["files"]],
                         elapsed_s=float(stats["elapsed_s"]), closed=bool(stats.get("closed", False)), topics=topics)


def msg_to_stats(msg: Any) -> dict[str, Any]:
    """The dict of :func:`stats_to_msg` back (``closed`` always present)."""
    return {"bag": msg.bag, "files": list(msg.files), "elapsed_s": float(msg.elapsed_s), "closed": bool(msg.closed),
            "topics": {t.topic: {"type": t.type, **{k: int(getattr(t, k)) for k in _COUNTS}} for t in msg.topics}}
