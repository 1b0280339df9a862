"""The budget curves: points from evaluation results, means over seeds, who is ahead per budget."""

from __future__ import annotations

import json
from pathlib import Path

from skillgraph.skill_ids import EVAL_TASKS
from skillgraph_cli import budget_curves


def _result(folder: Path, scores: dict[str, float]) -> str:
    folder.mkdir(parents=True)
    per_task = {t: {"mean_completed": v, "std_over_seeds": 0.0} for t, v in scores.items()}
    (folder / "results.json").write_text(json.dumps({"policy": "sac-n-gmm", "per_task": per_task}))
    return str(folder)


def test_the_curves_count_the_tasks_each_method_is_ahead_on_with_ties_apart(tmp_path, capsys):
    base = dict.fromkeys(EVAL_TASKS, 3.5)
    shared = {**base, "ABCD": 3.9, "BACD": 3.9, "CBAD": 3.54}  # ahead on 2, CBAD within the tie
    per_skill = {**base, "DCBA": 3.8}  # ahead on 1
    args = []
    for seed in (1, 2):
        args += ["--point", "SAC-N-GMM", str(seed), "250000", _result(tmp_path / f"s{seed}", shared)]
        args += ["--point", "N-SAC-GMM", str(seed), "250000", _result(tmp_path / f"n{seed}", per_skill)]
    args += ["--point", "SAC-N-GMM", "1", "100000", _result(tmp_path / "s1-100k", base)]
    args += ["--baseline", "N-GMM", _result(tmp_path / "raw", base)]
    assert budget_curves.main([*args, "--out", str(tmp_path / "out")]) == 0
    summary = json.loads((tmp_path / "out" / "budget_curves.json").read_text())
    assert list(summary["over_seeds"]) == ["SAC-N-GMM", "N-SAC-GMM"]  # as first given: the first is compared first
    (row,) = summary["ahead"]  # only 250K has both methods
    assert row["interactions"] == 250000
    assert (row["SAC-N-GMM ahead"], row["N-SAC-GMM ahead"], row["ties"]) == (2, 1, 5)
    assert summary["over_seeds"]["SAC-N-GMM"]["100000"]["mean"] == 3.5
    assert summary["baseline"]["method"] == "N-GMM" and summary["baseline"]["mean"] == 3.5
    assert (tmp_path / "out" / "budget_curves.png").stat().st_size > 10_000


def test_a_result_without_the_eight_tasks_is_refused_by_name(tmp_path, capsys):
    folder = _result(tmp_path / "short", {"ABCD": 4.0})
    assert budget_curves.main(["--point", "X", "1", "1000", folder, "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "short/results.json: no result for tasks" in err and "BACD" in err
