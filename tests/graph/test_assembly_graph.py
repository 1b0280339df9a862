"""The gear-assembly scene on the graph: assembly_bridge + sacq_scheduler + sacq_actor + recorder.

An expert episode recorded on the graph must give a bag from which ``skillgraph-train sac-q
--from-bags`` learns, with the trajectories equal to the env's for the same seeds and actions,
the epsilon-soft behaviour probability of every action, and the scene's 19 intentions; a bag
of one scene is refused for the other.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from ros_helpers import reserve_domain_id
from ros_nodes.launch.launcher import LaunchError, run_stack
from sim_bridge.assembly.parts import PART_NAMES
from sim_bridge.assembly.rewards import INTENTIONS, MAIN_INDEX
from skillgraph.sacq.bag import read_trajectories

pytestmark = pytest.mark.slow  # separate node processes on DDS

XI, STEPS, SEED, EPS = 20, 60, 11, 0.3


@pytest.fixture(scope="module")
def assembly_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("assembly_runs")
    with reserve_domain_id() as domain:
        res = run_stack(episodes=2, seed=SEED, record=True, policy="expert", epsilon=EPS, xi=XI, max_steps=STEPS,
                        out=out, domain_id=domain, timeout_s=180, scene="assembly", order="reverse",
                        log=lambda *a: None)
    assert res.ok, f"assembly run failed: died={res.died}, logs in {res.run_dir}"
    return res


def test_assembly_run_reports_every_episode(assembly_run):
    r = assembly_run.result
    assert r["scene"] == "assembly" and r["intentions"] == list(INTENTIONS)
    assert [e["seed"] for e in r["episodes"]] == [SEED, SEED + 1]
    assert all(e["steps"] == STEPS for e in r["episodes"])
    assert "episodes assembled" in assembly_run.table()
    # 60 actions of the reverse order: spacer_c goes on first (about 30 actions per part)
    assert any("spacer_c" in e["placed_at_end"] for e in r["episodes"]), r["episodes"]


def test_bag_trajectories_equal_the_env_with_epsilon_soft_probabilities(assembly_run):
    from sim_bridge.assembly.env import AssemblyEnv
    from sim_bridge.assembly.expert import ORDERS, AssemblyExpert

    got = read_trajectories(assembly_run.bag)
    assert got.intentions == INTENTIONS and got.dropped_partial == 0
    assert [t.episode for t in got.trajectories] == [0, 1]
    expert = AssemblyExpert(ORDERS["reverse"])
    env = AssemblyEnv(max_steps=STEPS)
    try:
        for tr in got.trajectories:
            assert len(tr) == STEPS and tr.truncated[-1] and (tr.intentions == MAIN_INDEX).all()
            obs, _ = env.reset(seed=SEED + tr.episode)
            for t in range(STEPS):
                np.testing.assert_array_equal(tr.obs[t], obs)
                took_expert = tr.actions[t] == expert.act(obs)
                assert tr.behaviour_probs[t] == pytest.approx((1 - EPS) * took_expert + EPS / 8)
                obs, _, _, _, info = env.step(int(tr.actions[t]))
                np.testing.assert_array_equal(tr.rewards[t], info["rewards"])
            np.testing.assert_array_equal(tr.obs[-1], obs)
    finally:
        env.close()
    # something happened that a learner can use: parts were lifted and placed
    fired = np.concatenate([tr.rewards for tr in got.trajectories]).max(axis=0)
    assert fired[INTENTIONS.index("lift_spacer_c")] == 1.0 and fired[INTENTIONS.index("placed_spacer_c")] == 1.0


def test_trainer_learns_from_the_assembly_bag(assembly_run, tmp_path):
    from skillgraph.sacq.agent import SACQAgent
    from skillgraph_cli.train import main as train_main

    out = tmp_path / "from-bags"
    code = train_main(["sac-q", "--from-bags", str(assembly_run.bag), "--steps", "5", "--xi", str(XI),
                       "--hidden", "16", "16", "--no-progress", "--out", str(out)])
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["episodes"] == 2 and summary["steps"] == 2 * STEPS and summary["updates"] == 5
    agent = SACQAgent.load(out / "agent")
    assert agent.cfg.intentions == INTENTIONS and agent.cfg.main_intention == "assemble"
    assert agent.cfg.horizon == STEPS, "the horizon comes from the recorded episodes"

    mixed = tmp_path / "mixed"
    code = train_main(["sac-q", "--env-id", "skillgraph/Assembly-v0", "--from-bags", str(assembly_run.bag),
                       "--mix", "0.5", "--steps", "240", "--learning-starts", "120", "--max-steps", str(STEPS),
                       "--xi", str(XI), "--hidden", "16", "16", "--eval-episodes", "1", "--eval-every", "240",
                       "--eval-intentions", "main", "--no-progress", "--out", str(mixed)])
    assert code == 0
    summary = json.loads((mixed / "summary.json").read_text())
    assert summary["env_steps"] == 240 and summary["updates"] > 0
    assert summary["eval_protocol"]["intentions"] == ["assemble"], "only the main head is evaluated"
    rows = (mixed / "eval_parts.csv").read_text().splitlines()
    assert rows[0] == "env_steps,intention,part,placed_at_end_rate"
    assert ({r.split(",")[2] for r in rows[1:]} == set(PART_NAMES)
            and {r.split(",")[0] for r in rows[1:]} == {"0", "240"})


def test_an_agent_of_the_cued_env_acts_on_the_graph_from_the_published_state(assembly_run, tmp_path):
    """An agent trained on skillgraph/AssemblyCues-v0 takes 109 inputs; the bridge publishes the
    scene's 91 and the actor appends the cues as the env computes them, so it acts every step."""
    from skillgraph_cli.train import main as train_main

    agent_dir = tmp_path / "cued"
    code = train_main(["sac-q", "--env-id", "skillgraph/AssemblyCues-v0", "--from-bags", str(assembly_run.bag),
                       "--mix", "0.5", "--steps", "120", "--learning-starts", "60", "--max-steps", str(STEPS),
                       "--xi", str(XI), "--hidden", "16", "16", "--eval-episodes", "0", "--no-progress",
                       "--out", str(agent_dir)])
    assert code == 0
    with reserve_domain_id() as domain:
        res = run_stack(episodes=1, seed=SEED, checkpoint=agent_dir / "agent", scene="assembly", xi=XI,
                        max_steps=STEPS, out=tmp_path / "runs", domain_id=domain, timeout_s=180, log=lambda *a: None)
    assert res.ok, f"cued agent run failed: died={res.died}, logs in {res.run_dir}"
    assert [e["steps"] for e in res.result["episodes"]] == [STEPS]
    log = (res.run_dir / "logs" / "sacq_actor.log").read_text()
    assert "'malformed': 0" in log and "'policy_errors': 0" in log  # every observation taken and acted on


