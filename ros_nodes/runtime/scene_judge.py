"""Judging the task from the published scene state, one step at a time: the sequencer's intake.

:class:`SceneJudge` takes ``/scene/joint_states`` and ``/scene/lights`` as CDR bytes, checks
each on arrival (a short, NaN or far-future state is counted and never kept, so it cannot
displace the good one for its step), pairs them by stamp and feeds the core's task machine
(:class:`skillgraph.task_machine.TaskMachine`, with the skills' success detectors) one scene
per step, in order; the sequencer publishes what it judges as ``/sequencer/progress``.

(Tried and measured: a lockstep executor running this same judge on the same stream, so
that no step waits for the sequencer's hop. It made the step slower, 6.1 ms against 4.4 --
the executor's extra parsing sat on the critical path and a third process woke for every
scene message on two cores -- so the executor waits for the progress, as before.)
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from msgs_py import cdr
from msgs_py.convert import ConversionError
from sim_bridge.robot.timing import CONTROL_DT_S
from sim_bridge.tabletop.layout import SCENE_JOINTS as SCENE_JOINT_NAMES
from sim_bridge.tabletop.scene_state import scene_from_arrays
from sim_bridge.tabletop.skills import is_success
from skillgraph.errors import SkillgraphError
from skillgraph.task_machine import TaskMachine, TaskStep
from skillgraph.wire.faults import FUTURE_MARGIN_NS, RejectLog

__all__ = ["FUTURE_MARGIN_STEPS", "SceneJudge"]

FUTURE_MARGIN_STEPS = round(FUTURE_MARGIN_NS * 1e-9 / CONTROL_DT_S)


class SceneJudge:
    """Scene messages in, one judged :class:`TaskStep` per control step out (``on_step``).

    ``counters`` gets ``malformed_inputs`` and ``future_stamps``; rejects are logged through
    ``rejects``. ``on_step(stamp_ns, step, task_step)`` runs for every judged step, in order.
    While ``started`` is False states are kept, not judged (the sequencer's start-up wait).
    """

    def __init__(self, task: Sequence[str], max_steps: int, stop_on_failure: bool, counters: dict[str, int],
                 rejects: RejectLog, on_step: Callable[[int, int, TaskStep], None]) -> None:
        self.machine = TaskMachine(task, is_success, max_steps, stop_on_failure)
        self.counters = counters
        counters.setdefault("malformed_inputs", 0)
        counters.setdefault("future_stamps", 0)
        self.rejects = rejects
        self.on_step = on_step
        self.started = True
        self.last_step = -1
        self._joints: dict[int, tuple[list[str], np.ndarray]] = {}
        self._lights: dict[int, dict[str, bool]] = {}

    def on_joints(self, data: bytes) -> None:
        try:
            stamp, names, pos, _, _ = cdr.parse_joint_state_cdr(data)
            # Checked here, not when judged: a bad state kept for a step would displace the good one.
            missing = [n for n in SCENE_JOINT_NAMES if n not in names]
            if missing:
                raise ConversionError(f"lacks joints {missing} (has {names})")
            if not np.all(np.isfinite(pos)):
                raise ConversionError(f"positions must be finite, got {pos.tolist()}")
        except SkillgraphError as exc:
            self._malformed("/scene/joint_states", exc)
            return
        self._keep(self._joints, stamp, (names, pos))

    def on_lights(self, data: bytes) -> None:
        try:
            stamp, lights = cdr.parse_lights_cdr(data)
        except SkillgraphError as exc:
            self._malformed("/scene/lights", exc)
            return
        self._keep(self._lights, stamp, lights)

    def _malformed(self, topic: str, exc: Exception) -> None:
        self.rejects.count(self.counters, "malformed_inputs", f"malformed {topic}", f"malformed {topic} ignored: {exc}")

    def _keep(self, store: dict, stamp: int, value) -> None:
        step = round(stamp * 1e-9 / CONTROL_DT_S)
        if step > max(self.last_step, 0) + FUTURE_MARGIN_STEPS:
            self.rejects.count(self.counters, "future_stamps", "future scene",
                               f"scene state of step {step} while the task is at step {self.last_step}: ignored")
            return
        store.setdefault(stamp, value)
        self.drain()

    def drain(self) -> None:
        """Judge every step whose joints and lights have both arrived, in order."""
        if not self.started:
            return
        for stamp in sorted(set(self._joints) & set(self._lights)):
            names, pos = self._joints.pop(stamp)
            lights = self._lights.pop(stamp)
            step = round(stamp * 1e-9 / CONTROL_DT_S)
            if step <= self.last_step:
                continue  # a republished state already judged
            try:
                scene = scene_from_arrays(names, pos, lights)
            except (SkillgraphError, ValueError) as exc:
                self._malformed("scene state", exc)
                continue
            now = self.machine.feed(step, scene)
            self.last_step = step
            # Halves of pairs older than the step just judged will never be completed.
            for old in [s for s in self._joints if s < stamp]:
                del self._joints[old]
            for old in [s for s in self._lights if s < stamp]:
                del self._lights[old]
            self.on_step(stamp, step, now)
