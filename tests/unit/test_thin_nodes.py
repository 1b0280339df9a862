"""The lockstep nodes stay thin: their mechanics live once, ROS-free, in the core.

Each node file here parses, feeds a core class and publishes what it answers; the state
machines are tested below without a DDS graph: the stamp-keyed join
(``skillgraph.wire.stamp_join``), the executor's lockstep/speculation/watchdog
(``skillgraph.executor_machine``), the sim's target rule (``skillgraph.sim_stepper``) and the
SAC-Q bridge's episode bookkeeping (``skillgraph.wire.sacq_episodes``).
"""

from __future__ import annotations

import ast
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from skillgraph.errors import SkillgraphError
from skillgraph.executor_machine import ExecutorMachine, HeldProgress, Status, Target
from skillgraph.sim_stepper import SimStepper
from skillgraph.skills.skill_file import load_skills
from skillgraph.wire.faults import FUTURE_MARGIN_NS, RejectLog
from skillgraph.wire.sacq_episodes import SacqEpisodes, format_result
from skillgraph.wire.stamp_join import StampJoin, Verdict

REPO = Path(__file__).resolve().parents[2]
SKILLS_DIR = REPO / "policies" / "skills"
STEP_NS = round(1e9 / 30)
THIN_NODES = ("skill_executor_node.py", "skill_refiner_node.py", "sim_bridge_node.py", "sacq_bridge_node.py",
              "kitchen_bridge_node.py", "kitchen_expert_node.py", "sequencer_node.py")
MAX_NODE_LINES, MAX_FUNCTION_LINES = 200, 80


# ------------------------------------------------------------------ the size rule

@pytest.mark.parametrize("name", THIN_NODES)
def test_a_lockstep_node_file_is_thin(name: str) -> None:
    path = REPO / "ros_nodes" / name
    text = path.read_text()
    assert len(text.splitlines()) <= MAX_NODE_LINES, f"{name}: {len(text.splitlines())} lines"
    long = [f"{node.name} ({node.end_lineno - node.lineno + 1} lines)" for node in ast.walk(ast.parse(text))
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef)
            and node.end_lineno - node.lineno + 1 > MAX_FUNCTION_LINES]
    assert not long, f"{name}: functions over {MAX_FUNCTION_LINES} lines: {long}"


# ------------------------------------------------------------------ the stamp join

def test_the_first_message_per_stamp_wins_and_a_different_second_is_a_duplicate() -> None:
    join = StampJoin(("a",))
    assert join.offer("a", 5, "x", same=str.__eq__) is Verdict.KEPT
    assert join.offer("a", 5, "x", same=str.__eq__) is Verdict.REPEAT
    assert join.offer("a", 5, "y", same=str.__eq__) is Verdict.DUPLICATE
    assert join.offer("a", 5, "x") is Verdict.DUPLICATE  # without `same` every second one is
    assert join.get("a", 5) == "x"


def test_stale_is_for_a_step_answered_and_future_is_far_ahead_of_the_newest_state() -> None:
    join = StampJoin(("state", "b"))
    assert join.offer("b", 10**15, 1) is Verdict.KEPT  # before the first state nothing is future
    assert join.is_future(FUTURE_MARGIN_NS, unclocked_ok=False)  # ... unless the margin counts from -1
    assert join.offer("state", 100, "s", clock=True) is Verdict.KEPT and join.newest == 100
    assert join.offer("b", 100 + FUTURE_MARGIN_NS, 2) is Verdict.KEPT
    assert join.offer("b", 101 + FUTURE_MARGIN_NS, 3) is Verdict.FUTURE
    got = join.answer(100)
    assert got == {"state": "s", "b": None} and join.answered == 100
    assert join.offer("b", 100, 4) is Verdict.STALE and join.offer("b", 99, 4) is Verdict.STALE
    assert join.stamps("b") == [100 + FUTURE_MARGIN_NS, 10**15]  # newer ones stay; older dropped


