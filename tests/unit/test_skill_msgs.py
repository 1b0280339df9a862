"""Round trips and malformed input for the skill-level messages (deltas, status, progress)."""

from __future__ import annotations

import numpy as np
import pytest

from msgs_py import convert, skill_msgs
from msgs_py.convert import ConversionError
from skillgraph.skills.refinement import FIELDS, N_FIELDS


def test_delta_round_trip_through_cdr():
    delta = np.random.default_rng(0).normal(size=4 * N_FIELDS) * 0.01
    msg = skill_msgs.delta_to_msg("B'", delta, 533_333_333)
    back = skill_msgs.msg_to_delta(convert.from_cdr(convert.to_cdr(msg), type(msg)))
    assert back.skill_id == "B'" and back.stamp_ns == 533_333_333 and back.n_components == 4
    np.testing.assert_array_equal(back.delta, delta)
    assert msg.layout.dim[1].label == "field;" + ",".join(FIELDS)


def _msg():
    return skill_msgs.delta_to_msg("A", np.zeros(2 * N_FIELDS), 0)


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
def test_malformed_delta_layouts_are_named(break_it, match):
    m = _msg()
    break_it(m)
    with pytest.raises(ConversionError, match=match):
        skill_msgs.msg_to_delta(m)


def test_delta_to_msg_refuses_bad_input():
    with pytest.raises(ConversionError, match="multiple"):
        skill_msgs.delta_to_msg("A", np.zeros(7), 0)
    with pytest.raises(ConversionError, match="skill id"):
        skill_msgs.delta_to_msg("A;x", np.zeros(N_FIELDS), 0)


def test_status_round_trip():
    msg = skill_msgs.status_to_msg("skill_executor", skill_msgs.STATUS_WARN, "running A", {"step": 3, "skill": "A"})
    level, name, text, values = skill_msgs.msg_to_status(convert.from_cdr(convert.to_cdr(msg), type(msg)))
    assert (level, name, text) == (skill_msgs.STATUS_WARN, "skill_executor", "running A")
    assert values == {"step": "3", "skill": "A"}


def test_progress_round_trip_and_malformed():
    p = skill_msgs.Progress(66_666_667, "C", 2, 17, "running")
    msg = skill_msgs.progress_to_msg(p, "ABCD")
    assert skill_msgs.msg_to_progress(convert.from_cdr(convert.to_cdr(msg), type(msg))) == p
    msg.status = []
    with pytest.raises(ConversionError, match="one status"):
        skill_msgs.msg_to_progress(msg)
    msg = skill_msgs.progress_to_msg(p, "ABCD")
    msg.status[0].values = msg.status[0].values[:2]
    with pytest.raises(ConversionError, match="malformed"):
        skill_msgs.msg_to_progress(msg)
