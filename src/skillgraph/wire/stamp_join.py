"""Messages of one control step joined by their stamp: the lockstep nodes' intake, ROS-free.

A lockstep node answers each step t once it holds every message stamped t that the step
needs (the skill executor: the state, the sequencer's progress, at decisions the delta; the
refiner: the decision, the pose, the image). :class:`StampJoin` keeps them, one store per
stream, keyed by stamp, and judges each on arrival (:meth:`StampJoin.offer`):

* the first message for a stamp is the one kept (``KEPT``); the same one again is a harmless
  ``REPEAT``, a different second one a ``DUPLICATE`` (a second publisher?) that never takes
  the first one's place;
* one for a step already answered (at or below :attr:`StampJoin.answered`) is ``STALE``;
* one stamped more than ``margin_ns`` (``FUTURE_MARGIN_NS``) ahead of the newest state
  (:attr:`StampJoin.newest`, the run's own clock) is ``FUTURE``: not from this run.

What each verdict costs -- a fault counter, a log line, nothing -- is the node's to say. A step
is taken out whole (:meth:`StampJoin.answer`), or one lead stream's messages in order as their
companions arrive (:meth:`StampJoin.due`: the refiner's decisions and their observations).
Memory is bounded: a store never holds more than ``max_stored`` stamps (a flood of odd
stamps evicts the oldest, or with ``evict_newest`` the newest: the step a node waits on is
its oldest), and answering a step drops everything older.
"""

from __future__ import annotations

import enum
from collections.abc import Callable, Iterable, Iterator
from typing import Any

from skillgraph.wire.faults import FUTURE_MARGIN_NS

NS_PER_S = 1_000_000_000


def time_ns(t: Any) -> int:
    """A ``builtin_interfaces/Time`` (rclpy's or rosbags') as integer nanoseconds."""
    return int(t.sec) * NS_PER_S + int(t.nanosec)

__all__ = ["MAX_STORED", "StampJoin", "Verdict", "time_ns"]

MAX_STORED = 256  # stamps per stream at most


class Verdict(enum.Enum):
    KEPT = "kept"  # the first for its stamp: stored
    REPEAT = "repeat"  # the same message again: nothing changes
    DUPLICATE = "duplicate"  # a different second one for a stamp that has one: ignored
    STALE = "stale"  # for a step already answered
    FUTURE = "future"  # stamped far ahead of the newest state


class StampJoin:
    """One store per stream name, keyed by stamp (see the module docstring).

    ``on_evict(stream, stamp, value)`` hears of every message the bound pushed out.
    """

    def __init__(self, streams: Iterable[str], *, max_stored: int = MAX_STORED, margin_ns: int = FUTURE_MARGIN_NS,
                 evict_newest: bool = False, on_evict: Callable[[str, int, Any], None] | None = None) -> None:
        if max_stored < 1:
            raise ValueError(f"max_stored must be >= 1, got {max_stored}")
        self._stores: dict[str, dict[int, Any]] = {name: {} for name in streams}
        self.max_stored = max_stored
        self.margin_ns = margin_ns
        self.evict_newest = evict_newest
        self.on_evict = on_evict
        self.newest = -1  # stamp of the newest state: the clock "future" is judged by (-1: none yet)
        self.answered = -1  # stamp of the last step answered: anything at or below it is stale

    # -- judging -----------------------------------------------------------------------------
    def is_future(self, stamp: int, *, unclocked_ok: bool = True) -> bool:
        """Stamped more than the margin ahead of the newest state? Before the first state nothing
        is, unless ``unclocked_ok`` is False: then the margin counts from the clock's start (-1)."""
        if unclocked_ok and self.newest < 0:
            return False
        return stamp > self.newest + self.margin_ns

    def advance(self, stamp: int) -> None:
        """A state stamped ``stamp`` arrived: the clock is the newest one."""
        self.newest = max(self.newest, stamp)

    def offer(self, stream: str, stamp: int, value: Any, *, same: Callable[[Any, Any], bool] | None = None,
              clock: bool = False) -> Verdict:
        """Judge and keep one message: stale, then future, then :meth:`keep`. ``clock``: the
        message is a state, and (unless stale or future) advances the clock."""
        if stamp <= self.answered:
            return Verdict.STALE
        if self.is_future(stamp):
            return Verdict.FUTURE
        if clock:
            self.advance(stamp)
        return self.keep(stream, stamp, value, same=same)

    def keep(self, stream: str, stamp: int, value: Any, *, same: Callable[[Any, Any], bool] | None = None) -> Verdict:
        """Store ``value`` unless ``stamp`` has one: then REPEAT when ``same(kept, value)``, else
        DUPLICATE (without ``same`` every second one is a duplicate)."""
        store = self._stores[stream]
        if stamp in store:
            return Verdict.REPEAT if same is not None and same(store[stamp], value) else Verdict.DUPLICATE
        store[stamp] = value
        while len(store) > self.max_stored:
            out = max(store) if self.evict_newest else min(store)
            gone = store.pop(out)
            if self.on_evict is not None:
                self.on_evict(stream, out, gone)
        return Verdict.KEPT

    # -- reading -----------------------------------------------------------------------------
    def has(self, stream: str, stamp: int) -> bool:
        return stamp in self._stores[stream]

    def get(self, stream: str, stamp: int, default: Any = None) -> Any:
        return self._stores[stream].get(stamp, default)

    def pop(self, stream: str, stamp: int, default: Any = None) -> Any:
        return self._stores[stream].pop(stamp, default)

    def stamps(self, stream: str) -> list[int]:
        """The stream's stamps, oldest first."""
        return sorted(self._stores[stream])

    def oldest(self, stream: str) -> int | None:
        store = self._stores[stream]
        return min(store) if store else None

    def gone(self, stream: str, stamp: int) -> bool:
        """No message of ``stream`` for ``stamp``, and a newer one came: it never will (in order)."""
        store = self._stores[stream]
        return stamp not in store and max(store, default=-1) > stamp

    def size(self, stream: str) -> int:
        return len(self._stores[stream])

    # -- answering ---------------------------------------------------------------------------
    def due(self, lead: str, needed: Iterable[str]) -> Iterator[tuple[int, dict[str, Any], bool]]:
        """The ``lead`` stream's messages in stamp order, each taken out with what every stream
        holds for its stamp (stream -> value or None) and whether each of ``needed`` has one:
        ``(stamp, values, True)``. One whose missing message never will come (:meth:`gone`)
        comes with False, to be skipped; the first still waited on ends the run (kept)."""
        needed = tuple(needed)
        for stamp in self.stamps(lead):
            missing = [name for name in needed if not self.has(name, stamp)]
            if missing and not any(self.gone(name, stamp) for name in missing):
                return  # wait for this step's message
            values = {name: store.get(stamp) for name, store in self._stores.items()}
            values[lead] = self._stores[lead].pop(stamp)
            yield stamp, values, not missing

    def answer(self, stamp: int) -> dict[str, Any]:
        """Step ``stamp`` is answered: its messages (stream -> value, None where a stream has
        none), taken out; everything older dropped, and anything for it from now on stale."""
        self.answered = max(self.answered, stamp)
        out = {name: store.pop(stamp, None) for name, store in self._stores.items()}
        self.drop_older(stamp)
        return out

    def drop_older(self, horizon: int, streams: Iterable[str] | None = None) -> None:
        """Forget every message stamped before ``horizon`` (in ``streams``; default: all)."""
        for name in self._stores if streams is None else streams:
            store = self._stores[name]
            for old in [s for s in store if s < horizon]:
                del store[old]
