"""Skill-level messages: parameter deltas, skill status, sequencer progress.

Parameter delta (``/skill/param_delta``, skillgraph_interfaces/ParamDelta): the skill, the
stamp of the observation it was computed from, the flat delta and its shape (checks in
``skillgraph.wire.delta``, ROS-free, shared with the bag readers).

Skill status (``/skill/status``, diagnostic_msgs/DiagnosticStatus): ``name`` is the
node, ``level`` OK/WARN/ERROR, ``message`` a one-line summary, ``values`` key/value
pairs (skill, state, step, counters, last rejection reason).

Sequencer progress (``/sequencer/progress``, skillgraph_interfaces/SequencerProgress):
header stamp = the control step the sequencer judged; which skill is active from that step
on, its index in the task, how many steps it has run, the skill that ended there.

Both typed messages go out and come in as CDR bytes (:mod:`msgs_py.typed_cdr`): they are
on the lockstep loop's critical path.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from skillgraph_interfaces import msg as iface

from msgs_py.convert import ConversionError, ns_from_stamp, stamp_from_ns
from msgs_py.typed_cdr import DeltaRecord, ProgressRecord, delta_cdr, parse_delta_cdr, parse_progress_cdr, progress_cdr
from skillgraph.errors import DeltaError
from skillgraph.skill_ids import parse_task
from skillgraph.skills.refinement import N_FIELDS
from skillgraph.wire.delta import check_delta_shape, flat_delta, read_delta
from skillgraph.wire.progress import ended_label


def _level_int(level: Any) -> int:
    return level[0] if isinstance(level, (bytes, bytearray)) else int(level)


# DiagnosticStatus levels as ints (the message constants are bytes).
STATUS_OK = _level_int(DiagnosticStatus.OK)
STATUS_WARN = _level_int(DiagnosticStatus.WARN)
STATUS_ERROR = _level_int(DiagnosticStatus.ERROR)


def _delta_record(skill_id: str, delta: np.ndarray, stamp_ns: int) -> DeltaRecord:
    try:
        d = flat_delta(skill_id, delta)
    except DeltaError as exc:
        raise ConversionError(str(exc)) from None
    return DeltaRecord(int(stamp_ns), skill_id, d, d.size // N_FIELDS, N_FIELDS)


def delta_to_msg(skill_id: str, delta: np.ndarray, stamp_ns: int) -> Any:
    """A ``ParamDelta`` message from a flat delta (K * 10,) for ``skill_id``."""
    r = _delta_record(skill_id, delta, stamp_ns)
    return iface.ParamDelta(stamp=stamp_from_ns(r.stamp_ns), skill=r.skill, delta=r.delta.tolist(),
                            n_components=r.n_components, fields_per_component=r.fields_per_component)


def delta_to_cdr(skill_id: str, delta: np.ndarray, stamp_ns: int) -> bytes:
    """:func:`delta_to_msg` as CDR bytes, without building the rclpy message."""
    return delta_cdr(_delta_record(skill_id, delta, stamp_ns))


@dataclass(frozen=True)
class ParamDelta:
    skill_id: str
    stamp_ns: int
    delta: np.ndarray  # flat (K * 10,)

    @property
    def n_components(self) -> int:
        return self.delta.size // N_FIELDS


def msg_to_delta(msg: Any) -> ParamDelta:
    """Parse and check a delta message; ConversionError says what is malformed.

    Checks the shape (sizes consistent with ``delta``) -- not the values: bounds and NaN
    are the refinement rule's to judge. The rules live in the core (``skillgraph.wire.delta``).
    """
    try:
        skill, stamp, data = read_delta(msg)
    except DeltaError as exc:
        raise ConversionError(str(exc)) from None
    return ParamDelta(skill, stamp, data)


def cdr_to_delta(data: bytes | memoryview) -> ParamDelta:
    """:func:`msg_to_delta` on a delta's CDR bytes (a ``raw=True`` subscription)."""
    r = parse_delta_cdr(data)
    try:
        values = check_delta_shape(r.skill, r.n_components, r.fields_per_component, r.delta)
    except DeltaError as exc:
        raise ConversionError(str(exc)) from None
    return ParamDelta(r.skill, r.stamp_ns, values)


def status_to_msg(name: str, level: int, message: str, values: Mapping[str, Any]) -> DiagnosticStatus:
    msg = DiagnosticStatus()
    msg.level = bytes([_level_int(level)])
    msg.name = name
    msg.message = message
    msg.hardware_id = "skillgraph"
    msg.values = [KeyValue(key=str(k), value=str(v)) for k, v in values.items()]
    return msg


def msg_to_status(msg: Any) -> tuple[int, str, str, dict[str, str]]:
    """(level, name, message, values) of a DiagnosticStatus."""
    return _level_int(msg.level), msg.name, msg.message, {kv.key: kv.value for kv in msg.values}


