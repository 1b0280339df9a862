"""The refiner's transitions on the graph: decisions + skill endings -> learner transitions.

On the graph the refiner decides at steps 0, 16, 32, ... of the active skill, and the
sequencer says when a skill ended and how (``Progress.ended``). A transition joins one
decision to the next observation that matters: the next decision of the same skill
(reward 0, neither flag), or the step the skill ended (reward ``success_reward`` and
``terminated`` on success; ``truncated`` when its step limit ran out). These are the
values of ``/refiner/transition`` (``skillgraph.sacngmm.rollout_bag``), the same keys SSP
training writes, so a bag recorded on the graph fills a replay buffer too.

ROS-free: the node feeds events and publishes what comes back.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any


@dataclass
class _Decision:
    skill: str
    index: int  # the skill's position in the task: one "episode" per skill
    stamp_ns: int
    step: int


class RefinerTransitions:
    """Pairs decisions with what followed; each call returns the transitions it closed."""

    def __init__(self, seed: int = 0, success_reward: float = 10.0, control_dt_ns: int = 1_000_000_000 // 30) -> None:
        self.seed = int(seed)
        self.success_reward = float(success_reward)
        self.control_dt_ns = int(control_dt_ns)
        self._pending: _Decision | None = None
        self.decisions = 0
        self.dropped = 0  # decisions left open by a skill that ended without notice

    def _close(self, end_stamp: int, steps: int, reward: float, terminated: bool, truncated: bool) -> dict[str, Any]:
        d = self._pending
        assert d is not None, "_close needs an open decision"  # callers check _pending first
        self._pending = None
        return dict(env=0, episode=d.index, decision=self.decisions - 1, skill=d.skill, episode_seed=self.seed,
                    reward=reward, terminated=terminated, truncated=truncated, success=terminated,
                    control_steps=steps, obs_stamp_ns=d.stamp_ns, next_obs_stamp_ns=end_stamp)

    def decision(self, skill: str, index: int, step: int, stamp_ns: int) -> list[dict[str, Any]]:
        """The refiner decided for ``skill`` (task position ``index``) at its ``step``."""
        out = []
        if self._pending is not None:
            if (self._pending.skill, self._pending.index) == (skill, index) and stamp_ns > self._pending.stamp_ns:
                out.append(self._close(stamp_ns, step, 0.0, False, False))
            else:  # another skill took over and nobody said how the last one ended
                self._pending = None
                self.dropped += 1
        self._pending = _Decision(skill, index, stamp_ns, step)
        self.decisions += 1
        return out

    def ended(self, skill: str, success: bool, stamp_ns: int) -> list[dict[str, Any]]:
        """The sequencer judged ``skill`` finished at ``stamp_ns`` (success or step limit)."""
        d = self._pending
        if d is None or d.skill != skill:
            return []
        steps = d.step + round((stamp_ns - d.stamp_ns) / self.control_dt_ns)
        reward = self.success_reward if success else 0.0
        return [self._close(stamp_ns, steps, reward, bool(success), not success)]


def parse_ended(text: str) -> tuple[str, bool] | None:
    """``"A:success"`` -> ("A", True); ``""`` -> None; ValueError for anything else."""
    if not text:
        return None
    skill, sep, how = text.rpartition(":")
    if not sep or not skill or how not in ("success", "failure"):
        raise ValueError(f"ended {text!r} is not '<skill>:success' or '<skill>:failure'")
    return skill, how == "success"
