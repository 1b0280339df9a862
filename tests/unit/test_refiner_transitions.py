"""The graph refiner's transitions: decisions closed by the next decision or by the skill's end."""

from __future__ import annotations

import pytest

from skillgraph.errors import SkillgraphError
from skillgraph.sacngmm.transitions import RefinerTransitions, parse_ended

DT = 1_000


def test_decisions_chain_and_the_end_carries_the_outcome():
    tr = RefinerTransitions(seed=7, control_dt_ns=DT)
    assert tr.decision("A", 0, 0, 0) == []
    (t,) = tr.decision("A", 0, 16, 16 * DT)
    assert (t["obs_stamp_ns"], t["next_obs_stamp_ns"], t["reward"], t["terminated"], t["truncated"]) == (
        0, 16 * DT, 0.0, False, False)
    (t,) = tr.ended("A", True, 21 * DT)
    assert t["reward"] == 10.0 and t["terminated"] and not t["truncated"] and t["control_steps"] == 21
    assert (t["episode"], t["decision"], t["episode_seed"]) == (0, 1, 7)
    tr.decision("B", 1, 0, 21 * DT)
    (t,) = tr.ended("B", False, 149 * DT)  # step limit: truncated, no reward
    assert t["truncated"] and not t["terminated"] and t["reward"] == 0.0 and t["control_steps"] == 128


def test_an_end_without_a_decision_or_a_skill_switch_without_an_end():
    tr = RefinerTransitions(control_dt_ns=DT)
    assert tr.ended("A", True, 5 * DT) == []  # nothing pending
    tr.decision("A", 0, 0, 0)
    assert tr.ended("B", True, 5 * DT) == []  # not the pending skill's end
    assert tr.decision("C", 1, 0, 9 * DT) == [] and tr.dropped == 1


@pytest.mark.parametrize("text, want", [("", None), ("A:success", ("A", True)), ("A':failure", ("A'", False))])
def test_parse_ended(text, want):
    assert parse_ended(text) == want


@pytest.mark.parametrize("bad", ["A", "A:maybe", ":success"])
def test_parse_ended_refuses_malformed(bad):
    with pytest.raises(ValueError, match="ended"):
        parse_ended(bad)


def test_eval_compare_plots_results_with_different_task_sets(tmp_path, capsys):
    """skillgraph-eval --compare: tasks the results share, one series per label (not per policy)."""
    import json

    from skillgraph_cli.evaluate import compare

    def result(label, tasks):
        return {"policy": "sac-n-gmm", "label": label,
                "per_task": {t: {"mean_completed": 1.5, "std_over_seeds": 0.1} for t in tasks},
                "per_skill": {s: {"success_rate": 0.9} for s in ("A", "B")}}
    for name, tasks in (("full", ["AB", "BA", "ABA'"]), ("short", ["AB", "BA"])):
        (tmp_path / f"{name}.json").write_text(json.dumps(result(name, tasks)))
    assert compare([tmp_path / "full.json", tmp_path / "short.json"], tmp_path / "out") == 0
    assert (tmp_path / "out" / "tasks.png").stat().st_size > 1000
    out = capsys.readouterr().out
    assert "full" in out and "short" in out and "ABA'" in out  # the table lists every task, '-' where missing


def test_eval_compare_names_results_of_one_label_by_their_folders(tmp_path, capsys):
    """Two "sac-n-gmm" results (the recipe and a variant) stay two series, named by folder."""
    import json

    from skillgraph_cli.evaluate import compare

    for name, mean in (("sac-n-gmm", 1.0), ("sac-n-gmm-chain", 2.0)):
        (tmp_path / name).mkdir()
        (tmp_path / name / "results.json").write_text(json.dumps(
            {"policy": "sac-n-gmm", "label": "sac-n-gmm", "per_task": {"AB": {"mean_completed": mean,
                                                                               "std_over_seeds": 0.0}},
             "per_skill": {"A": {"success_rate": 0.9}}}))
    assert compare([tmp_path / "sac-n-gmm", tmp_path / "sac-n-gmm-chain"], tmp_path / "out") == 0
    out = capsys.readouterr().out
    assert "sac-n-gmm-chain" in out and "1.00" in out and "2.00" in out
    (tmp_path / "x").mkdir()
    (tmp_path / "x" / "a.json").write_text((tmp_path / "sac-n-gmm" / "results.json").read_text())
    (tmp_path / "x" / "b.json").write_text((tmp_path / "sac-n-gmm" / "results.json").read_text())
    with pytest.raises(SkillgraphError, match="share a name"):
        compare([tmp_path / "x" / "a.json", tmp_path / "x" / "b.json"], tmp_path / "out2")
