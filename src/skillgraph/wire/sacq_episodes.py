"""The SAC-Q bridge's episode bookkeeping, ROS-free: which step is asked, and what each episode did.

The bridge (``ros_nodes/sacq_bridge_node.py``) publishes the observation of step T of episode
E and takes only the action for (E, T) (the records of ``skillgraph.wire.sacq``).
:class:`SacqEpisodes` keeps that position and the counters the bridge reports:

* ``stale``: an action for a step whose observation may be answered beyond the one action
  taken -- one published again (:meth:`SacqEpisodes.republished`, ``republished``) or an
  episode's final observation (the actor answers it; nobody takes that action). Harmless.
* ``unexpected_actions``: any other action for a step taken or not yet observed: a second
  source's, a fault (``skillgraph.wire.faults``).

Episode E starts from seed ``seed + E``; each ends with one row of the result (steps,
success, which intentions fired, for assembly the parts placed), and after ``episodes``
of them :meth:`SacqEpisodes.result` is the run's result, :func:`format_result` its table.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

__all__ = ["SacqEpisodes", "format_result"]


class SacqEpisodes:
    """Position, counters and per-episode rows of one bridge run (see the module docstring)."""

    def __init__(self, scene: str, noun: str, intentions: Sequence[str], seed: int, episodes: int) -> None:
        self.scene, self.noun = scene, noun  # noun: what success is called ("stacked", "assembled")
        self.intentions = tuple(intentions)
        self.first_seed, self.episodes = seed, episodes
        self.counters = {"steps": 0, "malformed": 0, "stale": 0, "unexpected_actions": 0, "republished": 0}
        self.episode, self.step = 0, 0
        self.results: list[dict[str, Any]] = []
        self._fired = np.zeros(len(self.intentions), bool)
        # Steps whose observation may be answered beyond the one action taken: republished ones,
        # and each episode's final observation (the actor answers it; nobody takes that action).
        self._extra_answers: set[tuple[int, int]] = set()

    @property
    def seed(self) -> int:
        """The seed of the current episode."""
        return self.first_seed + self.episode

    @property
    def done(self) -> bool:
        return self.episode >= self.episodes

    def start(self) -> None:
        """The current episode begins (its env was reset): step 0, nothing fired."""
        self.step = 0
        self._fired[:] = False

    def judge(self, episode: int, step: int) -> str | None:
        """None when (episode, step) is the step asked for; else the counter it went to."""
        if (episode, step) == (self.episode, self.step):
            return None
        # The actor answers a republished observation again: that repeat is harmless. Any
        # other action for a step taken or not yet observed is a second source's.
        counter = "stale" if (episode, step) in self._extra_answers else "unexpected_actions"
        self.counters[counter] += 1
        return counter

    def republished(self) -> None:
        """The current observation went out again (no action came): a second answer is stale."""
        self.counters["republished"] += 1
        self._extra_answers.add((self.episode, self.step))

    def stepped(self, rewards: np.ndarray) -> None:
        """The asked action was taken, with these per-intention rewards: on to the next step."""
        self.counters["steps"] += 1
        self._fired |= np.asarray(rewards) > 0
        self.step += 1

    def end(self, success: bool, placed: Sequence[str]) -> str:
        """The current episode ended at its current step (its final observation published): its
        row is kept, the next episode is current. Returns the line for the log."""
        self._extra_answers.add((self.episode, self.step))
        row: dict[str, Any] = {"episode": self.episode, "seed": self.seed, "steps": self.step,
                               f"{self.noun}_at_end": success,
                               **{f"{k}_fired": bool(f) for k, f in zip(self.intentions, self._fired, strict=True)}}
        if self.scene == "assembly":
            row["placed_at_end"] = list(placed)
        self.results.append(row)
        fired = [k for k, f in zip(self.intentions, self._fired, strict=True) if f]
        line = (f"episode {self.episode}: {self.noun.upper() if success else 'not ' + self.noun} "
                + (f"(placed: {list(placed)})" if self.scene == "assembly" else f"(fired: {fired})"))
        self.episode += 1
        return line

    def result(self) -> dict[str, Any]:
        """The run's result (what the bridge writes and prints)."""
        return {"scene": self.scene, "intentions": list(self.intentions), "episodes": self.results,
                "counters": self.counters,
                f"{self.scene}_success_rate": float(np.mean([r[f"{self.noun}_at_end"] for r in self.results]))}


def format_result(result: dict[str, Any]) -> str:
    """The per-episode table a person reads at the end of a stacking or assembly run."""
    eps = result["episodes"]
    if result.get("scene") == "assembly":
        lines = [f"assembly: {sum(r['assembled_at_end'] for r in eps)}/{len(eps)} episodes assembled at the end",
                 f"{'ep':<4} {'seed':<8} {'assembled':<10} {'placed':<7} parts placed at the end"]
        for r in eps:
            lines.append(f"{r['episode']:<4} {r['seed']:<8} {'yes' if r['assembled_at_end'] else 'no':<10} "
                         f"{len(r['placed_at_end'])}/6     {' '.join(r['placed_at_end']) or '-'}")
        return "\n".join(lines)
    # Results written before the intentions were saved with them: the names from the columns.
    names = result.get("intentions") or ([k[:-len("_fired")] for k in eps[0] if k.endswith("_fired")] if eps else [])
    lines = [f"stacking: {sum(r['stacked_at_end'] for r in eps)}/{len(eps)} episodes stacked at the end",
             f"{'ep':<4} {'seed':<6} {'stacked':<8} " + " ".join(f"{k:<6}" for k in names)]
    for r in eps:
        lines.append(f"{r['episode']:<4} {r['seed']:<6} {'yes' if r['stacked_at_end'] else 'no':<8} "
                     + " ".join(f"{'x' if r[f'{k}_fired'] else '.':<6}" for k in names))
    return "\n".join(lines)
