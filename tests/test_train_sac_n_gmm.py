"""A short SSP run goes end to end and leaves a loadable agent (full training is a command)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from ros_nodes.cli import ssp_report, train
from sim_bridge.tabletop.refine_env import RefineEnv
from skillgraph.skills.skill_file import load_skills
from skillgraph.errors import SkillgraphError
from skillgraph.sacngmm.rollout_bag import fill_replay
from skillgraph.rl.sac import CheckpointError
from skillgraph.sacngmm.agent import SACNGMMAgent, SACNGMMConfig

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
    assert len(rows) == summary["episodes_finished"] and all(int(r["control_steps"]) <= 128 for r in rows)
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


def test_buffer_from_the_rollout_bag_equals_the_online_buffer(tmp_path):
    """Bag replay into the trainer: the same seed gives the same buffer, array for array,
    online (two worker processes, policy actions after learning_starts) and from the bag."""
    bag = tmp_path / "rollouts"
    online = train.SSPTrainer(tiny(learning_starts=10), SKILLS_DIR, tmp_path / "online", workers=2,
                              record_bags=bag, capacity=64)
    summary = online.run(30, save_every=1000, progress=False)
    assert summary["decisions"] == 30 and summary["sac_updates"] == 20
    offline = train.SSPTrainer(tiny(learning_starts=10), SKILLS_DIR, tmp_path / "offline", workers=1, capacity=64)
    n = fill_replay([bag], offline.replay, offline.spaces, offline.low_of)
    assert n == len(online.replay) == 30
    a, b = online.replay.flat.contents(), offline.replay.flat.contents()
    for field in ("obs", "actions", "rewards", "next_obs", "terminated", "truncated"):
        assert np.array_equal(getattr(a, field), getattr(b, field)), field
    assert np.array_equal(online.replay.images[:n], offline.replay.images[:n])
    assert np.array_equal(online.replay.next_images[:n], offline.replay.next_images[:n])
    assert a.terminated.any() or a.truncated.any()  # the run crossed an episode boundary
    # ... and training from the bag runs with no simulator and leaves a loadable agent
    s2 = offline.run_from_bags([bag], updates=5, progress=False)
    assert s2["transitions"] == 30 and s2["updates"] == 5
    SACNGMMAgent.load(tmp_path / "offline" / "agent")


def test_bag_without_transitions_is_refused_with_a_reason(tmp_path):
    from skillgraph.errors import BagError

    demo = sorted((SKILLS_DIR.parents[1] / "recordings" / "demos").rglob("metadata.yaml"))[0].parent
    t = train.SSPTrainer(tiny(), SKILLS_DIR, tmp_path, workers=1, capacity=8)
    with pytest.raises(BagError, match="no /refiner/transition"):
        fill_replay([demo], t.replay, t.spaces, t.low_of)


def test_chained_ssp_run_logs_which_skill_ran_first(tmp_path):
    """--chain-starts 1: every finished episode says in log.csv which skill set its start (or
    "" where the prefix failed and the SSP start was used); the summary counts them."""
    trainer = train.SSPTrainer(tiny(), SKILLS_DIR, tmp_path, workers=1, capacity=100, chain_prob=1.0)
    summary = trainer.run(30, save_every=100, progress=False)
    rows = list(csv.DictReader(open(tmp_path / "log.csv")))
    assert rows and summary["chain_starts"] == 1.0
    assert all(r["prev_skill"] != r["skill"] for r in rows)
    env = RefineEnv(load_skills(SKILLS_DIR), chain_prob=1.0)  # each row's start comes back from its seed
    try:
        for r in rows[:2]:
            _, info = env.reset(options={"episode_seed": int(r["episode_seed"])})
            assert (info["skill"], info["prev_skill"]) == (r["skill"], r["prev_skill"])
    finally:
        env.close()
    assert sum(bool(r["prev_skill"]) for r in rows) >= 1
    assert summary["chained_episodes"] >= sum(bool(r["prev_skill"]) for r in rows)  # + the unfinished ones
    assert summary["prefix_control_steps"] > 0
    table = ssp_report.pair_success(ssp_report.read_log(tmp_path / "log.csv"), parts=2)
    assert sum(n for cells in table.values() for _, n in cells) == len(rows)
    assert sum(s for cells in table.values() for s, _ in cells) == sum(int(r["success"]) for r in rows)
    assert all(k.split(">")[0] in (ssp_report.PLAIN, *{r["prev_skill"] for r in rows}) for k in table)
    with pytest.raises(SkillgraphError, match="chain-starts"):
        train.SSPTrainer(tiny(), SKILLS_DIR, tmp_path, workers=1, chain_prob=-0.1)


def test_ssp_report_splits_pairs_in_order_and_refuses_a_log_without_prev_skill(tmp_path):
    log = tmp_path / "log.csv"
    log.write_text("skill,success,prev_skill\nD,0,A\nD,0,A\nB,1,\nD,1,A\n")
    assert ssp_report.pair_success(ssp_report.read_log(log), parts=2) == {
        "(SSP)>B": [(0, 0), (1, 1)], "A>D": [(0, 2), (1, 1)]}
    assert ssp_report.main([str(log), "--json", str(tmp_path / "t.json")]) == 0
    assert json.loads((tmp_path / "t.json").read_text())["pairs"]["A>D"] == [[0, 2], [1, 1]]
    old = tmp_path / "old.csv"
    old.write_text("episode,skill,success\n0,A,1\n")
    with pytest.raises(SkillgraphError, match="old.csv.*prev_skill"):
        ssp_report.read_log(old)
    assert ssp_report.main([str(old)]) == 2
    with pytest.raises(SkillgraphError, match="missing.csv: cannot read"):
        ssp_report.read_log(tmp_path / "missing.csv")
    assert ssp_report.main([str(log), "--parts", "0"]) == 2
