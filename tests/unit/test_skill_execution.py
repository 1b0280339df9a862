"""Fitted skills execute in the world; fit and eval commands work end to end."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from sim_bridge.tabletop.skill_rollout import RefinerHook, reset_for, run_skill, run_task
from skillgraph.sacngmm.policies import ZeroPolicy
from skillgraph.skills.skill_file import load_skill
from skillgraph_cli import evaluate
from skillgraph_cli import fit as fit_cli

REPO = Path(__file__).resolve().parents[2]
SKILLS_DIR = REPO / "policies" / "skills"
HELD_OUT = range(3000, 3008)  # neither demo (0-7) nor evaluation (10000+) seeds


@pytest.mark.slow  # simulates whole skills
@pytest.mark.parametrize("slug", ["A", "C_prime"])
def test_shipped_skill_reaches_its_goal_from_held_out_starts(world, slug):
    skill = load_skill(SKILLS_DIR / f"{slug}.json")
    ok = 0
    for seed in HELD_OUT:
        reset_for(world, [skill.skill_id], seed)
        run = run_skill(world, skill, record_path=True)
        ok += run.success
        if run.success:
            # Success is the scene's verdict; the EE also ended near the skill's goal.
            assert np.linalg.norm(run.ee_path[-1] - skill.goal) < 0.05
    assert ok >= 7, f"{skill.skill_id}: {ok}/8 from held-out starts"


def test_every_shipped_skill_file_loads():
    skills = evaluate.load_skills(SKILLS_DIR)
    assert sorted(skills) == sorted(["A", "B", "C", "D", "A'", "B'", "C'"])
    for s in skills.values():
        assert s.metadata["fit"]["converged"]


def test_task_counts_skills_in_order_until_the_first_failure(world):
    skills = evaluate.load_skills(SKILLS_DIR)
    run = run_task(world, "CA", skills, seed=123)
    flags = [r.success for r in run.runs]
    expected = 0
    for f in flags:
        if not f:
            break
        expected += 1
    assert run.completed == expected
    assert len(run.runs) == (2 if all(flags[:1]) else 1)


def test_stop_on_failure_false_runs_every_skill(world):
    skills = evaluate.load_skills(SKILLS_DIR)
    run = run_task(world, "CA", skills, seed=123, max_steps=5, stop_on_failure=False)
    assert [(r.skill, r.success, r.steps) for r in run.runs] == [("C", False, 5), ("A", False, 5)]
    assert run.completed == 0
    assert run.runs[1].start_scene == run.runs[0].final_scene  # A starts where C left the scene


class _FailingPolicy:
    name = "failing"

    def act(self, obs):
        raise RuntimeError("no answer")


def test_a_zero_or_failing_refiner_runs_the_raw_skills(world):
    """A zero delta is the raw skill; a policy that raises falls back to zero, counted per decision."""
    skills = evaluate.load_skills(SKILLS_DIR)
    raw = run_task(world, "DA", skills, seed=5)
    zero = run_task(world, "DA", skills, seed=5, hook=RefinerHook(world, ZeroPolicy(skills)))
    failing_hook = RefinerHook(world, _FailingPolicy())
    failing = run_task(world, "DA", skills, seed=5, hook=failing_hook)
    outcome = [(r.skill, r.success, r.steps) for r in raw.runs]
    assert [(r.skill, r.success, r.steps) for r in zero.runs] == outcome
    assert [(r.skill, r.success, r.steps) for r in failing.runs] == outcome
    assert failing_hook.warnings == sum(-(-r.steps // 16) for r in raw.runs)  # one per decision


@pytest.mark.slow  # a command run end to end
def test_fit_cli(tmp_path, capsys):
    out = tmp_path / "D.json"
    assert fit_cli.main(["--demos", str(REPO / "recordings" / "demos" / "D"), "--out", str(out)]) == 0
    assert "converged" in capsys.readouterr().out
    skill = load_skill(out)
    assert skill.skill_id == "D"
    # An existing output is refused (nothing overwritten), a missing folder is named.
    assert fit_cli.main(["--demos", str(REPO / "recordings" / "demos" / "D"), "--out", str(out)]) == 2
    assert "exists" in capsys.readouterr().err
    assert fit_cli.main(["--demos", str(tmp_path / "nope"), "--out", str(tmp_path / "x.json")]) == 2
    assert "nope" in capsys.readouterr().err


@pytest.mark.slow  # a command run end to end
def test_fit_cli_fits_several_folders_as_one_set(tmp_path, capsys):
    out = tmp_path / "D.json"
    folders = [REPO / "recordings" / "demos" / "D", REPO / "recordings" / "demos_transitions" / "D"]
    assert fit_cli.main(["--demos", *map(str, folders), "--out", str(out)]) == 0
    n_bags = sum(1 for f in folders for d in f.iterdir() if (d / "metadata.yaml").is_file())
    assert f"D    {n_bags} demos" in capsys.readouterr().out
    assert n_bags > 8  # the SSP demos and the transition demos together


@pytest.mark.slow  # a command run end to end
def test_eval_cli_small_run(tmp_path, capsys):
    out = tmp_path / "eval"
    rc = evaluate.main(["--skill-trials", "2", "--task-trials", "1", "--seeds", "0", "--tasks", "DA",
                        "--workers", "1", "--out", str(out)])
    assert rc == 0
    result = json.loads((out / "results.json").read_text())
    assert result["per_skill"]["A"]["trials"] == 2
    assert set(result["per_task"]) == {"DA"}
    assert (out / "tasks.png").stat().st_size > 1000 and (out / "skills.png").stat().st_size > 1000
    assert result["versions"]["numpy"]


def test_eval_cli_reports_a_bad_skill_file(tmp_path, capsys):
    bad = tmp_path / "skills"
    bad.mkdir()
    for f in SKILLS_DIR.glob("*.json"):
        (bad / f.name).write_text(f.read_text())
    (bad / "B.json").write_text("{}")
    assert evaluate.main(["--skills-dir", str(bad), "--skill-trials", "1", "--task-trials", "1",
                          "--workers", "1", "--out", str(tmp_path / "o")]) == 2
    assert "B.json" in capsys.readouterr().err
    assert evaluate.main(["--tasks", "AXB", "--out", str(tmp_path / "o")]) == 2
    assert "'X'" in capsys.readouterr().err


@pytest.mark.slow  # a K=8 fit
def test_fit_cli_defaults_make_the_shipped_skill(tmp_path, capsys):
    """The shipped skills are what `skillgraph-fit --all` makes from the shipped demonstrations
    (K=8, k-means, SSP + transition demonstrations): refitting D gives D.json's mixture."""
    out = tmp_path / "D.json"
    folders = [REPO / "recordings" / "demos" / "D", REPO / "recordings" / "demos_transitions" / "D"]
    assert fit_cli.main(["--demos", *map(str, folders), "--out", str(out)]) == 0
    mine, shipped = load_skill(out), load_skill(SKILLS_DIR / "D.json")
    assert mine.n_components == shipped.n_components == 8
    np.testing.assert_allclose(mine.gmm.means_e, shipped.gmm.means_e, atol=1e-9)
    np.testing.assert_allclose(mine.gmm.priors, shipped.gmm.priors, atol=1e-9)
    np.testing.assert_allclose(mine.goal, shipped.goal, atol=1e-12)


