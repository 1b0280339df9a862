"""Skill-level messages: parameter deltas, skill status, sequencer progress.

Parameter delta (``/skill/param_delta``, std_msgs/Float64MultiArray): the labelled layout
of ``skillgraph.wire.delta`` (labels, checks and the parser live there, ROS-free).

Skill status (``/skill/status``, diagnostic_msgs/DiagnosticStatus): ``name`` is the
node, ``level`` OK/WARN/ERROR, ``message`` a one-line summary, ``values`` key/value
pairs (skill, state, step, counters, last rejection reason).

Sequencer progress (``/sequencer/progress``, diagnostic_msgs/DiagnosticArray): header
stamp = the control step the sequencer judged; one status whose values say which skill
is active from that step on, its index in the task and how many steps it has run.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from msgs_py.convert import ConversionError, ns_from_stamp, stamp_from_ns
from skillgraph.errors import DeltaError
from skillgraph.skills.refinement import N_FIELDS
from skillgraph.wire.delta import delta_layout_labels, parse_delta_layout


def _level_int(level: Any) -> int:
    return level[0] if isinstance(level, (bytes, bytearray)) else int(level)


# DiagnosticStatus levels as ints (the message constants are bytes).
STATUS_OK = _level_int(DiagnosticStatus.OK)
STATUS_WARN = _level_int(DiagnosticStatus.WARN)
STATUS_ERROR = _level_int(DiagnosticStatus.ERROR)


def delta_to_msg(skill_id: str, delta: np.ndarray, stamp_ns: int) -> Float64MultiArray:
    """A labelled Float64MultiArray from a flat delta (K * 10,) for ``skill_id``."""
    d = np.asarray(delta, dtype=np.float64).ravel()
    if d.size == 0 or d.size % N_FIELDS:
        raise ConversionError(f"delta has {d.size} values, not a multiple of {N_FIELDS} fields")
    if not isinstance(skill_id, str) or not skill_id or ";" in skill_id or "=" in skill_id:
        raise ConversionError(f"bad skill id for a delta: {skill_id!r}")
    k = d.size // N_FIELDS
    msg = Float64MultiArray()
    head, fields = delta_layout_labels(skill_id, stamp_ns)
    msg.layout.dim = [
        MultiArrayDimension(label=head, size=k, stride=k * N_FIELDS),
        MultiArrayDimension(label=fields, size=N_FIELDS, stride=N_FIELDS),
    ]
    msg.layout.data_offset = 0
    msg.data = d.tolist()
    return msg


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

    Checks the layout (two dimensions, the labels above, sizes and strides consistent
    with ``data``) -- not the values: bounds and NaN are the refinement rule's to judge.
    The rules live in the core (``skillgraph.wire.delta``), shared with the bag readers.
    """
    try:
        skill, stamp, data = parse_delta_layout(msg.layout.dim, msg.layout.data_offset, msg.data)
    except DeltaError as exc:
        raise ConversionError(str(exc)) from None
    return ParamDelta(skill, stamp, data)


def cdr_to_delta(data: bytes | memoryview) -> ParamDelta:
    """:func:`msg_to_delta` on a delta's CDR bytes (a ``raw=True`` subscription)."""
    from msgs_py.cdr import parse_float64_multiarray_cdr

    dims, data_offset, values = parse_float64_multiarray_cdr(data)
    try:
        skill, stamp, values = parse_delta_layout(dims, data_offset, values)
    except DeltaError as exc:
        raise ConversionError(str(exc)) from None
    return ParamDelta(skill, stamp, values)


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
    state: str  # "running", "succeeded", "failed", "done"
    # The skill that ended at this step, as "A:success" / "A:failure" ("" when none did):
    # what a refiner needs to close its last transition (reward, terminated vs truncated).
    ended: str = ""
    # The active skill makes its entry move at this step (skillgraph.skills.entry), not GMR.
    entering: bool = False


def progress_of(stamp_ns: int, now: Any, entering: bool = False) -> Progress:
    """The progress of a judged step (a ``skillgraph.task_machine.TaskStep``) stamped ``stamp_ns``."""
    return Progress(stamp_ns, now.active, now.index, now.skill_step, "done" if now.done else "running",
                    now.ended_label, entering)


def progress_to_msg(p: Progress, task: str) -> DiagnosticArray:
    arr = DiagnosticArray()
    arr.header.stamp = stamp_from_ns(p.stamp_ns)
    arr.status = [status_to_msg("sequencer", STATUS_OK, f"{task}: {p.state} {p.active or '-'}",
                                dict(_progress_values(p, task)))]
    return arr


def _progress_values(p: Progress, task: str) -> list[tuple[str, str]]:
    return [("task", task), ("active", p.active), ("index", str(p.index)), ("step", str(p.step)),
            ("state", p.state), ("ended", p.ended), ("entering", "1" if p.entering else "0")]


def progress_to_cdr(p: Progress, task: str) -> bytes:
    """:func:`progress_to_msg` as CDR bytes (``msgs_py.cdr``): the same message, without building
    rclpy objects -- the sequencer's publish is on the lockstep loop's critical path."""
    from msgs_py.cdr import diagnostic_array_cdr

    return diagnostic_array_cdr(p.stamp_ns, [(STATUS_OK, "sequencer", f"{task}: {p.state} {p.active or '-'}",
                                              "skillgraph", _progress_values(p, task))])


def _progress_from(stamp_ns: int, v: dict[str, str]) -> Progress:
    try:
        return Progress(stamp_ns, v["active"], int(v["index"]), int(v["step"]), v["state"], v.get("ended", ""),
                        v.get("entering", "0") == "1")
    except (KeyError, ValueError) as exc:
        raise ConversionError(f"malformed sequencer progress: {exc}") from exc


def cdr_to_progress(data: bytes | memoryview) -> Progress:
    """:func:`msg_to_progress` on a progress message's CDR bytes (a ``raw=True`` subscription)."""
    from msgs_py.cdr import parse_diagnostic_array_cdr

    stamp, statuses = parse_diagnostic_array_cdr(data)
    if len(statuses) != 1:
        raise ConversionError(f"sequencer progress must hold one status, got {len(statuses)}")
    return _progress_from(stamp, statuses[0][4])


def msg_to_progress(msg: Any) -> Progress:
    if len(msg.status) != 1:
        raise ConversionError(f"sequencer progress must hold one status, got {len(msg.status)}")
    _, _, _, v = msg_to_status(msg.status[0])
    return _progress_from(ns_from_stamp(msg.header.stamp), v)
