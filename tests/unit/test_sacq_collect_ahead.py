"""SAC-Q collection ahead of the updates (``--collect-ahead``): the next round of episodes goes
out to the workers before this round's updates, so both overlap. The run stays a pure
function of its seeds, keeps the update-to-data ratio, and a resumed run equals one that
was never stopped (no round is in flight at a checkpoint)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow  # worker processes, each with its own PyBullet env


def _train(tmp_path: Path, name: str, *extra: str) -> tuple[int, list[dict]]:
    from skillgraph_cli.train_sacq import build_parser

    args = build_parser().parse_args(["sac-q", "--steps", "480", "--max-steps", "40", "--xi", "10", "--seed", "3",
                                      "--learning-starts", "120", "--eval-every", "240", "--eval-episodes", "1",
                                      "--no-progress", "--out", str(tmp_path / name), *extra])
    rc = args.func(args)
    if rc != 0:
        return rc, []
    with open(tmp_path / name / "log.csv") as f:
        rows = [{k: v for k, v in r.items() if k != "wall_s"} for r in csv.DictReader(f)]
    return rc, rows


def test_collecting_ahead_is_deterministic_keeps_the_update_ratio_and_resumes_exactly(tmp_path, capsys):
    rc, ahead = _train(tmp_path, "ahead", "--workers", "2", "--collect-ahead")
    assert rc == 0 and len(ahead) == 12
    summary = json.loads((tmp_path / "ahead" / "summary.json").read_text())
    assert summary["collect_ahead"] is True and summary["env_steps"] == 480
    rc, in_step = _train(tmp_path, "in_step", "--workers", "2")
    in_step_summary = json.loads((tmp_path / "in_step" / "summary.json").read_text())
    assert rc == 0 and summary["updates"] == in_step_summary["updates"]  # the same update-to-data ratio
    assert ahead != in_step  # the workers acted with a policy one round older: another run
    # a run stopped at its checkpoint (240 actions) and resumed equals the whole run
    from skillgraph_cli.train_sacq import build_parser

    args = build_parser().parse_args(["sac-q", "--steps", "240", "--max-steps", "40", "--xi", "10", "--seed", "3",
                                      "--learning-starts", "120", "--eval-every", "240", "--eval-episodes", "1",
                                      "--no-progress", "--out", str(tmp_path / "split"), "--workers", "2",
                                      "--collect-ahead"])
    assert args.func(args) == 0
    rc, resumed = _train(tmp_path, "split", "--workers", "2", "--collect-ahead", "--resume")
    assert rc == 0 and resumed == ahead
    rc, _ = _train(tmp_path, "split", "--workers", "2", "--resume", "--steps", "600")
    assert rc == 2 and "give the same --collect-ahead" in capsys.readouterr().err


def test_collecting_ahead_needs_workers(tmp_path, capsys):
    rc, _ = _train(tmp_path, "alone", "--collect-ahead")
    assert rc == 2 and "needs collection workers (--workers N)" in capsys.readouterr().err
