"""The transition matrix: trials of skill Y started where skill X left the world, the
policy and the scripted expert on the same start (sim_bridge/tabletop/transition_trials.py,
``skillgraph-eval --transitions``)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from policies import SKILLS_DIR
from sim_bridge.tabletop.skill_rollout import RefinerHook, SkillRun, run_skill
from sim_bridge.tabletop.skills import SKILL_STEP_LIMIT
from sim_bridge.tabletop.transition_trials import parse_pair, run_transition_trial, summarize_pairs
from sim_bridge.tabletop.transitions import TRANSITION_PAIRS, raw_prefix, transition_start
from skillgraph.plots import plot_transitions
from skillgraph.sacngmm.policies import ZeroPolicy
from skillgraph.skills.skill_file import load_skills
from skillgraph_cli import evaluate

# D is short (~30-40 control steps) and B' after D works for the raw skill within 64 steps:
# a feasible trial of about a second.
FAST = dict(prev="D", skill="B'", seed=30_000, max_steps=64, expert_max_steps=64)


@pytest.fixture(scope="module")
def skills():
    return load_skills(SKILLS_DIR)


def _pose(world) -> np.ndarray:
    pos, quat = world.ee_pose()
    return np.concatenate([pos, quat])


@pytest.mark.slow  # two transition trials
def test_a_trial_is_deterministic_for_its_seed(world, skills):
    first = run_transition_trial(world, skills, **FAST)
    second = run_transition_trial(world, skills, **FAST)
    assert first.feasible and first.policy_success is not None and first.expert_success is not None
    assert first == second


def test_the_expert_starts_where_the_policy_started(world, skills):
    """The start rebuilt from the seed, after Y ran from the first build, is the same start."""
    prefix = raw_prefix(skills)
    start = transition_start(world, "D", "B'", 30_001, prefix, max_steps=64)
    pose, scene = _pose(world), world.scene_state()
    assert start.feasible and scene == start.scene
    run_skill(world, skills["B'"], 20)  # Y moves the world on ...
    again = transition_start(world, "D", "B'", 30_001, prefix, max_steps=64)  # ... the rebuild undoes it
    np.testing.assert_array_equal(_pose(world), pose)
    assert world.scene_state() == scene and again.scene == start.scene
    assert run_transition_trial(world, skills, "D", "B'", 30_001, max_steps=64, expert_max_steps=64).same_start


def _failing_prefix(world, sid: str, max_steps: int) -> SkillRun:
    scene = world.scene_state()
    return SkillRun(sid, False, max_steps, scene, scene)


def _idle_prefix(world, sid: str, max_steps: int) -> SkillRun:
    """'Succeeds' without moving anything: the scene keeps X's precondition."""
    scene = world.scene_state()
    return SkillRun(sid, True, 0, scene, scene)


def test_an_infeasible_start_is_reported_and_not_counted_as_a_failure(world, skills):
    failed = run_transition_trial(world, skills, "A", "D", 30_000, prefix=_failing_prefix)
    assert not failed.feasible and failed.why_infeasible == f"A failed after {SKILL_STEP_LIMIT} steps"
    assert failed.policy_success is None and failed.expert_success is None
    # B "done" without turning the bulb on: B' (bulb on) cannot start.
    no_pre = run_transition_trial(world, skills, "B", "B'", 30_000, prefix=_idle_prefix)
    assert not no_pre.feasible and "precondition" in no_pre.why_infeasible
    ok = run_transition_trial(world, skills, **FAST)
    summary = summarize_pairs([failed.to_dict(), no_pre.to_dict(), ok.to_dict(), failed.to_dict()])
    ad = summary["A>D"]
    assert (ad["trials"], ad["feasible"], ad["policy_successes"]) == (2, 0, 0)
    assert ad["policy_rate"] is None and ad["expert_rate"] is None
    assert ad["infeasible"] == {f"A failed after {SKILL_STEP_LIMIT} steps": 2}
    db = summary["D>B'"]
    assert db["feasible"] == 1 and db["policy_rate"] == float(ok.policy_success)


@pytest.mark.slow  # two transition trials
def test_a_refiner_hook_with_the_zero_delta_is_the_raw_skill(world, skills):
    raw = run_transition_trial(world, skills, **FAST)
    hooked = run_transition_trial(world, skills, hook=RefinerHook(world, ZeroPolicy(skills)), **FAST)
    assert hooked == raw


def test_pairs_parse_in_any_spelling():
    assert parse_pair("A>D") == ("A", "D")
    assert parse_pair("close_drawer>Bp") == ("A'", "B'")
    assert len(TRANSITION_PAIRS) == 42
    for bad in ("A", "A>B>C", "A>A", "A>X"):
        with pytest.raises(ValueError):
            parse_pair(bad)


def test_the_heatmap_is_written_for_every_pair(tmp_path):
    pairs = {f"{x}>{y}": {"prev": x, "skill": y, "feasible": 0 if x == "D" else 10,
                          "policy_successes": 5, "policy_rate": None if x == "D" else 0.5,
                          "expert_successes": 10, "expert_rate": None if x == "D" else 1.0}
             for x, y in TRANSITION_PAIRS}
    out = plot_transitions({"policy": "n-gmm", "params": {"seed_sets": [0]}, "pairs": pairs}, tmp_path / "t.png")
    assert out.stat().st_size > 10_000


def test_cli_bad_pair_is_refused(tmp_path, capsys):
    assert evaluate.main(["--transitions", "--pairs", "A>Q", "--out", str(tmp_path / "o")]) == 2
    assert "'Q'" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


@pytest.mark.slow
def test_eval_cli_transitions_small_run(tmp_path, capsys):
    out = tmp_path / "tr"
    rc = evaluate.main(["--transitions", "--pairs", "A>D", "D>B'", "--transition-trials", "2", "--seeds", "0",
                        "--workers", "1", "--out", str(out)])
    assert rc == 0
    result = json.loads((out / "transitions.json").read_text())
    assert list(result["pairs"]) == ["A>D", "D>B'"] == result["params"]["pairs"]
    assert result["params"]["seeds"] == {"0": [evaluate.TRANSITION_SEED_BASE, evaluate.TRANSITION_SEED_BASE + 1]}
    assert all(p["trials"] == 2 for p in result["pairs"].values())
    assert len(result["raw"]) == 4 and all(t["same_start"] in (True, None) for t in result["raw"])
    assert result["versions"]["numpy"] and result["policy"] == "n-gmm"
    assert (out / "transitions.png").stat().st_size > 10_000
    assert "Transitions below 80 %" in capsys.readouterr().out
