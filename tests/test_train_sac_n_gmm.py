"""A short SSP run goes end to end and leaves a loadable agent (full training is a command)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from sim_bridge import train
from skillgraph.sac import CheckpointError
from skillgraph.sac_n_gmm import SACNGMMAgent, SACNGMMConfig

SKILLS_DIR = Path(__file__).resolve().parents[1] / "policies" / "skills"


def tiny(**kw) -> SACNGMMConfig:
    base = dict(latent_dim=8, ae_channels=(8, 8, 8, 8), hidden=(32, 32), learning_starts=20, batch_size=8,
                buffer_size=1000, seed=3)
    base.update(kw)
    return SACNGMMConfig(**base)


def test_short_ssp_run_writes_a_loadable_agent(tmp_path):
    summary = train.train(tiny(), 40, tmp_path, SKILLS_DIR, save_every=25, progress=False)
    assert summary["decisions"] == 40 and summary["stopped"] is None
    assert summary["versions"]["torch"]
    rows = list(csv.DictReader(open(tmp_path / "log.csv")))
    assert len(rows) == summary["episodes"] and all(int(r["control_steps"]) <= 128 for r in rows)
    assert (tmp_path / "curve.png").stat().st_size > 1000
    agent = SACNGMMAgent.load(tmp_path / "agent")
    assert agent.sac.updates == 20  # one update per decision after learning_starts
    meta = json.loads((tmp_path / "agent" / "agent.json").read_text())
    assert meta["decisions"] == 40 and meta["config"]["seed"] == 3
    obs = {"ee_pose": np.zeros(7, np.float32), "skill_params": np.zeros(agent.cond_dim, np.float32),
           "skill": np.zeros(7, np.float32), "gripper_image": np.zeros((64, 64, 3), np.uint8)}
    a = agent.act(obs, deterministic=True)
    assert a.shape == (agent.act_dim,) and np.all(np.abs(a) <= 1)
    with pytest.raises(CheckpointError, match="act_dim"):
        SACNGMMAgent.load(tmp_path / "agent", act_dim=agent.act_dim + 1)
