"""Which topics a bag tool takes: regex selections (matched against the whole name) and ROS's hidden names.

Shared by the recorder (``include`` / ``exclude``: :class:`TopicFilter`) and the player
(``topics``). ROS-free: plain strings in, plain answers out.
"""

from __future__ import annotations

import re
from collections.abc import Sequence

__all__ = ["TopicFilter", "bad_regex", "compile_patterns", "is_hidden", "matches"]

HIDDEN_PREFIX = "_"


def compile_patterns(name: str, patterns: Sequence[str]) -> list[re.Pattern[str]]:
    """The regexes of parameter ``name``; ValueError naming the parameter and the bad pattern."""
    out = []
    for pat in patterns:
        try:
            out.append(re.compile(pat))
        except re.error as exc:
            raise ValueError(f"parameter {name!r}: {pat!r} is not a valid regex: {exc}") from exc
    return out


def bad_regex(patterns: Sequence[str]) -> str | None:
    """The rule a list of regexes breaks when one does not compile (a parameter's check), else None."""
    for pat in patterns:
        try:
            re.compile(pat)
        except re.error as exc:
            return f"must be regular expressions: {pat!r} is not one ({exc})"
    return None


def matches(patterns: Sequence[re.Pattern[str]], topic: str) -> bool:
    """Whether one of ``patterns`` matches the whole of ``topic``."""
    return any(r.fullmatch(topic) for r in patterns)


def is_hidden(topic: str) -> bool:
    """A hidden topic: one of its name tokens starts with ``_`` (what rclpy's
    ``topic_or_service_is_hidden`` says, and ``ros2 topic list`` hides)."""
    return any(token for token in topic.split("/") if token.startswith(HIDDEN_PREFIX))


class TopicFilter:
    """``include`` (empty = every topic) minus ``exclude`` (wins), never a hidden topic."""

    def __init__(self, include: Sequence[re.Pattern[str]], exclude: Sequence[re.Pattern[str]]) -> None:
        self.include = list(include)
        self.exclude = list(exclude)

    def wanted(self, topic: str) -> bool:
        if is_hidden(topic):
            return False
        if self.include and not matches(self.include, topic):
            return False
        return not matches(self.exclude, topic)
