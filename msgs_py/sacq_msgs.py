"""SAC-Q messages (``/sacq/observation``, ``/sacq/intention``, ``/sacq/action``,
``/sacq/rewards``): std_msgs/Float64MultiArray with the labelled layout of
``skillgraph.wire.sacq`` (read its docstring for the format). Parsing is the core's
(``parse_record``), so a bag reader and a node read a record the same way. ``stamp_ns``:
the record's simulated time (see ``skillgraph.wire.sacq``)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from skillgraph.wire.intentions import INTENTIONS
from skillgraph.wire.sacq import make_label, parse_record, rewards_label

__all__ = ["action_to_msg", "intention_to_msg", "observation_to_msg", "parse_record", "rewards_to_msg"]


def _msg(label: str, data: Sequence[float] | np.ndarray) -> Float64MultiArray:
    values = np.asarray(data, dtype=np.float64).ravel()
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=label, size=values.size, stride=values.size)]
    msg.layout.data_offset = 0
    msg.data = values.tolist()
    return msg


def observation_to_msg(obs: np.ndarray, episode: int, step: int, stamp_ns: int | None = None,
                       seed: int | None = None) -> Float64MultiArray:
    """``seed``: the episode's reset seed (recorded so bags merge by it)."""
    return _msg(make_label("observation", stamp_ns, seed=seed, episode=episode, step=step), obs)


def intention_to_msg(intention: int, probabilities: np.ndarray, episode: int, step: int,
                     stamp_ns: int | None = None, intentions: Sequence[str] = INTENTIONS) -> Float64MultiArray:
    """``intentions``: the scene's names (stacking's by default), indexed by ``intention``."""
    return _msg(make_label("intention", stamp_ns, name=intentions[intention], episode=episode, step=step),
                probabilities)


def action_to_msg(action: int, behaviour_prob: float, intention: int, episode: int, step: int,
                  stamp_ns: int | None = None, intentions: Sequence[str] = INTENTIONS) -> Float64MultiArray:
    return _msg(make_label("action", stamp_ns, intention=intentions[intention], episode=episode, step=step),
                [float(action), float(behaviour_prob)])


def rewards_to_msg(rewards: np.ndarray, episode: int, step: int, terminated: bool,
                   truncated: bool, stamp_ns: int | None = None,
                   intentions: Sequence[str] = INTENTIONS) -> Float64MultiArray:
    return _msg(rewards_label(episode, step, terminated, truncated, intentions, stamp_ns=stamp_ns), rewards)
