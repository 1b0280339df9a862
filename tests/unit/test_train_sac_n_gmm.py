"""A short SSP run goes end to end and leaves a loadable agent (full training is a command)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from sim_bridge.tabletop.refine_env import RefineEnv
from sim_bridge.tabletop.skills import SKILL_STEP_LIMIT
from skillgraph.errors import SkillgraphError
from skillgraph.rl.sac import CheckpointError
from skillgraph.sacngmm.agent import SACNGMMAgent, SACNGMMConfig
from skillgraph.sacngmm.rollout_bag import fill_replay
from skillgraph.sacngmm.ssp import SSPTrainer
from skillgraph.skills.skill_file import load_skills
from skillgraph_cli import ssp_report, train

SKILLS_DIR = Path(__file__).resolve().parents[2] / "policies" / "skills"


def tiny(**kw) -> SACNGMMConfig:
    base = dict(latent_dim=8, ae_channels=(8, 8, 8, 8), hidden=(32, 32), learning_starts=20, batch_size=8,
                buffer_size=1000, seed=3)
    base.update(kw)
    return SACNGMMConfig(**base)


@pytest.mark.slow  # SSP in two env processes
def test_short_ssp_run_writes_a_loadable_agent(tmp_path):
    summary = train.train(tiny(), 40, tmp_path, SKILLS_DIR, save_every=25, progress=False)
    assert summary["decisions"] == 40 and summary["stopped"] is None
    assert summary["versions"]["torch"]
    with open(tmp_path / "log.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == summary["episodes_finished"] and all(int(r["control_steps"]) <= SKILL_STEP_LIMIT for r in rows)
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


@pytest.mark.slow  # SSP in two env processes
def test_buffer_from_the_rollout_bag_equals_the_online_buffer(tmp_path):
    """Bag replay into the trainer: the same seed gives the same buffer, array for array,
    online (two worker processes, policy actions after learning_starts) and from the bag."""
    bag = tmp_path / "rollouts"
    online = train.ssp_trainer(tiny(learning_starts=10), SKILLS_DIR, tmp_path / "online", workers=2,
                               record_bags=bag, capacity=64)
    summary = online.run(30, save_every=1000)
    assert summary["decisions"] == 30 and summary["sac_updates"] == 20
    offline = SSPTrainer(tiny(learning_starts=10), load_skills(SKILLS_DIR), tmp_path / "offline", capacity=64)
    n = fill_replay([bag], offline.replay, offline.spaces, offline.low_of)
    assert n == len(online.replay) == 30
    a, b = online.replay.flat.contents(), offline.replay.flat.contents()
    for field in ("obs", "actions", "rewards", "next_obs", "terminated", "truncated"):
        assert np.array_equal(getattr(a, field), getattr(b, field)), field
    assert np.array_equal(online.replay.images[:n], offline.replay.images[:n])
    assert np.array_equal(online.replay.next_images[:n], offline.replay.next_images[:n])
    assert a.terminated.any() or a.truncated.any()  # the run crossed an episode boundary
    # ... and training from the bag runs with no simulator and leaves a loadable agent
    s2 = offline.run_from_bags([bag], updates=5)
    assert s2["transitions"] == 30 and s2["updates"] == 5
    SACNGMMAgent.load(tmp_path / "offline" / "agent")


def test_bag_without_transitions_is_refused_with_a_reason(tmp_path):
    from skillgraph.errors import BagError

    demo = sorted((SKILLS_DIR.parents[1] / "recordings" / "demos").rglob("metadata.yaml"))[0].parent
    t = SSPTrainer(tiny(), load_skills(SKILLS_DIR), tmp_path, capacity=8)
    with pytest.raises(BagError, match="no /refiner/transition"):
        fill_replay([demo], t.replay, t.spaces, t.low_of)


@pytest.mark.slow  # SSP in two env processes
def test_chained_ssp_run_logs_which_skill_ran_first(tmp_path):
    """--chain-starts 1: every finished episode says in log.csv which skill set its start (or
    "" where the prefix failed and the SSP start was used); the summary counts them."""
    trainer = train.ssp_trainer(tiny(), SKILLS_DIR, tmp_path, workers=1, capacity=100, chain_prob=1.0)
    summary = trainer.run(30, save_every=100)
    with open(tmp_path / "log.csv") as f:
        rows = list(csv.DictReader(f))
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
        train.ssp_trainer(tiny(), SKILLS_DIR, tmp_path, workers=1, chain_prob=-0.1)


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


class _FakeVectorEnv:
    """The vector-env contract of ``skillgraph.sacngmm.ssp`` with no simulator: each worker's
    episodes last ``length`` decisions, reward 1 and success at the end of even-seeded ones."""

    def __init__(self, skills, n: int = 2, length: int = 3) -> None:
        from gymnasium.spaces import Box

        from skillgraph.sacngmm.agent import conditioning_vectors, observation
        from skillgraph.skills.refinement import RefinementSpace

        self.num_envs, self.length, self.closed = n, length, False
        act_dim = RefinementSpace(next(iter(skills.values()))).size
        self.action_space = Box(-1.0, 1.0, (n, act_dim), np.float32)
        self._cond, self._observation = conditioning_vectors(skills), observation
        self._steps, self._seed, self._skill = [0] * n, [0] * n, ["A"] * n
        self._episodes = 0

    def _obs(self, i: int) -> dict:
        img = np.full((64, 64, 3), (self._seed[i] * 7 + self._steps[i]) % 256, np.uint8)
        pos = np.array([0.3, 0.0, 0.2 + 0.01 * self._steps[i]])
        return self._observation(self._skill[i], pos, np.array([1.0, 0.0, 0.0, 0.0]), img, self._cond)

    def _new_episode(self, i: int) -> None:
        from skillgraph.skill_ids import SKILL_IDS

        self._seed[i], self._skill[i], self._steps[i] = self._episodes, SKILL_IDS[self._episodes % 7], 0
        self._episodes += 1

    def _info(self) -> dict:
        n = self.num_envs
        return {"skill": np.array(self._skill), "prev_skill": np.array([""] * n), "episode_seed": np.array(self._seed),
                "prefix_steps": np.zeros(n, int), "steps": np.array(self._steps) * 16,
                "success": np.zeros(n, bool)}

    def _stack(self, rows: list[dict]) -> dict:
        return {k: np.stack([r[k] for r in rows]) for k in rows[0]}

    def reset(self, *, seed=None):
        for i in range(self.num_envs):
            self._new_episode(i)
        return self._stack([self._obs(i) for i in range(self.num_envs)]), self._info()

    def step_async(self, actions) -> None:
        assert actions.shape == self.action_space.shape

    def step_wait(self):
        n = self.num_envs
        done = np.zeros(n, bool)
        final_obs, final_info = np.empty(n, object), {"steps": np.zeros(n, int), "success": np.zeros(n, bool)}
        for i in range(n):
            self._steps[i] += 1
            if self._steps[i] == self.length:
                done[i] = True
                final_obs[i] = self._obs(i)
                final_info["steps"][i], final_info["success"][i] = 16 * self.length, self._seed[i] % 2 == 0
                self._new_episode(i)
        info = {**self._info(), "final_obs": final_obs, "final_info": final_info}
        reward = (done & final_info["success"]).astype(float)
        return self._stack([self._obs(i) for i in range(n)]), reward, done, np.zeros(n, bool), info

    def close(self) -> None:
        self.closed = True


def test_the_core_loop_runs_any_vector_env_and_its_bag_gives_back_its_buffer(tmp_path):
    """skillgraph.sacngmm.ssp needs no simulator: a fake two-worker env drives it, the bag it
    writes rebuilds the buffer exactly, and the env is closed however the run ends."""
    skills = load_skills(SKILLS_DIR)
    envs: list[_FakeVectorEnv] = []

    def env_fn() -> _FakeVectorEnv:
        envs.append(_FakeVectorEnv(skills))
        return envs[-1]

    seen = []
    trainer = SSPTrainer(tiny(learning_starts=4), skills, tmp_path / "run", env_fn, record_bags=tmp_path / "bag",
                         capacity=32, run_info={"chain_starts": 0.0})
    summary = trainer.run(12, save_every=100, progress=seen.append)
    assert envs[-1].closed and summary["workers"] == 2 and summary["decisions"] == 12
    assert summary["episodes_finished"] == 4 and summary["sac_updates"] == 2 * 4  # steps 3..6, two workers each
    assert list(summary)[:3] == ["algorithm", "mode", "chain_starts"]
    assert [p.decisions for p in seen] == [2, 4, 6, 8, 10, 12] and seen[-1].success_rate == 0.5
    with open(tmp_path / "run" / "log.csv") as f:
        rows = list(csv.DictReader(f))
    assert [(r["episode"], r["env"], r["decision"]) for r in rows] == [
        ("0", "0", "5"), ("1", "1", "6"), ("2", "0", "11"), ("3", "1", "12")]
    offline = SSPTrainer(tiny(learning_starts=4), skills, tmp_path / "offline", capacity=32)
    assert fill_replay([tmp_path / "bag"], offline.replay, offline.spaces, offline.low_of) == 12
    a, b = trainer.replay.flat.contents(), offline.replay.flat.contents()
    for field in ("obs", "actions", "rewards", "next_obs", "terminated", "truncated"):
        assert np.array_equal(getattr(a, field), getattr(b, field)), field
    assert np.array_equal(trainer.replay.images[:12], offline.replay.images[:12])
    assert np.array_equal(trainer.replay.next_images[:12], offline.replay.next_images[:12])
    with pytest.raises(SkillgraphError, match="no env factory"):
        offline.run(4)
    # A bag folder that exists already stops the run before it starts -- and the env is still closed.
    with pytest.raises(SkillgraphError):
        SSPTrainer(tiny(), skills, tmp_path / "again", env_fn, record_bags=tmp_path / "bag").run(4)
    assert envs[-1].closed


class _Sampled(Exception):
    pass


def test_snapshots_and_a_resumed_agent_that_never_acts_at_random(tmp_path):
    """--snapshot-at keeps the agent at that decision count; a resumed agent (fine-tuning)
    acts from its first decision: the action space is never sampled, even before
    learning_starts."""
    skills = load_skills(SKILLS_DIR)
    trainer = SSPTrainer(tiny(learning_starts=4), skills, tmp_path / "run", lambda: _FakeVectorEnv(skills),
                         capacity=32)
    trainer.run(12, save_every=100, snapshots=(6,))
    snap = json.loads((tmp_path / "run" / "agent_at_6" / "agent.json").read_text())
    assert snap["decisions"] == 6 and not (tmp_path / "run" / "agent_at_12").exists()

    def no_sampling_env() -> _FakeVectorEnv:
        env = _FakeVectorEnv(skills)
        def sample(*_a, **_k):
            raise _Sampled("the action space was sampled")

        env.action_space.sample = sample
        return env

    resumed = SSPTrainer(tiny(learning_starts=4), skills, tmp_path / "ft", no_sampling_env, capacity=32,
                         resume=tmp_path / "run" / "agent")
    assert not resumed.random_warmup
    summary = resumed.run(8, save_every=100)
    assert summary["decisions"] == 8 and summary["sac_updates"] == trainer.agent.sac.updates + 2 * 2
    with pytest.raises(_Sampled):  # a fresh agent does sample during its warm-up
        SSPTrainer(tiny(learning_starts=4), skills, tmp_path / "fresh", no_sampling_env, capacity=32).run(2)


def test_finetune_refuses_a_folder_without_an_agent(tmp_path, capsys):
    assert train.main(["finetune", "--from", str(tmp_path), "--task", "BDCA", "--steps", "10"]) == 2
    assert "not a saved agent folder" in capsys.readouterr().err
    assert train.main(["finetune", "--from", str(tmp_path), "--task", "BXCA", "--steps", "10"]) == 2


def test_training_never_overwrites_a_previous_run_silently(tmp_path, capsys):
    out = tmp_path / "run"
    (out / "agent").mkdir(parents=True)
    (out / "agent" / "agent.json").write_text("{}")
    for argv in (["sac-n-gmm", "--steps", "1", "--out", str(out)],
                 ["n-sac-gmm", "--steps", "7", "--out", str(out)],
                 ["finetune", "--from", str(out / "agent"), "--task", "AB", "--steps", "1", "--out", str(out)]):
        assert train.main(argv) == 2, argv
        err = capsys.readouterr().err
        assert f"{out} holds a previous run" in err and "--overwrite" in err, err
    assert (out / "agent" / "agent.json").read_text() == "{}"  # untouched


def test_the_curve_of_a_run_shorter_than_the_window_draws_every_episode(tmp_path, monkeypatch):
    from skillgraph import plots

    np.testing.assert_allclose(plots.trailing_mean([1, 0, 1], window=50), [1.0, 0.5, 2 / 3])
    np.testing.assert_allclose(plots.trailing_mean([1, 0, 0, 1], window=2), [1.0, 0.5, 0.0, 0.5])
    figures = []
    monkeypatch.setattr(plots.plt, "close", figures.append)  # keep the figure to look at its line
    plots.plot_success_curve([True, False, True], tmp_path / "curve.png")
    (line,) = figures[0].axes[0].get_lines()
    assert list(line.get_xdata()) == [1, 2, 3] and len(line.get_ydata()) == 3  # not one point: a blank plot
    assert line.get_marker() == "o"  # few points: drawn as dots too
    assert (tmp_path / "curve.png").stat().st_size > 1000


def _rollout_bag(path: Path, transitions: int) -> Path:
    """A rollout bag of ``transitions`` decisions of skill A (zero deltas, a still scene)."""
    from skillgraph.sacngmm.rollout_writer import RolloutBagWriter
    from skillgraph.skills.refinement import RefinementSpace

    size = RefinementSpace(load_skills(SKILLS_DIR)["A"]).size
    pose, image = np.array([0.4, 0.0, 0.3, 0.0, 0.0, 0.0, 1.0]), np.zeros((64, 64, 3), np.uint8)
    with RolloutBagWriter(path, {"seed": "0"}) as w:
        obs = w.observation(pose, image)
        for d in range(transitions):
            nxt = w.observation(pose, image)
            w.transition(delta=np.zeros(size), env=0, episode=0, decision=d, skill="A", episode_seed=0, reward=0.0,
                         terminated=False, truncated=d == transitions - 1, success=False, control_steps=16 * (d + 1),
                         obs_stamp_ns=obs, next_obs_stamp_ns=nxt)
            obs = nxt
    return path


def test_bags_holding_fewer_transitions_than_one_batch_are_refused_with_one_line(tmp_path, capsys):
    bag = _rollout_bag(tmp_path / "rollouts", 3)
    out = tmp_path / "run"
    assert train.main(["sac-n-gmm", "--from-bags", str(bag), "--steps", "5", "--batch-size", "8", "--latent", "8",
                       "--ae-channels", "8", "8", "8", "8", "--hidden", "32", "32", "--ae-updates-every", "1",
                       "--ae-pretrain-demos", "none", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err  # no progress bar above it
    assert f"error: the bags hold 3 transitions, fewer than one batch (8): {bag}" in err, err
    assert not (out / "agent").exists()


def _ssp_args(*extra: str):
    import argparse

    p = argparse.ArgumentParser()
    train._add_ssp_args(p)
    return p.parse_args(["--steps", "31250", *extra])


def test_the_trainers_defaults_are_the_shipped_agents_recipe():
    from policies import SAC_N_GMM_AGENT

    shipped = json.loads((Path(SAC_N_GMM_AGENT) / "agent.json").read_text())["config"]
    args = _ssp_args()
    cfg = json.loads(json.dumps(train.config_from_args(args, 0).__dict__))
    assert cfg == shipped, {k: (cfg[k], shipped[k]) for k in cfg if cfg[k] != shipped.get(k)}
    assert args.chain_starts == 0.5 and args.ae_pretrain_steps == 1500 and args.ae_pretrain_demos == ["auto"]
    assert train._ae_image_dirs(_ssp_args("--ae-pretrain-demos", "none")) == []
    assert train._ae_image_dirs(_ssp_args("--ae-pretrain-demos", "a", "b")) == [Path("a"), Path("b")]
    with pytest.raises(SkillgraphError, match="auto and none stand alone"):
        train._ae_image_dirs(_ssp_args("--ae-pretrain-demos", "a", "none"))


@pytest.mark.slow  # seven short SSP runs, one per skill
def test_n_sac_gmm_keeps_every_skill_at_a_share_of_the_total_budget(tmp_path):
    """--snapshot-at N: each skill's agent after N // 7 decisions, gathered into one evaluable folder."""
    from skillgraph.sacngmm.policies import PerSkillSACPolicy

    out = tmp_path / "n"
    argv = ["n-sac-gmm", "--steps", "28", "--snapshot-at", "14", "--out", str(out), "--workers", "1",
            "--hidden", "16", "16", "--latent", "8", "--ae-channels", "8", "8", "8", "8", "--ae-updates-every", "1",
            "--ae-pretrain-demos", "none", "--learning-starts", "1", "--batch-size", "2", "--chain-starts", "0",
            "--save-every", "100"]
    assert train.main(argv) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["decisions_per_skill"] == 4 and summary["snapshots"] == {"14": "at_14"}
    for slug in ("A", "B", "C", "D", "A_prime", "B_prime", "C_prime"):
        snap = json.loads((out / "at_14" / slug / "agent" / "agent.json").read_text())
        assert snap["decisions"] == 2, slug  # 14 // 7, not the skill's whole 4
        assert json.loads((out / slug / "agent" / "agent.json").read_text())["decisions"] == 4
    PerSkillSACPolicy(out / "at_14", load_skills(SKILLS_DIR))  # loads as one N-SAC-GMM policy
