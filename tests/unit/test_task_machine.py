"""The task state machine, on its own: scenes are plain numbers, the judge a rule on them."""

from __future__ import annotations

import pytest

from skillgraph.task_machine import SkillResult, TaskMachine, TaskMachineError


def _judge_by_marks(marks: dict[str, set[int]]):
    """Skill ``s`` succeeds at the scenes in ``marks[s]`` (a scene here is just its step)."""
    calls = []

    def judge(skill: str, start, scene) -> bool:
        calls.append((skill, start, scene))
        return scene in marks.get(skill, set())

    judge.calls = calls
    return judge


def _run(machine: TaskMachine, n_steps: int) -> list:
    """Feed scenes 0..n_steps (scene = step); the machine's reports."""
    return [machine.feed(step, step) for step in range(n_steps + 1)]


def test_first_scene_starts_the_first_skill_unjudged():
    judge = _judge_by_marks({"A": {0}})
    m = TaskMachine(["A", "B"], judge, max_steps=10)
    assert not m.started and m.active == "A"
    now = m.feed(0, 0)
    assert (now.active, now.index, now.skill_step, now.started, now.ended, now.done) == ("A", 0, 0, True, None, False)
    assert judge.calls == [] and m.start_scene == 0


def test_success_moves_on_from_that_step_and_scene():
    judge = _judge_by_marks({"A": {5}, "B": {8}})
    m = TaskMachine(["A", "B"], judge, max_steps=10)
    reports = _run(m, 8)
    at5 = reports[5]
    assert at5.ended == SkillResult("A", True, 5) and at5.ended_label == "A:success"
    assert (at5.active, at5.index, at5.skill_step, at5.started, at5.done) == ("B", 1, 0, True, False)
    assert reports[6].skill_step == 1 and reports[6].active == "B"
    # B is judged from its own start: the scene of the step A ended.
    assert judge.calls[-1] == ("B", 5, 8)
    assert reports[8].finished and reports[8].done and reports[8].active == "" and reports[8].index == -1
    assert m.results == [SkillResult("A", True, 5), SkillResult("B", True, 3)] and m.completed == 2


def test_timeout_at_max_steps_fails_and_stops():
    m = TaskMachine(["A", "B"], _judge_by_marks({}), max_steps=4)
    reports = _run(m, 4)
    assert [r.ended for r in reports[:4]] == [None] * 4
    assert reports[3].skill_step == 3 and not reports[3].done
    assert reports[4].ended == SkillResult("A", False, 4) and reports[4].ended_label == "A:failure"
    assert reports[4].finished and m.results == [SkillResult("A", False, 4)] and m.completed == 0


def test_success_at_exactly_max_steps_is_a_success():
    m = TaskMachine(["A"], _judge_by_marks({"A": {4}}), max_steps=4)
    assert _run(m, 4)[-1].ended == SkillResult("A", True, 4)


def test_stop_on_failure_false_runs_on():
    m = TaskMachine(["A", "B", "C"], _judge_by_marks({"B": {5}}), max_steps=3, stop_on_failure=False)
    reports = _run(m, 8)
    assert reports[3].ended == SkillResult("A", False, 3) and reports[3].active == "B" and not reports[3].done
    assert reports[5].ended == SkillResult("B", True, 2) and reports[5].active == "C"
    assert reports[8].ended == SkillResult("C", False, 3) and reports[8].finished
    assert [r.success for r in m.results] == [False, True, False]
    assert m.completed == 0  # in order before the first failure, whatever came after


def test_completed_counts_skills_in_order_before_the_first_failure():
    m = TaskMachine(["A", "B", "C", "D"], _judge_by_marks({"A": {1}, "B": {2}, "D": {9}}), max_steps=3,
                    stop_on_failure=False)
    _run(m, 12)
    assert [(r.skill, r.success) for r in m.results] == [("A", True), ("B", True), ("C", False), ("D", False)]
    assert m.completed == 2


def test_ended_is_reported_exactly_at_the_step_a_skill_ends():
    m = TaskMachine(["A", "B"], _judge_by_marks({"A": {3}, "B": {7}}), max_steps=10)
    reports = _run(m, 7)
    assert [r.step for r in reports if r.ended is not None] == [3, 7]
    assert [r.ended_label for r in reports] == ["", "", "", "A:success", "", "", "", "B:success"]
    assert [r.step for r in reports if r.started] == [0, 3]


def test_steps_count_from_the_fed_index_even_with_gaps():
    m = TaskMachine(["A"], _judge_by_marks({}), max_steps=10)
    m.feed(100, "s0")
    assert m.feed(104, "s1").skill_step == 4
    assert m.feed(110, "s2").ended == SkillResult("A", False, 10)


def test_feeding_after_done_reports_done_and_judges_nothing():
    judge = _judge_by_marks({"A": {2}})
    m = TaskMachine(["A"], judge, max_steps=5)
    _run(m, 2)
    n_calls = len(judge.calls)
    later = m.feed(3, 3)
    assert (later.active, later.index, later.skill_step, later.started, later.ended, later.done) == (
        "", -1, 0, False, None, True)
    assert not later.finished and later.ended_label == ""
    assert len(judge.calls) == n_calls and m.results == [SkillResult("A", True, 2)]


def test_bad_construction_and_steps_out_of_order_are_refused():
    with pytest.raises(TaskMachineError, match="no skills"):
        TaskMachine([], _judge_by_marks({}), max_steps=5)
    with pytest.raises(TaskMachineError, match="max_steps"):
        TaskMachine(["A"], _judge_by_marks({}), max_steps=0)
    m = TaskMachine(["A"], _judge_by_marks({}), max_steps=5)
    m.feed(3, 3)
    with pytest.raises(TaskMachineError, match="step 3 fed after step 3"):
        m.feed(3, 3)


def test_the_result_table_lists_each_skill_and_the_count():
    from skillgraph.task_machine import format_result

    table = format_result({"task": "AB", "completed": 1, "skills": [{"skill": "A", "success": True, "steps": 40},
                                                                   {"skill": "B", "success": False, "steps": 128}]})
    lines = table.splitlines()
    assert lines[0] == "task AB: 1/2 skills completed"
    assert lines[2].split() == ["1", "A", "success", "40"] and lines[3].split() == ["2", "B", "FAILED", "128"]