def test_the_join_is_bounded_and_says_what_it_pushed_out() -> None:
    evicted: list[tuple[str, int]] = []
    oldest = StampJoin(("a",), max_stored=3, on_evict=lambda s, t, v: evicted.append((s, t)))
    newest = StampJoin(("a",), max_stored=3, evict_newest=True)
    for t in range(1000):
        oldest.keep("a", t, t)
        newest.keep("a", t, t)
    assert oldest.stamps("a") == [997, 998, 999] and len(evicted) == 997 and evicted[0] == ("a", 0)
    assert newest.stamps("a") == [0, 1, 2]  # the step waited on (the oldest) is never pushed out


def test_due_gives_complete_steps_in_order_skips_gone_ones_and_waits_for_the_rest() -> None:
    join = StampJoin(("decision", "pose"))
    for t in (10, 20, 30):
        join.keep("decision", t, f"d{t}")
    join.keep("pose", 10, "p10")
    join.keep("pose", 25, "p25")  # 20's pose never came (a newer one did); 30's may still come
    assert list(join.due("decision", ("pose",))) == [(10, {"decision": "d10", "pose": "p10"}, True),
                                                      (20, {"decision": "d20", "pose": None}, False)]
    assert join.stamps("decision") == [30]


# ------------------------------------------------------------------ the executor's machine

@dataclass(frozen=True)
class Prog:  # msgs_py.skill_msgs.Progress's fields
    stamp_ns: int
    active: str
    index: int
    step: int
    state: str
    ended: str = ""


@dataclass(frozen=True)
class Delta:  # msgs_py.skill_msgs.ParamDelta's fields
    skill_id: str
    stamp_ns: int
    delta: np.ndarray


@pytest.fixture(scope="module")
def skills():
    return load_skills(SKILLS_DIR)


class Clock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def _machine(skills, **kw):
    clock, logged = Clock(), []
    return ExecutorMachine(skills, log=logged.append, clock=clock, **kw), clock, logged


def _targets(out) -> list[Target]:
    return [o for o in out if isinstance(o, Target)]


POS, QUAT = np.array([0.45, 0.0, 0.45]), np.array([1.0, 0.0, 0.0, 0.0])


def test_lockstep_answers_a_state_once_its_progress_came_and_speculates_meanwhile(skills) -> None:
    m, _, _ = _machine(skills)
    assert m.on_progress(Prog(0, "A", 0, 0, "running")) == []  # no state yet
    out = m.on_pose(0, POS, QUAT)
    assert [t.stamp_ns for t in _targets(out)] == [0] and _targets(out)[0].gripper
    assert isinstance(out[0], Status) and out[0].values["skill"] == "A"  # the activation, before the target
    assert m.on_pose(STEP_NS, POS, QUAT) == []  # waits for its progress, computing A's target meanwhile
    out = m.on_progress(Prog(STEP_NS, "A", 0, 1, "running"))
    expected, _ = skills["A"].step(POS)
    np.testing.assert_allclose(_targets(out)[0].pos, expected)
    assert m.counters["speculated_targets"] == 1 and m.counters["steps"] == 2
    assert m.on_pose(0, POS, QUAT) == [] and m.counters["repeated_states"] == 1  # answered already
    m.on_progress(Prog(0, "B", 0, 0, "running"))  # for a step answered: nothing, not even counted
    assert m.counters["duplicate_progress"] == 0 and m.active == "A"


def test_a_second_different_progress_and_far_future_stamps_are_counted(skills) -> None:
    m, _, _ = _machine(skills)
    m.on_progress(Prog(0, "A", 0, 0, "running"))
    m.on_pose(0, POS, QUAT)
    m.on_progress(Prog(STEP_NS, "A", 0, 1, "running"))
    m.on_progress(Prog(STEP_NS, "A", 0, 1, "running"))  # the same again: harmless
    m.on_progress(Prog(STEP_NS, "B", 1, 0, "running"))
    assert m.counters["duplicate_progress"] == 1
    m.on_pose(10**15, POS, QUAT)
    m.on_progress(Prog(10**15, "A", 0, 2, "running"))
    assert m.counters["future_stamps"] == 2
    m.on_pose(STEP_NS, POS, QUAT)
    assert m.active == "A" and m.counters["steps"] == 2  # the first progress for the step counted


