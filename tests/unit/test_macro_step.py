"""The macro-step refinement routine: schedule, guarded policy call, field mask, apply."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from skillgraph.errors import DeltaError, UnknownSkillError
from skillgraph.sacngmm.macro_step import MacroStepError, MacroStepRefiner
from skillgraph.sacngmm.policies import RefinerObservation
from skillgraph.skills.refinement import MAX_POS_DELTA_M, N_FIELDS, RefinementSpace, rotation_free_mask
from skillgraph.skills.skill_file import load_skills

SKILLS = load_skills(Path(__file__).resolve().parents[2] / "policies" / "skills")
SID = "A"


class _Policy:
    """Answers ``answer`` (or raises it when it is an exception); counts its calls."""

    name = "test"

    def __init__(self, answer) -> None:
        self.answer, self.calls = answer, 0

    def act(self, obs: RefinerObservation) -> np.ndarray:
        self.calls += 1
        if isinstance(self.answer, Exception):
            raise self.answer
        return np.array(self.answer, dtype=float)


def _obs(sid: str = SID, step: int = 0) -> RefinerObservation:
    return RefinerObservation(sid, step, np.array([0.4, 0.0, 0.3]), np.array([1.0, 0.0, 0.0, 0.0]), None)


def _size(sid: str = SID) -> int:
    return RefinementSpace(SKILLS[sid]).size


def test_decisions_fall_at_multiples_of_the_macro_step():
    r = MacroStepRefiner(macro_step=16)
    assert [s for s in range(50) if r.is_decision(s)] == [0, 16, 32, 48]
    assert [s for s in range(12) if MacroStepRefiner(macro_step=5).is_decision(s)] == [0, 5, 10]
    assert all(MacroStepRefiner(macro_step=1).is_decision(s) for s in range(4))
    with pytest.raises(MacroStepError, match="macro_step"):
        MacroStepRefiner(macro_step=0)


def test_a_good_answer_passes_unchanged():
    answer = np.full(_size(), 0.01)
    r = MacroStepRefiner(_Policy(answer), skills=SKILLS)
    d = r.decide(_obs())
    assert d.skill_id == SID and d.warning is None and r.warnings == 0
    np.testing.assert_array_equal(d.delta, answer)


@pytest.mark.parametrize("answer, why", [
    (RuntimeError("boom"), "failed: RuntimeError"),
    (np.full(_size(), np.nan), "NaN/inf"),
    (np.r_[np.zeros(_size() - 1), np.inf], "NaN/inf"),
    (np.zeros(3), "3 values"),
])
def test_a_failing_or_non_finite_policy_falls_back_to_zero_with_a_warning(answer, why):
    r = MacroStepRefiner(_Policy(answer), skills=SKILLS)
    for n in (1, 2):
        d = r.decide(_obs(step=16 * n))
        np.testing.assert_array_equal(d.delta, np.zeros(_size()))
        assert why in d.warning and "zero delta" in d.warning
        assert r.warnings == n


def test_an_out_of_bounds_answer_is_clipped_with_a_warning():
    r = MacroStepRefiner(_Policy(np.full(_size(), 10.0)), skills=SKILLS)
    d = r.decide(_obs())
    assert "clipped" in d.warning and r.warnings == 1
    assert np.abs(d.delta.reshape(-1, N_FIELDS)[:, :6]).max() == pytest.approx(MAX_POS_DELTA_M)
    r.apply(SID, d.delta)  # within bounds: the executor's strict check accepts it


def test_the_mask_zeroes_its_fields_on_the_policy_and_the_action_path():
    mask = rotation_free_mask(SKILLS[SID])
    answer = np.full(_size(), 0.02)
    r = MacroStepRefiner(_Policy(answer), mask=mask, skills=SKILLS)
    rows = r.decide(_obs()).delta.reshape(-1, N_FIELDS)
    assert not rows[:, 6:9].any() and np.all(rows[:, :6] == 0.02) and np.all(rows[:, 9] == 0.02)
    act_rows = r.delta_from_action(SID, np.ones(_size())).reshape(-1, N_FIELDS)
    assert not act_rows[:, 6:9].any() and np.all(act_rows[:, :6] == MAX_POS_DELTA_M)
    # Unmasked, the same action moves the rotations.
    assert MacroStepRefiner(skills=SKILLS).delta_from_action(SID, np.ones(_size())).reshape(-1, N_FIELDS)[:, 6:9].all()
    with pytest.raises(MacroStepError, match="0 and 1"):
        MacroStepRefiner(mask=np.full(_size(), 0.5))
    with pytest.raises(DeltaError, match="mask"):
        MacroStepRefiner(_Policy(np.zeros(3)), mask=np.ones(3), skills=SKILLS).decide(_obs())


def test_apply_is_non_cumulative_and_never_touches_the_original():
    r = MacroStepRefiner(skills=SKILLS)
    original = SKILLS[SID].gmm.copy()
    d1 = r.delta_from_action(SID, np.full(_size(), 0.7))
    d2 = r.delta_from_action(SID, np.full(_size(), -0.3))
    r.apply(SID, d1)
    after_both = r.apply(SID, d2).gmm
    fresh = MacroStepRefiner(skills=SKILLS).apply(SID, d2).gmm
    for field in ("priors", "means_e", "means_q", "covs"):
        np.testing.assert_array_equal(getattr(after_both, field), getattr(fresh, field))
        np.testing.assert_array_equal(getattr(SKILLS[SID].gmm, field), getattr(original, field))
    zero = r.apply(SID, np.zeros(_size())).gmm
    np.testing.assert_array_equal(zero.means_e, original.means_e)
    with pytest.raises(DeltaError):
        r.apply(SID, np.full(_size(), 1.0))  # out of bounds: refused, not clipped


def test_spaces_are_built_once_and_an_unknown_skill_is_named_before_the_policy_runs():
    lazy = MacroStepRefiner(_Policy(np.zeros(_size("B"))))
    with pytest.raises(UnknownSkillError, match="'B'"):
        lazy.space("B")
    d = lazy.decide(_obs("B"), SKILLS["B"])  # the in-process hook hands the skill over on first use
    assert d.warning is None and lazy.space("B") is lazy.space("B", SKILLS["B"])
    policy = _Policy(np.zeros(_size()))
    r = MacroStepRefiner(policy, skills={SID: SKILLS[SID]})
    with pytest.raises(UnknownSkillError, match="'C'"):
        r.decide(_obs("C"))
    assert policy.calls == 0
    with pytest.raises(MacroStepError, match="policy"):
        MacroStepRefiner(skills=SKILLS).decide(_obs())
