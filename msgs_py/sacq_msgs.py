"""SAC-Q messages (``/sacq/observation``, ``/sacq/intention``, ``/sacq/action``,
``/sacq/rewards``): the typed ``skillgraph_interfaces`` records ``SacqObservation``,
``SacqIntention``, ``SacqAction`` and ``SacqRewards`` (``skillgraph.wire.sacq`` describes
their fields). Parsing is the core's (``parse_record``), so a bag reader and a node read a
record the same way, and legacy labelled Float64MultiArray records of older bags too.

Every record is stamped with its simulated time, ``stamp_ns`` (an observation's, its
intention's and its action's: the time of that state; rewards: the time after the step):
it is required, and a builder given None (or a negative time) raises rather than stamp 0.
The builders check what the message types cannot hold (negative counts, a seed below 0,
rewards for other than the intentions named) and leave values to ``parse_record``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from builtin_interfaces.msg import Time
from skillgraph_interfaces.msg import SacqAction, SacqIntention, SacqObservation, SacqRewards

from msgs_py import convert
from skillgraph.wire.intentions import INTENTIONS
from skillgraph.wire.sacq import UNKNOWN_SEED, RecordError, parse_record

__all__ = ["action_to_msg", "intention_to_msg", "observation_to_msg", "parse_record", "rewards_to_msg"]

_UINT32 = 2**32


def _stamp(kind: str, stamp_ns: int) -> Time:
    if stamp_ns is None:  # a record always has a sim time: 0 would silently misplace it
        raise RecordError(f"{kind} record: stamp_ns (its simulated time) is required, got None")
    return convert.stamp_from_ns(stamp_ns)


def _count(kind: str, what: str, value: int) -> int:
    v = int(value)
    if not 0 <= v < _UINT32:
        raise RecordError(f"{kind} record: {what} must be in [0, 2**32), got {value}")
    return v


def _values(data: Sequence[float] | np.ndarray) -> np.ndarray:
    return np.asarray(data, dtype=np.float64).ravel()


def observation_to_msg(obs: np.ndarray, episode: int, step: int, stamp_ns: int,
                       seed: int | None = None) -> SacqObservation:
    """``seed``: the episode's reset seed (recorded so bags merge by it); None: not known."""
    if seed is not None and int(seed) < 0:
        raise RecordError(f"observation record: seed must be >= 0 (or None: not known), got {seed}")
    return SacqObservation(stamp=_stamp("observation", stamp_ns), episode=_count("observation", "episode", episode),
                           step=_count("observation", "step", step),
                           seed=UNKNOWN_SEED if seed is None else int(seed), state=convert._float_array(_values(obs)))


def intention_to_msg(intention: int, probabilities: np.ndarray, episode: int, step: int,
                     stamp_ns: int, intentions: Sequence[str] = INTENTIONS) -> SacqIntention:
    """``intentions``: the scene's names (stacking's by default), indexed by ``intention``."""
    return SacqIntention(stamp=_stamp("intention", stamp_ns), episode=_count("intention", "episode", episode),
                         step=_count("intention", "step", step), name=intentions[intention],
                         probabilities=convert._float_array(_values(probabilities)))


def action_to_msg(action: int, behaviour_prob: float, intention: int, episode: int, step: int,
                  stamp_ns: int, intentions: Sequence[str] = INTENTIONS) -> SacqAction:
    return SacqAction(stamp=_stamp("action", stamp_ns), episode=_count("action", "episode", episode),
                      step=_count("action", "step", step), intention=intentions[intention],
                      index=_count("action", "index", action), probability=float(behaviour_prob))


def rewards_to_msg(rewards: np.ndarray, episode: int, step: int, terminated: bool,
                   truncated: bool, stamp_ns: int,
                   intentions: Sequence[str] = INTENTIONS) -> SacqRewards:
    values = _values(rewards)
    if values.size != len(intentions):
        raise RecordError(f"rewards record: {values.size} rewards for the {len(intentions)} intentions "
                          f"{','.join(intentions)}")
    return SacqRewards(stamp=_stamp("rewards", stamp_ns), episode=_count("rewards", "episode", episode),
                       step=_count("rewards", "step", step), intentions=list(intentions),
                       rewards=convert._float_array(values), terminated=bool(terminated), truncated=bool(truncated))
