"""Bags recorded before the typed ``skillgraph_interfaces`` messages still read, and read the same.

Older graphs put a parameter delta in a labelled ``std_msgs/Float64MultiArray``, a refiner
transition in ``diagnostic_msgs/DiagnosticStatus`` key/values and the sequencer's progress
in a ``DiagnosticArray``. Each test writes the same run both ways and reads it with the
readers the trainer, the report page and the video use.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from policies import SKILLS_DIR
from skillgraph.bags.rosbag import BagWriter, read_bag
from skillgraph.bags.typestore import typestore
from skillgraph.sacngmm.rollout_bag import TRANSITION_KEYS, read_transitions
from skillgraph.sacngmm.rollout_writer import RolloutBagWriter
from skillgraph.skills.refinement import RefinementSpace
from skillgraph.skills.skill_file import load_skills
from skillgraph.views.video import progress_records
from skillgraph.wire import topics as tn
from skillgraph.wire.delta import delta_layout_labels
from skillgraph.wire.progress import progress_values


def _spaces() -> dict[str, RefinementSpace]:
    return {k: RefinementSpace(s) for k, s in load_skills(SKILLS_DIR).items()}


def _typed_rollouts(path: Path, spaces: dict[str, RefinementSpace]) -> Path:
    rng = np.random.default_rng(3)
    pose, image = np.array([0.4, 0.0, 0.3, 0.0, 0.0, 0.0, 1.0]), np.zeros((64, 64, 3), np.uint8)
    with RolloutBagWriter(path, {"seed": "0"}) as w:
        obs = w.observation(pose, image)
        for d, skill in enumerate(["A", "A", "C"]):
            nxt = w.observation(pose, rng.integers(0, 256, (64, 64, 3), dtype=np.uint8))
            delta = spaces[skill].from_action(rng.uniform(-1, 1, spaces[skill].size).astype(np.float32))
            w.transition(delta=delta, env=1, episode=2, decision=d, skill=skill, episode_seed=77,
                         reward=0.25 * d, terminated=d == 1, truncated=d == 2, success=d == 1,
                         control_steps=16 * (d + 1), obs_stamp_ns=obs, next_obs_stamp_ns=nxt)
            obs = nxt
    return path


def _legacy_delta(m: Any) -> Any:
    ts = typestore().types
    stamp = int(m.stamp.sec) * 10**9 + int(m.stamp.nanosec)
    head, fields = delta_layout_labels(m.skill, stamp)
    dim = ts["std_msgs/msg/MultiArrayDimension"]
    k = int(m.n_components)
    return ts["std_msgs/msg/Float64MultiArray"](
        layout=ts["std_msgs/msg/MultiArrayLayout"](dim=[dim(label=head, size=k, stride=k * 10),
                                                        dim(label=fields, size=10, stride=10)], data_offset=0),
        data=np.asarray(m.delta))


def _legacy_transition(m: Any) -> Any:
    ts = typestore().types
    stamp = {"obs_stamp_ns": m.obs_stamp, "next_obs_stamp_ns": m.next_obs_stamp}
    def text(k: str) -> str:  # as the old transition_values wrote them: repr floats, true/false
        v = getattr(m, k, None)
        if k in stamp:
            return str(int(stamp[k].sec) * 10**9 + int(stamp[k].nanosec))
        return repr(v) if k == "reward" else str(v).lower() if isinstance(v, bool) else str(v)

    values = {k: text(k) for k in TRANSITION_KEYS}
    return ts["diagnostic_msgs/msg/DiagnosticStatus"](
        level=0, name="refiner_transition", message="decision", hardware_id="skillgraph",
        values=[ts["diagnostic_msgs/msg/KeyValue"](key=k, value=v) for k, v in values.items()])


def _legacy_progress(m: Any) -> Any:
    ts = typestore().types
    ended = f"{m.ended_skill}:{'success' if m.ended_success else 'failure'}" if m.ended_skill else ""
    values = {"task": m.task, "active": m.active_skill, "index": str(m.skill_index), "step": str(m.step),
              "state": m.state, "ended": ended, "entering": "1" if m.entering else "0"}
    status = ts["diagnostic_msgs/msg/DiagnosticStatus"](
        level=0, name="sequencer", message="", hardware_id="skillgraph",
        values=[ts["diagnostic_msgs/msg/KeyValue"](key=k, value=v) for k, v in values.items()])
    return ts["diagnostic_msgs/msg/DiagnosticArray"](header=m.header, status=[status])


LEGACY = {tn.PARAM_DELTA: _legacy_delta, tn.REFINER_TRANSITION: _legacy_transition,
          tn.SEQUENCER_PROGRESS: _legacy_progress}


def _as_legacy(src: Path, dst: Path) -> Path:
    """``src`` with every typed message of LEGACY rewritten as an older graph recorded it."""
    store = typestore()
    with AnyReader([src]) as reader, BagWriter(dst, compress=True) as out:
        for c in reader.connections:
            out.add_topic(c.topic, tn.LEGACY_TOPIC_TYPES[c.topic] if c.topic in LEGACY else c.msgtype)
        for c, t, raw in reader.messages():
            if c.topic in LEGACY:
                old = LEGACY[c.topic](reader.deserialize(raw, c.msgtype))
                raw = bytes(store.serialize_cdr(old, old.__msgtype__))
            out.write(c.topic, t, raw)
    return dst


def test_a_legacy_rollout_bag_fills_the_same_transitions(tmp_path: Path) -> None:
    spaces = _spaces()
    typed = _typed_rollouts(tmp_path / "typed", spaces)
    legacy = _as_legacy(typed, tmp_path / "legacy")
    with AnyReader([legacy]) as reader:
        kinds = {c.topic: c.msgtype for c in reader.connections}
    assert kinds[tn.PARAM_DELTA] == "std_msgs/msg/Float64MultiArray"
    assert kinds[tn.REFINER_TRANSITION] == "diagnostic_msgs/msg/DiagnosticStatus"
    new, old = read_transitions(typed, spaces), read_transitions(legacy, spaces)
    assert len(new) == len(old) == 3
    for a, b in zip(new, old, strict=True):
        for field in a.__dataclass_fields__:
            np.testing.assert_array_equal(getattr(a, field), getattr(b, field), err_msg=field)
    assert [t.skill for t in new] == ["A", "A", "C"] and [t.terminated for t in new] == [False, True, False]


def _progress_bag(path: Path) -> Path:
    from skillgraph.bags.typestore import typestore as store

    ts = store().types
    steps = [("A", 0, 0, "", False, True), ("A", 0, 1, "", False, False), ("B", 1, 0, "A", True, False),
             ("", -1, 0, "B", False, False)]
    with BagWriter(path, compress=True) as out:
        out.add_topic(tn.SEQUENCER_PROGRESS, tn.TOPIC_TYPES[tn.SEQUENCER_PROGRESS])
        for i, (active, index, step, ended, ok, entering) in enumerate(steps):
            stamp = ts["builtin_interfaces/msg/Time"](sec=i, nanosec=0)
            msg = ts[tn.TOPIC_TYPES[tn.SEQUENCER_PROGRESS]](
                header=ts["std_msgs/msg/Header"](stamp=stamp, frame_id=""), task="AB", active_skill=active,
                skill_index=index, skill_count=2, step=step, state="done" if not active else "running",
                ended_skill=ended, ended_success=ok, entering=entering)
            out.write(tn.SEQUENCER_PROGRESS, i * 10**9, bytes(store().serialize_cdr(msg, msg.__msgtype__)))
    return path


def test_legacy_progress_reads_as_the_typed_one(tmp_path: Path) -> None:
    typed = _progress_bag(tmp_path / "typed")
    legacy = _as_legacy(typed, tmp_path / "legacy")
    new = list(progress_records(read_bag(typed)[tn.SEQUENCER_PROGRESS]))
    old = list(progress_records(read_bag(legacy)[tn.SEQUENCER_PROGRESS]))
    assert new == old and len(new) == 4
    assert new[2] == (2 * 10**9, {"task": "AB", "active": "B", "index": "1", "step": "0", "state": "running",
                                  "ended": "A:success", "entering": "0"})
    assert new[0][1]["entering"] == "1" and new[3][1]["ended"] == "B:failure"


def test_a_foreign_diagnostic_array_on_progress_is_skipped() -> None:
    ts = typestore().types
    two = ts["diagnostic_msgs/msg/DiagnosticArray"](
        header=ts["std_msgs/msg/Header"](stamp=ts["builtin_interfaces/msg/Time"](sec=0, nanosec=0), frame_id=""),
        status=[])
    assert progress_values(two) is None


@pytest.mark.parametrize("topic", sorted(LEGACY))
def test_every_legacy_type_is_recorded_in_the_wire_table(topic: str) -> None:
    assert tn.LEGACY_TOPIC_TYPES[topic] != tn.TOPIC_TYPES[topic]
    assert tn.TOPIC_TYPES[topic].startswith("skillgraph_interfaces/msg/")
