"""The executor applies deltas through ``skillgraph.skills.refinement`` and validates each once.

A delta from the wire is validated on arrival (``ExecutorMachine.on_delta``) into a
``CheckedDelta``; that object is what the machine stores and applies, without a second check.
"""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest
from test_thin_nodes import Delta, Prog  # the parsed messages' stand-ins

from skillgraph.errors import DeltaError
from skillgraph.executor_machine import ExecutorMachine, Target
from skillgraph.sacngmm.macro_step import MACRO_STEP, MacroStepRefiner
from skillgraph.skills import refinement
from skillgraph.skills.refinement import CheckedDelta, RefinementSpace
from skillgraph.skills.skill_file import load_skills

REPO = Path(__file__).resolve().parents[2]
SKILLS = load_skills(REPO / "policies" / "skills")
POS, QUAT = np.array([0.45, 0.0, 0.45]), np.array([1.0, 0.0, 0.0, 0.0])


def _good(sid: str) -> np.ndarray:
    d = np.zeros(SKILLS[sid].n_components * refinement.N_FIELDS)
    d[0], d[7] = 0.01, 0.05
    return d


@pytest.fixture
def checks(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """Every RefinementSpace.check call, by skill."""
    calls: list[str] = []
    original = RefinementSpace.check

    def counted(self, delta, clip=False):
        calls.append(self.original.skill_id)
        return original(self, delta, clip=clip)

    monkeypatch.setattr(RefinementSpace, "check", counted)
    return calls


@pytest.mark.parametrize("lockstep", [True, False])
def test_a_delta_is_validated_once_on_its_way_to_the_pose_target(checks: list[str], lockstep: bool) -> None:
    m = ExecutorMachine(SKILLS, lockstep=lockstep, sync_refiner=lockstep, log=lambda _: None)
    if lockstep:
        m.on_progress(Prog(0, "C", 0, 0, "running"))
    else:
        m.on_active("C")
    m.on_delta(Delta("C", 0, _good("C")))
    targets = [o for o in m.on_pose(0, POS, QUAT) if isinstance(o, Target)]
    assert checks == ["C"] and m.counters["deltas_applied"] == 1
    # bit-identical to the refiner's rule, which validates the raw delta itself
    expected, _ = MacroStepRefiner(skills=SKILLS).apply("C", _good("C")).step(POS)
    np.testing.assert_array_equal(targets[0].pos, expected)


def test_a_bad_delta_is_refused_by_the_one_validation(checks: list[str]) -> None:
    m = ExecutorMachine(SKILLS, lockstep=False, log=lambda _: None)
    m.on_active("C")
    m.on_delta(Delta("C", 0, np.full(_good("C").size, np.nan)))
    m.on_delta(Delta("Z", 0, _good("C")))  # no such skill: refused before any check
    assert checks == ["C"] and m.counters["deltas_rejected"] == 2 and m.counters["deltas_applied"] == 0


def test_apply_takes_a_checked_delta_as_it_is_and_refuses_one_of_another_skill(checks: list[str]) -> None:
    space = RefinementSpace(SKILLS["C"])
    checked = space.validate(_good("C"))
    assert isinstance(checked, CheckedDelta) and checks == ["C"] and not checked.clipped
    assert not checked.values.flags.writeable  # validated: nobody changes it afterwards
    via_checked = space.apply(checked).skill.gmm
    assert checks == ["C"]  # applied without a second check
    direct = RefinementSpace(SKILLS["C"]).apply(_good("C")).skill.gmm  # raw: validated inside
    for name in ("priors", "means_e", "means_q", "covs"):
        np.testing.assert_array_equal(getattr(via_checked, name), getattr(direct, name))
    with pytest.raises(DeltaError, match="checked for skill 'C'"):
        RefinementSpace(SKILLS["A"]).apply(checked)


def test_the_executor_machine_needs_no_learning_module() -> None:
    tree = ast.parse((REPO / "src" / "skillgraph" / "executor_machine.py").read_text())
    imported = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    assert "skillgraph.skills.refinement" in imported
    assert not any(m and m.startswith("skillgraph.sacngmm") for m in imported)
    assert MACRO_STEP == refinement.MACRO_STEP == 16  # re-exported where the refiners import it
