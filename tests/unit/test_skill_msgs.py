"""Round trips and malformed input for the skill-level messages (deltas, status, progress, result,
transitions): the typed ``skillgraph_interfaces`` messages the graph publishes, their CDR bytes
(``msgs_py.typed_cdr``) against rclpy's, and the labelled layouts of older bags, which the
readers still take."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from rclpy.serialization import serialize_message
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from msgs_py import convert, skill_msgs, typed_cdr
from msgs_py.convert import ConversionError
from skillgraph.bags.typestore import typestore
from skillgraph.errors import BagError
from skillgraph.sacngmm.rollout_bag import read_transition_fields, transition_fields
from skillgraph.skills.refinement import N_FIELDS
from skillgraph.wire.delta import delta_layout_labels
from skillgraph.wire.topics import TOPIC_TYPES

DELTA_TYPE = "skillgraph_interfaces/msg/ParamDelta"


def _padding_aside(ours: bytes, rclpy_bytes: bytes) -> bool:
    """Equal but where rclpy left its buffer's old bytes in alignment padding (ours are zero)."""
    return len(ours) == len(rclpy_bytes) and all(o == 0 for o, r in zip(ours, rclpy_bytes, strict=True) if o != r)


def test_delta_round_trip_through_rclpy_rosbags_and_our_cdr():
    delta = np.random.default_rng(0).normal(size=4 * N_FIELDS) * 0.01
    msg = skill_msgs.delta_to_msg("B'", delta, 533_333_333)
    back = skill_msgs.msg_to_delta(convert.from_cdr(convert.to_cdr(msg), type(msg)))
    assert back.skill_id == "B'" and back.stamp_ns == 533_333_333 and back.n_components == 4
    np.testing.assert_array_equal(back.delta, delta)
    ours = skill_msgs.delta_to_cdr("B'", delta, 533_333_333)
    assert _padding_aside(ours, serialize_message(msg))
    for parsed in (skill_msgs.cdr_to_delta(serialize_message(msg)), skill_msgs.cdr_to_delta(ours)):
        assert (parsed.skill_id, parsed.stamp_ns) == ("B'", 533_333_333)
        np.testing.assert_array_equal(parsed.delta, delta)
    decoded = typestore().deserialize_cdr(ours, DELTA_TYPE)  # what a bag reader gets
    assert decoded.skill == "B'" and decoded.n_components == 4 and decoded.fields_per_component == N_FIELDS
    np.testing.assert_array_equal(decoded.delta, delta)


@pytest.mark.parametrize("break_it, match", [
    (lambda m: setattr(m, "fields_per_component", 9), "fields_per_component 9"),
    (lambda m: setattr(m, "n_components", 3), "says 3 components"),
    (lambda m: setattr(m, "delta", [0.0] * 7), "carries 7"),
    (lambda m: setattr(m, "skill", ""), "names no skill"),
])
def test_malformed_typed_deltas_are_named_from_the_message_and_its_bytes(break_it, match):
    m = skill_msgs.delta_to_msg("A", np.zeros(2 * N_FIELDS), 0)
    break_it(m)
    with pytest.raises(ConversionError, match=match):
        skill_msgs.msg_to_delta(m)
    with pytest.raises(ConversionError, match=match):
        skill_msgs.cdr_to_delta(serialize_message(m))


@pytest.mark.parametrize("data", [b"", b"\x00\x01\x00\x00", skill_msgs.delta_to_cdr("A", np.zeros(10), 0)[:-5],
                                  b"\x00\x01\x00\x00" + b"\xff" * 64])
def test_bytes_that_are_no_delta_are_refused(data):
    with pytest.raises(ConversionError, match="ParamDelta CDR"):
        skill_msgs.cdr_to_delta(data)


def _legacy_delta(skill: str, delta: np.ndarray, stamp_ns: int) -> Float64MultiArray:
    """The labelled layout older bags hold on /skill/param_delta."""
    k = delta.size // N_FIELDS
    head, fields = delta_layout_labels(skill, stamp_ns)
    msg = Float64MultiArray(data=delta.tolist())
    msg.layout.dim = [MultiArrayDimension(label=head, size=k, stride=k * N_FIELDS),
                      MultiArrayDimension(label=fields, size=N_FIELDS, stride=N_FIELDS)]
    return msg


def test_a_legacy_delta_reads_as_the_typed_one():
    delta = np.arange(3 * N_FIELDS) / 100.0
    legacy = skill_msgs.msg_to_delta(_legacy_delta("C", delta, 99))
    typed = skill_msgs.msg_to_delta(skill_msgs.delta_to_msg("C", delta, 99))
    assert (legacy.skill_id, legacy.stamp_ns) == (typed.skill_id, typed.stamp_ns) == ("C", 99)
    np.testing.assert_array_equal(legacy.delta, typed.delta)


@pytest.mark.parametrize("break_it, match", [
    (lambda m: m.layout.dim.pop(), "2 dimensions"),
    (lambda m: setattr(m.layout.dim[1], "label", "field;a,b"), "field labels"),
    (lambda m: setattr(m.layout.dim[0], "label", "component;skill=A"), "component label"),
    (lambda m: setattr(m.layout.dim[0], "label", "component;skill=A;stamp_ns=x"), "not an integer"),
    (lambda m: setattr(m.layout.dim[0], "size", 3), "carries"),
    (lambda m: setattr(m.layout.dim[1], "stride", 9), "field dimension"),
    (lambda m: setattr(m, "data", [0.0] * 7), "carries"),
    (lambda m: setattr(m.layout, "data_offset", 1), "offset"),
])
def test_malformed_legacy_delta_layouts_are_named(break_it, match):
    m = _legacy_delta("A", np.zeros(2 * N_FIELDS), 0)
    break_it(m)
    with pytest.raises(ConversionError, match=match):
        skill_msgs.msg_to_delta(m)


