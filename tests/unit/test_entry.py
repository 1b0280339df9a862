"""Entry moves: the basin test, the lift-cross-descend transit, and that graph and in-process agree."""

from __future__ import annotations

import numpy as np
import pytest

from policies import SKILLS_DIR
from sim_bridge.tabletop import experts
from sim_bridge.tabletop.skill_rollout import run_skill
from sim_bridge.tabletop.skills import ENTRY, SSP_REGION
from sim_bridge.tabletop.transitions import raw_prefix, transition_start
from sim_bridge.tabletop.world import TabletopWorld
from skillgraph.executor_machine import ExecutorMachine, Target
from skillgraph.skills import manifold as mf
from skillgraph.skills.entry import EntryMove, EntrySpec, SkillMotion, needs_entry, rotate_toward
from skillgraph.skills.skill_file import load_skills

DOWN = np.array([1.0, 0.0, 0.0, 0.0])
SPEC = EntrySpec(position=(0.34, 0.0, 0.24))


@pytest.fixture(scope="module")
def skills():
    return load_skills(SKILLS_DIR)


def test_the_basin_is_the_box_around_the_entry_point_and_the_mode_overrides_it():
    inside, outside = np.array([0.38, 0.1, 0.26]), np.array([0.29, -0.33, 0.07])
    assert not needs_entry(inside, SPEC) and needs_entry(outside, SPEC)
    assert needs_entry(inside, SPEC, "always") and not needs_entry(outside, SPEC, "never")
    with pytest.raises(ValueError, match="entry mode 'sometimes'"):
        needs_entry(inside, SPEC, "sometimes")
    for bad in ({"position": (0.3, 0.0)}, {"position": (0.3, 0.0, np.nan)}, {"position": (0.3, 0, 0.2), "speed_m": 0},
                {"position": (0.3, 0, 0.2), "basin_half_extent_m": (0.1, -0.1, 0.1)}):
        with pytest.raises(ValueError, match="entry"):
            EntrySpec(**bad)


def test_the_entry_move_lifts_crosses_and_descends_at_bounded_speed():
    start = np.array([0.29, -0.33, 0.07])
    move = EntryMove(start, DOWN, SPEC)
    pos, targets = start.copy(), []
    while not move.done and len(targets) < 200:
        target, _ = move.step(pos, DOWN)
        assert np.linalg.norm(target - pos) <= SPEC.speed_m + 1e-12
        targets.append(target)
        pos = target  # a perfect tracker
    assert move.done and np.linalg.norm(pos - np.asarray(SPEC.position)) <= SPEC.tolerance_m
    path = np.array(targets)
    lift = path[path[:, 2] < SPEC.transit_z_m - SPEC.tolerance_m - 1e-9]
    first_cross = int(np.argmax(np.abs(path[:, 0] - start[0]) > 1e-9))
    assert np.all(path[:first_cross, :2] == start[:2])  # straight up before anything moves sideways
    assert path[first_cross - 1, 2] >= SPEC.transit_z_m - SPEC.tolerance_m
    assert len(lift) > 0 and 28 <= len(targets) <= 34  # 0.23 m up, 0.33 across, 0.06 down at 0.02 m a step


def test_the_entry_turns_toward_the_skills_orientation_at_a_bounded_rate():
    goal = mf.exp_map(DOWN[None], np.array([[0.0, 0.0, 0.5]]))[0]  # a 1 rad yaw
    q, angles = DOWN.copy(), []
    for _ in range(30):
        nxt = rotate_toward(q, goal, 0.06)
        angles.append(2 * float(np.linalg.norm(mf.log_map(q[None], nxt[None])[0])))
        q = nxt
    assert max(angles) <= 0.06 + 1e-9 and np.allclose(q, goal, atol=1e-9)


def test_a_motion_in_the_basin_is_gmr_and_one_outside_enters_first(skills):
    a = skills["A"]
    inside = np.array([0.36, 0.05, 0.25])
    motion = SkillMotion(inside, DOWN, SPEC)
    assert not motion.entering and motion.entry is None
    assert all(np.array_equal(x, y) for x, y in zip(motion.step(inside, a), a.step(inside), strict=True))
    outside = np.array([0.53, 0.34, 0.11])
    motion = SkillMotion(outside, DOWN, SPEC)
    assert motion.entering
    target, _ = motion.step(outside, a)
    assert target[2] > outside[2] and np.allclose(target[:2], outside[:2])  # lifting, not following A's field
    assert SkillMotion(outside, DOWN, None).entry is None  # no scene spec: never


def test_the_tabletop_entry_is_the_experts_transit():
    assert ENTRY.position == SSP_REGION.center_m and ENTRY.basin_half_extent_m == SSP_REGION.half_extent_m
    assert (ENTRY.transit_z_m, ENTRY.speed_m, ENTRY.turn_rad, ENTRY.tolerance_m) == (
        experts.TRANSIT_Z_M, experts.TRANSIT_SPEED_M, experts.TURN_SPEED_RAD, experts.TRANSIT_TOLERANCE_M)


def test_a_start_the_raw_skill_fails_from_is_entered_and_succeeds(skills):
    # A' then A (tuning seed 30000): the closed drawer leaves the hand on A's path, where GMR's
    # position-only field pushes instead of hooking the handle; with the entry move A succeeds.
    with TabletopWorld() as world:
        outcomes = {}
        for mode in ("never", "auto"):
            start = transition_start(world, "A'", "A", 30_000, raw_prefix(skills))
            assert start.feasible
            run = run_skill(world, skills["A"], entry=mode)
            outcomes[mode] = (run.success, run.entry_steps)
    assert outcomes["never"] == (False, 0)
    assert outcomes["auto"][0] and 30 <= outcomes["auto"][1] <= 60


def test_the_executor_machine_enters_as_the_in_process_motion_does(skills):
    # The same poses fed to the graph's executor and to the in-process motion give the same targets.
    m = ExecutorMachine(skills, lockstep=False, entry=ENTRY, log=lambda *_: None)
    m.on_active("A")
    start = np.array([0.53, 0.34, 0.11])
    local = SkillMotion(start, DOWN, ENTRY)
    pos, entering_seen = start.copy(), False
    for stamp in range(70):
        (target,) = [o for o in m.on_pose(stamp, pos, DOWN) if isinstance(o, Target)]
        expected = local.step(pos, skills["A"])
        assert np.array_equal(target.pos, expected[0]) and np.array_equal(target.quat, expected[1])
        entering_seen |= m.motion is not None and m.motion.entering
        pos = target.pos
    assert entering_seen and m.counters["entry_steps"] == local.entry_steps > 30
    m.on_active("D")  # a new skill decides again, from its own first pose
    assert m.motion is None