def test_synced_deltas_first_good_one_wins_then_duplicate_stale_and_malformed(skills) -> None:
    m, _, _ = _machine(skills, sync_refiner=True)
    size = skills["C"].n_components * 10
    good = np.zeros(size)
    good[0] = 0.01
    m.on_progress(Prog(0, "C", 0, 0, "running"))
    m.on_delta(Delta("C", 0, np.full(size, np.nan)))
    m.on_delta(Delta("C", 0, good))
    m.on_delta(Delta("C", 0, -good))
    out = m.on_pose(0, POS, QUAT)
    from skillgraph.sacngmm.macro_step import MacroStepRefiner

    expected, _ = MacroStepRefiner(skills=skills).apply("C", good).step(POS)
    np.testing.assert_allclose(_targets(out)[0].pos, expected, atol=1e-12)
    m.on_delta(Delta("C", 0, good))
    assert {k: m.counters[k] for k in ("deltas_applied", "duplicate_deltas", "stale_deltas", "deltas_rejected")} == {
        "deltas_applied": 1, "duplicate_deltas": 1, "stale_deltas": 1, "deltas_rejected": 1}


def test_the_watchdog_waits_for_the_first_progress_then_gives_up_after_the_timeout(skills) -> None:
    m, clock, logged = _machine(skills, wait_timeout_s=10.0)
    m.on_pose(0, POS, QUAT)
    clock.now = 100.0
    assert m.watchdog() == [] and m.counters["wait_timeouts"] == 0  # the sequencer is still starting
    m.on_progress(Prog(0, "A", 0, 0, "running"))
    m.on_pose(STEP_NS, POS, QUAT)
    clock.now = 105.0
    assert m.watchdog() == []
    clock.now = 110.5
    out = m.watchdog()
    assert [t.stamp_ns for t in _targets(out)] == [STEP_NS] and m.counters["wait_timeouts"] == 1
    assert "no progress/delta within 10.0 s" in logged[-1] and m.active == "A"
    m.on_progress(Prog(2 * STEP_NS, "", -1, 0, "done"))
    m.on_pose(3 * STEP_NS, POS, QUAT)  # after "done": held at once, not a timeout
    assert [t.stamp_ns for t in _targets(m.watchdog())] == [3 * STEP_NS] and m.counters["wait_timeouts"] == 1
    assert HeldProgress(0, "A", -1, 0, "running").index == -1


def test_free_mode_answers_every_state_with_the_skill_named_last(skills) -> None:
    m, _, _ = _machine(skills, lockstep=False)
    assert [t.stamp_ns for t in _targets(m.on_pose(0, POS, QUAT))] == [0]  # idle: hold
    m.on_active(" B ")
    m.on_active("Z")
    assert m.active == "B" and m.counters["unknown_skills"] == 1
    np.testing.assert_allclose(_targets(m.on_pose(STEP_NS, POS, QUAT))[0].pos, skills["B"].step(POS)[0])


# ------------------------------------------------------------------ the sim's target rule

class FakeWorld:
    """A sim that records the targets (``taken``) and gripper commands (``grips``) it stepped on."""

    def __init__(self) -> None:
        self.sim_time_ns, self.control_steps, self.taken, self.grips = 0, 0, [], []

    def step(self, pos, quat, gripper_m: float) -> None:
        if not np.all(np.isfinite(pos)):
            raise SkillgraphError("not finite")
        self.taken.append(tuple(pos))
        self.grips.append(gripper_m)
        self.control_steps += 1
        self.sim_time_ns = self.control_steps * STEP_NS