def test_delta_to_msg_refuses_bad_input():
    with pytest.raises(ConversionError, match="multiple"):
        skill_msgs.delta_to_msg("A", np.zeros(7), 0)
    with pytest.raises(ConversionError, match="skill id"):
        skill_msgs.delta_to_cdr("", np.zeros(N_FIELDS), 0)


def test_status_round_trip():
    msg = skill_msgs.status_to_msg("skill_executor", skill_msgs.STATUS_WARN, "running A", {"step": 3, "skill": "A"})
    level, name, text, values = skill_msgs.msg_to_status(convert.from_cdr(convert.to_cdr(msg), type(msg)))
    assert (level, name, text) == (skill_msgs.STATUS_WARN, "skill_executor", "running A")
    assert values == {"step": "3", "skill": "A"}


@pytest.mark.parametrize("p", [skill_msgs.Progress(66_666_667, "C", 2, 17, "running"),
                               skill_msgs.Progress(5, "B'", 1, 0, "running", "A:failure", True),
                               skill_msgs.Progress(10**10, "", -1, 0, "done", "D:success")])
def test_progress_round_trips_through_rclpy_and_our_cdr(p):
    msg = skill_msgs.progress_to_msg(p, "AB'CD")
    assert msg.skill_count == 4 and msg.header.stamp.sec == p.stamp_ns // 10**9
    assert skill_msgs.msg_to_progress(convert.from_cdr(convert.to_cdr(msg), type(msg))) == p
    ours = skill_msgs.progress_to_cdr(p, "AB'CD")
    assert _padding_aside(ours, serialize_message(msg))
    assert skill_msgs.cdr_to_progress(serialize_message(msg)) == skill_msgs.cdr_to_progress(ours) == p
    decoded = typestore().deserialize_cdr(ours, TOPIC_TYPES["/sequencer/progress"])  # what a bag reader gets
    assert (decoded.ended_skill, decoded.entering) == (p.ended.partition(":")[0], p.entering)


@pytest.mark.parametrize("break_it, match", [
    (lambda m: setattr(m, "state", "exploded"), "state 'exploded'"),
    (lambda m: setattr(m, "skill_index", -1), "at index -1"),
    (lambda m: setattr(m, "active_skill", ""), "skill '' at index 2"),
])
def test_malformed_progress_is_named(break_it, match):
    msg = skill_msgs.progress_to_msg(skill_msgs.Progress(0, "C", 2, 3, "running"), "ABCD")
    break_it(msg)
    for parse in (skill_msgs.msg_to_progress, lambda m: skill_msgs.cdr_to_progress(serialize_message(m))):
        with pytest.raises(ConversionError, match=match):
            parse(msg)
    with pytest.raises(ConversionError, match="SequencerProgress CDR"):
        skill_msgs.cdr_to_progress(serialize_message(msg)[:20])


def test_result_round_trips_to_the_dict_the_sequencer_writes():
    result = {"task": "ABCD", "skills": [{"skill": "A", "success": True, "steps": 40},
                                         {"skill": "B", "success": False, "steps": 160}],
              "completed": 1, "max_steps": 160, "stop_on_failure": True}
    msg = skill_msgs.result_to_msg(result, 7_000_000_000)
    back = convert.from_cdr(convert.to_cdr(msg), type(msg))
    assert back.header.stamp.sec == 7 and skill_msgs.msg_to_result(back) == result


def test_transition_round_trips_through_a_bag_reader():
    fields = transition_fields(env=1, episode=2, decision=3, skill="C", episode_seed=-5, reward=0.1,
                               terminated=True, truncated=False, success=True, control_steps=9,
                               obs_stamp_ns=1_500_000_000, next_obs_stamp_ns=2_000_000_001)
    raw = convert.to_cdr(skill_msgs.transition_to_msg(fields))
    decoded = typestore().deserialize_cdr(raw, TOPIC_TYPES["/refiner/transition"])
    assert read_transition_fields(Path("bag"), 0, decoded) == fields
    decoded.reward = float("nan")
    with pytest.raises(BagError, match="message 0: reward nan is not finite"):
        read_transition_fields(Path("bag"), 0, decoded)


def test_typed_cdr_reader_refuses_a_bad_boolean_and_string():
    data = bytearray(typed_cdr.progress_cdr(typed_cdr.ProgressRecord(0, "T", "A", 0, 1, 0, "running", "", False,
                                                                     False)))
    data[-1] = 7
    with pytest.raises(ConversionError, match="boolean byte 7"):
        typed_cdr.parse_progress_cdr(bytes(data))
    data = bytearray(typed_cdr.delta_cdr(typed_cdr.DeltaRecord(0, "A", np.zeros(10), 1, 10)))
    data[12:16] = (10**6).to_bytes(4, "little")  # the skill string's length
    with pytest.raises(ConversionError, match="bad string length"):
        typed_cdr.parse_delta_cdr(bytes(data))