def test_the_eval_seed_sets_default_to_reporting_and_never_share_a_seed():
    ev = evaluate
    default = ev.build_parser().parse_args([]).seeds
    assert default == list(ev.REPORTING_SEED_SETS)
    assert not set(default) & set(ev.TUNING_SEED_SETS) and ev.VALIDATION_SEED_SET not in default
    about = " ".join((ev.__doc__ or "").split())  # the --help description names the sets the code uses
    assert f"{ev.VALIDATION_SEED_SET} the validation set" in about and "0-8 are tuning sets" in about, about
    sets = [*ev.TUNING_SEED_SETS, ev.VALIDATION_SEED_SET, *ev.REPORTING_SEED_SETS]
    kinds = {"skill": lambda s: ev.skill_seeds(s, 100),
             "task": lambda s: range(ev.TASK_SEED_BASE + s * ev.TASK_SEED_STRIDE,
                                     ev.TASK_SEED_BASE + s * ev.TASK_SEED_STRIDE + 50),
             "transition": lambda s: ev.transition_seeds(s, 20)}
    owner: dict[int, tuple[str, int]] = {seed: ("examples", -1) for seed in range(ev.EXAMPLE_SEED_BASE,
                                                                                   ev.EXAMPLE_SEED_BASE + 100)}
    for kind, seeds_of in kinds.items():
        for s in sets:
            for seed in seeds_of(s):
                assert owner.setdefault(seed, (kind, s)) == (kind, s), (seed, kind, s, owner[seed])


def test_a_result_names_paths_inside_the_working_directory_relative_to_it(tmp_path, monkeypatch):
    import argparse

    monkeypatch.chdir(tmp_path)
    agent = tmp_path / "runs" / "s1" / "agent"
    args = argparse.Namespace(policy="sac-n-gmm", agents=[str(agent)])
    got = evaluate._provenance(args, "sac-n-gmm", ["--agents", str(agent), "--out", "/elsewhere/out", "--seeds", "100"])
    assert got["command"] == "skillgraph-eval --agents runs/s1/agent --out /elsewhere/out --seeds 100"
    assert got["agents"] == ["runs/s1/agent"] and got["agent_meta"] == [{"folder": "runs/s1/agent"}]
    assert evaluate.portable("relative/path") == "relative/path"
