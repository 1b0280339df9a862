"""Two bags compared message by message: the decoded messages of every topic, in order, with
log times ignored (a refactor must not change what the graph says, only when the recorder
wrote it).

Topics that carry only bookkeeping (the recorder's own statistics, rosout, parameter
events) and status keys that count timing rather than behaviour are left out by default.
A run's tail after its end is not behaviour either: ``prefix=True`` compares the messages
both bags have and reports the extra ones apart.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from skillgraph.bags.rosbag import read_bag

IGNORED_TOPICS = ("/recorder/stats", "/rosout", "/parameter_events")
# A diagnostic key that counts how often a step's target was computed ahead of its
# confirmation: it depends on message arrival times, not on what the graph did.
IGNORED_KEYS = ("speculated_targets",)


@dataclass
class TopicComparison:
    topic: str
    count_a: int
    count_b: int
    first_difference: int | None  # index of the first differing message both bags have


@dataclass
class BagComparison:
    topics: list[TopicComparison] = field(default_factory=list)

    def equal(self, prefix: bool = False) -> bool:
        return all(t.first_difference is None and (prefix or t.count_a == t.count_b) for t in self.topics)


def _plain(msg: Any, ignored_keys: tuple[str, ...]) -> Any:
    """A message as nested builtins, with key-value entries of ``ignored_keys`` dropped."""
    if hasattr(msg, "__dataclass_fields__"):
        if getattr(msg, "key", None) in ignored_keys and hasattr(msg, "value"):
            return None
        out = {k: _plain(getattr(msg, k), ignored_keys) for k in msg.__dataclass_fields__ if k != "__msgtype__"}
        return {k: [x for x in v if x is not None] if isinstance(v, list) else v for k, v in out.items()}
    if isinstance(msg, np.ndarray):
        return msg.tolist()
    if isinstance(msg, list | tuple):
        return [_plain(x, ignored_keys) for x in msg]
    return msg


def compare_bags(a: str | Path, b: str | Path, ignored_topics: Iterable[str] = IGNORED_TOPICS,
                 ignored_keys: Iterable[str] = IGNORED_KEYS) -> BagComparison:
    """Per topic of either bag: the message counts and the first decoded difference."""
    skip, keys = set(ignored_topics), tuple(ignored_keys)
    ma, mb = read_bag(a), read_bag(b)
    out = BagComparison()
    for topic in sorted((set(ma) | set(mb)) - skip):
        xa = [_plain(m, keys) for _, m in ma.get(topic, [])]
        xb = [_plain(m, keys) for _, m in mb.get(topic, [])]
        first = next((i for i, (x, y) in enumerate(zip(xa, xb, strict=False)) if x != y), None)
        out.topics.append(TopicComparison(topic, len(xa), len(xb), first))
    return out


def comparison_table(c: BagComparison) -> str:
    lines = [f"{'topic':<32} {'A':>6} {'B':>6}  first difference"]
    for t in c.topics:
        diff = "-" if t.first_difference is None else f"message {t.first_difference}"
        lines.append(f"{t.topic:<32} {t.count_a:>6} {t.count_b:>6}  {diff}")
    return "\n".join(lines)
