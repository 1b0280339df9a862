"""Whether a recorded bag's learning topics came from the graph alone.

Every topic of the graph's contract has exactly one publisher. The recorder counts, per
topic, every publisher that ever matched its subscription (one that lived for 10 ms too)
and writes the counts into the bag's ``custom_data`` under :data:`PUBLISHERS_KEY` as JSON.
A trainer reads its transitions or trajectories only from a bag whose topics it learns
from had one publisher each: a stranger's forged rewards never reach a replay buffer.
Bags recorded before the count existed (or recovered after a crash) carry none; for them
the readers' own checks (one record per step) are what is left.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping
from pathlib import Path

from skillgraph.errors import BagError

__all__ = ["PUBLISHERS_KEY", "check_single_publishers", "recorded_publishers"]

PUBLISHERS_KEY = "skillgraph.publishers"


def recorded_publishers(bag: Path, custom: Mapping[str, str]) -> dict[str, int] | None:
    """Topic -> publishers ever matched, as the recorder wrote them; None when the bag has no count."""
    text = custom.get(PUBLISHERS_KEY)
    if text is None:
        return None
    try:
        counts = json.loads(text)
    except (ValueError, RecursionError) as exc:
        raise BagError(f"bag {bag}: custom_data {PUBLISHERS_KEY} is not JSON: {exc}") from None
    if not isinstance(counts, dict) or not all(isinstance(v, int) for v in counts.values()):
        raise BagError(f"bag {bag}: custom_data {PUBLISHERS_KEY} must map topics to integers")
    return counts


def check_single_publishers(bag: Path, custom: Mapping[str, str], topics: Iterable[str]) -> None:
    """BagError naming the bag and the topic when one of ``topics`` had more than one publisher."""
    counts = recorded_publishers(bag, custom)
    if counts is None:
        return
    for topic in topics:
        if counts.get(topic, 0) > 1:
            raise BagError(f"bag {bag}: {counts[topic]} publishers on {topic} while it was recorded, where the "
                           "graph has one: a stranger's messages are mixed in; not used for training")
