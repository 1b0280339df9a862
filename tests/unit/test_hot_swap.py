"""Skills swapped while the executor runs (``ExecutorMachine.load``; the node's ``load_skill``):
from the skill's next start on, never mid-skill; versions are content hashes."""

from __future__ import annotations

import json

import numpy as np
import pytest

from policies import SKILLS_DIR
from skill_helpers import shifted
from skillgraph.errors import SkillgraphError
from skillgraph.executor_machine import ExecutorMachine, Target
from skillgraph.skills.skill_file import load_skills, skill_from_dict, skill_to_dict, skill_version

STEP_NS = 33_333_333
POS, QUAT = np.array([0.45, 0.0, 0.45]), np.array([1.0, 0.0, 0.0, 0.0])


@pytest.fixture()
def skills():
    return load_skills(SKILLS_DIR)


def _target(m: ExecutorMachine, stamp: int) -> np.ndarray:
    return next(o for o in m.on_pose(stamp, POS, QUAT) if isinstance(o, Target)).pos


def test_the_version_is_the_content_hash_and_ignores_metadata(skills) -> None:
    b = skills["B"]
    assert skill_version(b) == skill_version(skill_from_dict(json.loads(json.dumps(skill_to_dict(b)))))
    doc = skill_to_dict(b)
    doc["metadata"] = {"note": "refitted by hand"}
    assert skill_version(skill_from_dict(doc)) == skill_version(b)
    assert skill_version(shifted(b)) != skill_version(b) and len(skill_version(b)) == 16


def test_a_skill_not_running_is_replaced_at_once(skills) -> None:
    m = ExecutorMachine(skills, lockstep=False)
    new = shifted(skills["B"])
    assert m.load(new, skill_version(new)) == skill_version(skills["B"])
    assert m.versions["B"] == skill_version(new) and m.counters["skills_loaded"] == 1
    m.on_active("B")
    np.testing.assert_allclose(_target(m, 0), new.step(POS)[0])
    assert not np.allclose(new.step(POS)[0], skills["B"].step(POS)[0])


def test_a_running_skill_is_replaced_at_its_next_start_never_mid_skill(skills) -> None:
    m = ExecutorMachine(skills, lockstep=False)
    old, new = skills["B"], shifted(skills["B"], 0.01)
    m.on_active("B")
    np.testing.assert_allclose(_target(m, 0), old.step(POS)[0])
    m.load(new, skill_version(new))
    assert m.versions["B"] == skill_version(old)  # the running version, as /skill/status says
    np.testing.assert_allclose(_target(m, STEP_NS), old.step(POS)[0])  # mid-skill: unchanged
    m.on_active("C")
    m.on_active("B")  # B's next start
    assert m.versions["B"] == skill_version(new)
    np.testing.assert_allclose(_target(m, 2 * STEP_NS), new.step(POS)[0])


def test_a_swap_that_changes_k_or_replaces_nothing_is_refused(skills) -> None:
    m = ExecutorMachine(skills, lockstep=False)
    fewer = shifted(skills["B"], k=4)
    with pytest.raises(SkillgraphError, match="4 components, the loaded one 8"):
        m.load(fewer, skill_version(fewer))
    without_d = ExecutorMachine({k: v for k, v in skills.items() if k != "D"}, lockstep=False)
    with pytest.raises(SkillgraphError, match="no skill 'D' to replace"):
        without_d.load(skills["D"], skill_version(skills["D"]))
    assert m.counters["skills_loaded"] == 0 and m.versions["B"] == skill_version(skills["B"])


def test_the_next_version_is_the_waiting_one_while_the_running_one_keeps_its_own(skills) -> None:
    m = ExecutorMachine(skills, lockstep=False)
    new = shifted(skills["B"], 0.01)
    m.on_active("B")
    m.load(new, skill_version(new))
    assert m.versions["B"] == skill_version(skills["B"]) and m.next_version("B") == skill_version(new)
