"""Every JSON file a loader reads (``skillgraph.jsonfile.read_json``): a damaged or hostile one
-- nested 100,000 deep, not UTF-8, NaN where JSON has none -- is the project's error naming
the file, never a RecursionError traceback (issue 26)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from skillgraph.errors import CheckpointError, SkillgraphError
from skillgraph.jsonfile import read_json

REPO = Path(__file__).resolve().parents[2]
DEEP = "[" * 100_000 + "]" * 100_000


def _deep(path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(DEEP)
    return path


class _Refused(SkillgraphError):
    pass


def test_read_json_turns_every_way_a_file_fails_into_one_line_naming_it(tmp_path):
    f = tmp_path / "x.json"
    cases = {
        "does not exist": None,
        "JSON nested too deeply to be a test file": DEEP,
        "is not valid JSON: Expecting": "{not json",
        "is not valid JSON: not UTF-8": b"\xff\xfe{}",
        "non-standard JSON constant NaN": '{"a": NaN}',
        "non-standard JSON constant -Infinity": "[-Infinity]",
    }
    for expected, content in cases.items():
        if isinstance(content, bytes):
            f.write_bytes(content)
        elif content is not None:
            f.write_text(content)
        with pytest.raises(_Refused) as info:
            read_json(f, "test file", _Refused)
        msg = str(info.value)
        assert msg.startswith(f"test file {f}") and expected in msg and "\n" not in msg, msg
        assert not isinstance(info.value.__cause__, RecursionError)
    f.write_text('{"a": NaN}')
    assert read_json(f, "test file", allow_constants=True)["a"] != 0  # NaN: allowed where asked for
    with pytest.raises(_Refused, match="cannot be read"):
        read_json(tmp_path, "test file", _Refused)  # a folder


def test_every_checkpoint_loader_refuses_deeply_nested_json_naming_the_file(tmp_path):
    from skillgraph.rl.sac import SAC
    from skillgraph.sacngmm.agent import SACNGMMAgent
    from skillgraph.sacngmm.autoencoder import ImageAutoencoder
    from skillgraph.sacq.agent import SACQAgent
    from skillgraph.sacq.scheduler import read_scheduler

    loaders = {
        "agent.json": lambda d: SACNGMMAgent.load(d),
        "sac.json": lambda d: SAC.load(d / "sac.pt"),  # the config beside the weights
        "ae.json": lambda d: ImageAutoencoder.load(d / "ae.pt"),
        "config.json": lambda d: SACQAgent.load(d),
        "scheduler.json": lambda d: read_scheduler(d / "scheduler.json"),
    }
    for name, load in loaders.items():
        d = tmp_path / name.removesuffix(".json")
        _deep(d / name)
        with pytest.raises(CheckpointError, match=f"{name}: JSON nested too deeply"):
            load(d)


def test_a_sacq_checkpoint_with_a_deep_scheduler_and_a_deep_resume_state_are_refused(tmp_path):
    from skillgraph.sacq.agent import SACQAgent, SACQConfig
    from skillgraph.sacq.train import _load_resume, load_checkpoint

    cfg = SACQConfig(obs_dim=8, hidden=(16, 16), head_hidden=8, horizon=20, xi=5, batch=8, n_steps=4, seed=0)
    SACQAgent(cfg).save(tmp_path / "agent")
    _deep(tmp_path / "agent" / "scheduler.json")
    with pytest.raises(CheckpointError, match="scheduler.json: JSON nested too deeply"):
        load_checkpoint(tmp_path / "agent")
    _deep(tmp_path / "run" / "resume" / "state.json")
    with pytest.raises(SkillgraphError, match=r"cannot resume .*run: no readable checkpoint \(.*state.json: JSON"):
        _load_resume(tmp_path / "run", cfg, None)


def test_a_deep_constant_refiner_policy_file_is_refused_naming_it(tmp_path):
    from skillgraph.sacngmm.policies import PolicyFileError, load_policy
    from skillgraph.skills.skill_file import load_skills

    skills = load_skills(REPO / "policies" / "skills")
    with pytest.raises(PolicyFileError, match="refiner policy .*deltas.json: JSON nested too deeply"):
        load_policy(str(_deep(tmp_path / "deltas.json")), skills)
    (tmp_path / "nan.json").write_text('{"format": "skillgraph-refiner-constant", "deltas": {"A": [NaN]}}')
    with pytest.raises(PolicyFileError, match="nan.json: non-standard JSON constant NaN"):
        load_policy(str(tmp_path / "nan.json"), skills)


def test_commands_loading_a_deep_agent_file_exit_with_one_line(tmp_path, capsys):
    agent = tmp_path / "sacq_agent"
    _deep(agent / "config.json")
    done = subprocess.run([sys.executable, "-m", "skillgraph_cli.sacq_eval", str(agent), "--episodes", "1"],
                          cwd=REPO, capture_output=True, text=True, timeout=300)
    assert done.returncode == 2, done.stderr
    assert "Traceback" not in done.stderr and done.stderr.count("\n") == 1, done.stderr
    assert f"sacq_eval: error: SAC-Q agent config {agent / 'config.json'}: JSON nested too deeply" in done.stderr

    from skillgraph_cli.train import main as train_main

    pretrained = tmp_path / "pretrained"
    _deep(pretrained / "agent.json")
    assert train_main(["finetune", "--from", str(pretrained), "--task", "AB", "--steps", "1",
                       "--out", str(tmp_path / "ft")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"{pretrained / 'agent.json'}: JSON nested too deeply" in err, err