def test_a_bag_of_one_scene_is_refused_for_the_other(assembly_run, tmp_path, capsys):
    from skillgraph_cli.train import main as train_main

    code = train_main(["sac-q", "--env-id", "skillgraph/Stack-v0", "--from-bags", str(assembly_run.bag),
                       "--mix", "0.5", "--steps", "100", "--no-progress", "--out", str(tmp_path / "x")])
    assert code == 2
    err = capsys.readouterr().err
    assert "records the intentions" in err and "a bag of another scene" in err


def test_the_stacking_agent_is_refused_on_the_assembly_scene(tmp_path):
    from policies import SAC_Q_AGENT

    # The actor's configure refuses it; the launcher's lifecycle manager names the node and the reason.
    with reserve_domain_id() as domain, pytest.raises(LaunchError, match=r"^sacq_actor failed to configure: "
                                                                         r"parameter 'checkpoint': the agent was "
                                                                         r"trained with the intentions .* assembly"):
        run_stack(episodes=1, seed=0, checkpoint=SAC_Q_AGENT, scene="assembly", out=tmp_path,
                  domain_id=domain, timeout_s=60, log=lambda *a: None)
    (run_dir,) = tmp_path.iterdir()
    assert "configure failed: parameter 'checkpoint'" in (run_dir / "logs" / "sacq_actor.log").read_text()


def test_expert_options_are_checked(tmp_path):
    with pytest.raises(LaunchError, match="--order must be one of"):
        run_stack(scene="assembly", policy="expert", order="sideways", out=tmp_path)
    with pytest.raises(LaunchError, match="needs --scene assembly --policy expert"):
        run_stack(scene="stack", policy="expert", order="reverse", out=tmp_path)
    with pytest.raises(LaunchError, match="unknown SAC-Q scene"):
        run_stack(scene="kitchen", out=tmp_path)


def test_the_assembly_samples_by_default_and_either_scene_takes_sample_or_greedy():
    from ros_nodes.launch.launcher import acts_greedily, build_parser

    def greedy(*argv: str) -> bool:
        args = build_parser().parse_args(["run", *argv])
        return acts_greedily(args.scene, args.sample)

    assert greedy("--scene", "stack") and not greedy("--scene", "assembly")
    assert not greedy("--scene", "stack", "--sample") and greedy("--scene", "assembly", "--greedy")
    with pytest.raises(SystemExit):  # one or the other
        build_parser().parse_args(["run", "--scene", "assembly", "--sample", "--greedy"])
