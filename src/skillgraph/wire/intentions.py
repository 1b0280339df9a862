"""Names shared by the stacking scene, SAC-Q and the graph: intentions and discrete actions.

One place for the order of reward vectors and policy heads, so an index means the same
thing in the env, the agent, a checkpoint and a bag.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import SupportsIndex, SupportsInt

import numpy as np

from skillgraph.errors import SkillgraphError

# Auxiliary intentions first, the main task last (SAC-Q learns one head per entry; every
# scene keeps this convention: the gear scene's set is in sim_bridge.assembly.rewards). The
# report's Reach, Move, Lift, plus Hover (the green box held above the red one): without
# it the step from "lifted" to "stacked" is ~8 right actions in a row that random
# exploration never finds (measured: 0 stack rewards in 150K actions with the report's set).
INTENTIONS: tuple[str, ...] = ("reach", "move", "lift", "hover", "stack")
MAIN_INTENTION = "stack"
MAIN_INDEX = INTENTIONS.index(MAIN_INTENTION)

# The report's action set: move the hand a fixed step in 6 directions, open, close.
ACTIONS: tuple[str, ...] = (
    "forward",   # +x (away from the robot)
    "backward",  # -x
    "left",      # +y
    "right",     # -y
    "up",        # +z
    "down",      # -z
    "open",
    "close",
)
N_ACTIONS = len(ACTIONS)


class IntentionError(SkillgraphError, ValueError):
    """An intention name or index that does not exist."""


def intention_index(name: str | int, intentions: tuple[str, ...] = INTENTIONS) -> int:
    """Index of an intention given by name ("lift") or index in ``intentions`` (the stacking
    set by default; another scene passes its own); IntentionError otherwise."""
    if isinstance(name, (int, np.integer)) and not isinstance(name, bool):
        if 0 <= name < len(intentions):
            return int(name)
        raise IntentionError(f"intention index {name} out of range 0..{len(intentions) - 1}")
    if isinstance(name, str) and name in intentions:
        return intentions.index(name)
    shown = ", ".join(intentions) if len(intentions) <= 8 else ", ".join(intentions[:8]) + ", ..."
    raise IntentionError(f"unknown intention {name!r}: expected one of {shown}")


def main_of(intentions: Iterable[str]) -> str:
    """A scene's main task: the last of its intentions (auxiliaries first, by convention)."""
    return check_intentions(intentions)[-1]


def check_intentions(intentions: Iterable[str], main: str | None = None) -> tuple[str, ...]:
    """A scene's intention names as a tuple: non-empty, unique strings, ``main`` among them."""
    names = tuple(intentions)
    if not names or not all(isinstance(n, str) and n for n in names):
        raise IntentionError(f"intentions must be a non-empty list of names, got {intentions!r}")
    if len(set(names)) != len(names):
        raise IntentionError(f"intentions must be unique, got {list(names)}")
    if main is not None and main not in names:
        raise IntentionError(f"main intention {main!r} is not among the intentions {list(names)}")
    return names


def action_index(action: SupportsInt | SupportsIndex) -> int:
    """Validate a discrete action index (int-like in 0..7); IntentionError otherwise."""
    try:
        idx = int(action)
    except (TypeError, ValueError):
        raise IntentionError(f"action {action!r} is not an integer index 0..{N_ACTIONS - 1}") from None
    if idx != action or not 0 <= idx < N_ACTIONS:
        raise IntentionError(f"unknown action index {action!r}: expected an integer 0..{N_ACTIONS - 1} "
                             f"({', '.join(ACTIONS)})")
    return idx
