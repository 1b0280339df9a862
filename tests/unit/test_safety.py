"""The safety layer (``skillgraph.safety``): each limit acts, is counted, and nothing else changes."""

from __future__ import annotations

import numpy as np
import pytest

from policies import SKILLS_DIR
from skillgraph.errors import SkillgraphError
from skillgraph.executor_machine import ExecutorMachine, Target
from skillgraph.safety import LIMIT_COUNTERS, SafetyFilter, SafetyLimits
from skillgraph.skills.skill_file import load_skills
from skillgraph.wire.faults import FAULTS

HOME = np.array([0.35, 0.0, 0.25])
DT = 1 / 30


def _acted(f: SafetyFilter) -> dict[str, int]:
    return {k: v for k, v in f.counters.items() if v}


def test_a_target_within_every_limit_passes_bit_for_bit() -> None:
    f = SafetyFilter()
    for k in range(5):
        t = HOME + np.array([0.003, -0.002, 0.001]) * k
        out = f.filter(HOME + 0.001 * k, t)
        assert np.array_equal(out, t)
    assert _acted(f) == {}


def test_the_workspace_box_clamps_and_counts() -> None:
    f = SafetyFilter(SafetyLimits(max_lead_m=10.0))
    out = f.filter(HOME, np.array([0.35, 0.0, -0.5]))  # into the table
    assert out[2] == pytest.approx(0.005) and _acted(f) == {"safety_workspace": 1}


def test_a_far_target_is_shortened_to_the_lead() -> None:
    f = SafetyFilter()
    out = f.filter(HOME, HOME + np.array([0.0, 0.3, 0.0]))
    assert np.linalg.norm(out - HOME) == pytest.approx(0.06) and _acted(f) == {"safety_lead": 1}


def test_path_speed_and_acceleration_are_limited() -> None:
    f = SafetyFilter(SafetyLimits(max_lead_m=10.0, max_accel_m_s2=1e6))
    f.filter(HOME, HOME)
    out = f.filter(HOME, HOME + np.array([0.2, 0.0, 0.0]))  # 6 m/s asked
    assert out[0] - HOME[0] == pytest.approx(1.5 * DT) and _acted(f) == {"safety_speed": 1}
    g = SafetyFilter(SafetyLimits(max_lead_m=10.0, max_speed_m_s=100.0, max_accel_m_s2=6.0))  # 6.7 mm/step^2
    g.filter(HOME, HOME)
    g.filter(HOME, HOME + [0.01, 0, 0])  # a step of 1 cm
    out = g.filter(HOME, HOME)  # back: the step would change by 2 cm
    assert out[0] - (HOME[0] + 0.01) == pytest.approx(0.01 - 6.0 * DT**2) and _acted(g) == {"safety_accel": 1}


def test_the_estop_holds_the_measured_pose_until_released() -> None:
    f = SafetyFilter()
    f.engage(True)
    measured = HOME + [0.01, 0.0, 0.0]
    assert np.array_equal(f.filter(measured, HOME + [0.02, 0, 0]), measured)
    f.engage(False)
    assert np.array_equal(f.filter(measured, measured + [0.01, 0, 0]), measured + [0.01, 0, 0])
    assert _acted(f) == {"safety_estop_holds": 1}


def test_bad_limits_are_refused() -> None:
    with pytest.raises(SkillgraphError, match="min < max"):
        SafetyLimits(workspace_min_m=(0.5, 0, 0), workspace_max_m=(0.1, 1, 1))
    with pytest.raises(SkillgraphError, match="max_speed_m_s"):
        SafetyLimits(max_speed_m_s=0.0)


def test_the_executor_sends_every_target_through_it() -> None:
    m = ExecutorMachine(load_skills(SKILLS_DIR), lockstep=False)
    assert all(m.counters[k] == 0 for k in LIMIT_COUNTERS)
    m.on_active("A")
    m.safety.engage(True)
    (target,) = [o for o in m.on_pose(0, HOME, np.array([1.0, 0, 0, 0])) if isinstance(o, Target)]
    assert np.array_equal(target.pos, HOME) and np.array_equal(target.quat, [1.0, 0, 0, 0])
    assert m.counters["safety_estop_holds"] == 1


def test_the_workspace_is_the_controllers_own_and_its_clamps_are_no_fault() -> None:
    from sim_bridge.robot.panda import WORKSPACE_HIGH_M, WORKSPACE_LOW_M

    lim = SafetyLimits()
    assert np.array_equal(lim.workspace_min_m, WORKSPACE_LOW_M) and np.array_equal(lim.workspace_max_m,
                                                                                   WORKSPACE_HIGH_M)
    assert "safety_workspace" not in FAULTS  # pressing the button asks below the desk: routine
    assert set(LIMIT_COUNTERS) - {"safety_workspace"} <= set(FAULTS)


def test_a_target_after_skipped_states_is_allowed_the_time_between_them() -> None:
    # Free-running, the executor may answer every other state: 2 periods, twice the distance.
    f = SafetyFilter(SafetyLimits(max_lead_m=10.0))
    step_ns = round(DT * 1e9)
    f.filter(HOME, HOME, 0)
    far = HOME + [0.09, 0.0, 0.0]  # 0.09 m in 2 periods = 1.35 m/s: within 1.5 m/s
    assert np.array_equal(f.filter(HOME, far, 2 * step_ns), far)
    g = SafetyFilter(SafetyLimits(max_lead_m=10.0))
    g.filter(HOME, HOME, 0)
    assert not np.array_equal(g.filter(HOME, far, step_ns), far) and _acted(g) == {"safety_speed": 1}


def test_the_path_restarts_where_the_arm_is_after_a_jump_of_the_world() -> None:
    f = SafetyFilter()
    f.filter(HOME, HOME)
    moved = HOME + [0.0, 0.3, 0.0]  # a seeded reset put the arm 0.3 m away: no step of a path
    assert np.array_equal(f.filter(moved, moved + [0.01, 0, 0]), moved + [0.01, 0, 0])
    assert _acted(f) == {}