@dataclass(frozen=True)
class Progress:
    stamp_ns: int  # the control step judged
    active: str  # skill id active from this step on ("" = none: the task is over)
    index: int  # position of the active skill in the task (-1 when none)
    step: int  # control steps the active skill has run
    state: str  # "running" or "done"
    # The skill that ended at this step, as "A:success" / "A:failure" ("" when none did):
    # what a refiner needs to close its last transition (reward, terminated vs truncated).
    ended: str = ""
    # The active skill makes its entry move at this step (skillgraph.skills.entry), not GMR.
    entering: bool = False


def progress_of(stamp_ns: int, now: Any, entering: bool = False) -> Progress:
    """The progress of a judged step (a ``skillgraph.task_machine.TaskStep``) stamped ``stamp_ns``."""
    return Progress(stamp_ns, now.active, now.index, now.skill_step, "done" if now.done else "running",
                    now.ended_label, entering)


@functools.lru_cache(maxsize=64)
def _task_length(task: str) -> int:
    try:
        return len(parse_task(task))
    except (KeyError, ValueError):  # a scene whose skills are not letters: one name per skill, space separated
        return len(task.split())


def _record(p: Progress, task: str) -> ProgressRecord:
    skill, _, how = p.ended.rpartition(":")
    return ProgressRecord(p.stamp_ns, task, p.active, p.index, _task_length(task), p.step, p.state, skill,
                          how == "success", p.entering)


def progress_to_msg(p: Progress, task: str) -> Any:
    r = _record(p, task)
    msg = iface.SequencerProgress(task=r.task, active_skill=r.active_skill, skill_index=r.skill_index,
                                  skill_count=r.skill_count, step=r.step, state=r.state, ended_skill=r.ended_skill,
                                  ended_success=r.ended_success, entering=r.entering)
    msg.header.stamp = stamp_from_ns(r.stamp_ns)
    return msg


def progress_to_cdr(p: Progress, task: str) -> bytes:
    """:func:`progress_to_msg` as CDR bytes, without building rclpy objects -- the sequencer's
    publish is on the lockstep loop's critical path."""
    return progress_cdr(_record(p, task))


def _progress_from(r: ProgressRecord) -> Progress:
    if r.state not in ("running", "done") or r.skill_index < -1 or (r.active_skill == "") != (r.skill_index == -1):
        raise ConversionError(f"malformed sequencer progress: state {r.state!r}, skill {r.active_skill!r} "
                              f"at index {r.skill_index}")
    return Progress(r.stamp_ns, r.active_skill, r.skill_index, r.step, r.state,
                    ended_label(r.ended_skill, r.ended_success), r.entering)


def cdr_to_progress(data: bytes | memoryview) -> Progress:
    """:func:`msg_to_progress` on a progress message's CDR bytes (a ``raw=True`` subscription)."""
    return _progress_from(parse_progress_cdr(data))


def msg_to_progress(msg: Any) -> Progress:
    return _progress_from(ProgressRecord(ns_from_stamp(msg.header.stamp), msg.task, msg.active_skill,
                                         int(msg.skill_index), int(msg.skill_count), int(msg.step), msg.state,
                                         msg.ended_skill, bool(msg.ended_success), bool(msg.entering)))


def result_to_msg(result: Mapping[str, Any], stamp_ns: int) -> Any:
    """The sequencer's result (``task``, ``skills`` of ``SkillResult`` dicts, ``completed``,
    ``max_steps``, ``stop_on_failure``) as a ``TaskResult`` stamped with the step it ended."""
    msg = iface.TaskResult(task=result["task"], completed=int(result["completed"]),
                           skills=[iface.SkillOutcome(skill=s["skill"], success=bool(s["success"]),
                                                      steps=int(s["steps"])) for s in result["skills"]],
                           max_steps=int(result["max_steps"]), stop_on_failure=bool(result["stop_on_failure"]))
    msg.header.stamp = stamp_from_ns(stamp_ns)
    return msg


def msg_to_result(msg: Any) -> dict[str, Any]:
    """:func:`result_to_msg` back: the dict the sequencer wrote to its result file."""
    return {"task": msg.task, "skills": [{"skill": s.skill, "success": bool(s.success), "steps": int(s.steps)}
                                         for s in msg.skills],
            "completed": int(msg.completed), "max_steps": int(msg.max_steps),
            "stop_on_failure": bool(msg.stop_on_failure)}


def transition_to_msg(fields: Mapping[str, Any]) -> Any:
    """A ``RefinerTransition`` of one decision (``skillgraph.sacngmm.rollout_bag.transition_fields``)."""
    f = dict(fields)
    obs, nxt = stamp_from_ns(f.pop("obs_stamp_ns")), stamp_from_ns(f.pop("next_obs_stamp_ns"))
    return iface.RefinerTransition(obs_stamp=obs, next_obs_stamp=nxt, **f)