def test_the_sim_takes_the_target_of_its_state_and_counts_the_rest() -> None:
    world, clock, logged = FakeWorld(), Clock(), []
    s = SimStepper(world, (POS, QUAT), RejectLog(logged.append), timeout_s=10.0, log=logged.append, clock=clock)
    clock.now = 0.6
    assert s.watchdog()  # no command yet: say the state again
    assert s.on_target(0, POS + 0.01, QUAT) and world.sim_time_ns == STEP_NS
    assert not s.on_target(0, POS, QUAT) and s.counters["duplicate_targets"] == 1
    assert not s.on_target(5 * STEP_NS, POS, QUAT) and s.counters["stale_targets"] == 1
    s.published()
    clock.now = 5.0
    assert not s.watchdog()
    clock.now = 11.0
    assert s.watchdog() and s.counters["timeouts"] == 1 and world.taken[-1] == tuple(POS + 0.01)
    s.step(np.array([np.nan, 0, 0]), QUAT)  # refused by the world: the last good target holds
    assert s.counters["malformed_targets"] == 1 and world.taken[-1] == tuple(POS + 0.01)
    assert s.counters["steps"] == 3


def test_a_paired_step_waits_for_its_gripper_command_too() -> None:
    world, clock, logged = FakeWorld(), Clock(), []
    s = SimStepper(world, (POS, QUAT), RejectLog(logged.append), timeout_s=10.0, log=logged.append, clock=clock,
                   pair_gripper=True)
    assert not s.on_target(0, POS + 0.01, QUAT) and world.sim_time_ns == 0  # its gripper is on its way
    assert s.on_gripper(0.03) and world.sim_time_ns == STEP_NS and s.gripper_m == 0.03  # now it steps
    assert not s.on_gripper(0.02)  # the next step's gripper first: no target yet
    assert s.on_target(STEP_NS, POS, QUAT) and world.sim_time_ns == 2 * STEP_NS  # and then its target steps
    assert not s.on_target(2 * STEP_NS, POS, QUAT)  # a target without its gripper waits...
    s.published()
    clock.now = 11.0
    assert s.watchdog() and s.counters["timeouts"] == 1 and world.control_steps == 3  # ...at most the timeout
    assert "no gripper command for step 2" in logged[-1]
    free = SimStepper(FakeWorld(), (POS, QUAT), RejectLog(logged.append), free=True, pair_gripper=True)
    assert not free.pair_gripper  # free-running takes the latest of each


# ------------------------------------------------------------------ the SAC-Q bridge's bookkeeping

def test_sacq_episodes_tell_a_harmless_repeat_from_an_unexpected_action() -> None:
    ep = SacqEpisodes("stack", "stacked", ("reach", "stack"), seed=7, episodes=2)
    ep.start()
    assert ep.judge(0, 0) is None
    ep.republished()
    assert ep.judge(0, 1) == "unexpected_actions"  # not yet observed
    ep.stepped(np.array([1.0, 0.0]))
    assert ep.judge(0, 0) == "stale"  # the actor's second answer to the republished observation
    assert ep.end(False, []) == "episode 0: not stacked (fired: ['reach'])"
    assert ep.judge(0, 1) == "stale" and ep.seed == 8 and not ep.done  # the final observation's answer
    ep.start()
    ep.stepped(np.array([0.0, 1.0]))
    ep.end(True, [])
    assert ep.done and ep.counters == {"steps": 2, "malformed": 0, "stale": 2, "unexpected_actions": 1,
                                       "republished": 1}
    result = ep.result()
    assert result["stack_success_rate"] == 0.5 and result["episodes"][1] == {
        "episode": 1, "seed": 8, "steps": 1, "stacked_at_end": True, "reach_fired": False, "stack_fired": True}
    assert format_result(result).splitlines()[0] == "stacking: 1/2 episodes stacked at the end"


def test_the_bridge_nodes_still_offer_format_result() -> None:
    pytest.importorskip("rclpy")
    from ros_nodes import assembly_bridge_node, sacq_bridge_node, stack_bridge_node

    assert sacq_bridge_node.format_result is format_result is stack_bridge_node.format_result
    assert assembly_bridge_node.format_result is format_result
