"""The stacking scene on the graph: stack_bridge + sacq_scheduler + sacq_actor (+ recorder).

The recorded bag must be exact for an off-policy learner: the same trajectories as the
environment gives for the same seeds and actions, with the behaviour probability of every
action, and the scheduler's intention stream at the right period.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from msgs_py import convert, qos, sacq_msgs
from msgs_py import topics as T
from ros_helpers import reserve_domain_id, ros_domain, script  # noqa: F401 - ros_domain is a fixture
from ros_nodes.launch.launcher import run_stack
from skillgraph.bags.rosbag import BagWriter, read_bag
from skillgraph.bags.trust import PUBLISHERS_KEY
from skillgraph.errors import BagError
from skillgraph.sacq.bag import fill_trajectory_replay, read_trajectories
from skillgraph.sacq.trajectory_replay import BehaviourProbabilityError, TrajectoryReplay
from skillgraph.wire.intentions import INTENTIONS
from skillgraph.wire.sacq import RecordError, make_label, parse_record

pytestmark = pytest.mark.slow  # separate node processes on DDS

XI, STEPS, SEED = 10, 25, 5


@pytest.fixture(scope="module")
def tiny_checkpoint(tmp_path_factory):
    from sim_bridge.stacking.env import STATE_SIZE
    from skillgraph.sacq.agent import SACQAgent, SACQConfig
    from skillgraph.sacq.scheduler import make_scheduler
    from skillgraph.sacq.train import save_checkpoint

    path = tmp_path_factory.mktemp("sacq") / "agent"
    agent = SACQAgent(SACQConfig(obs_dim=STATE_SIZE, hidden=(16, 16), head_hidden=8, seed=3, xi=XI, horizon=STEPS))
    save_checkpoint(agent, make_scheduler("sac-q", XI, STEPS), path, {})
    return path


@pytest.fixture(scope="module")
def stack_run(tiny_checkpoint, tmp_path_factory):
    out = tmp_path_factory.mktemp("runs")
    with reserve_domain_id() as domain:
        res = run_stack(episodes=2, seed=SEED, record=True, checkpoint=tiny_checkpoint, scheduler="uniform",
                        greedy=False, xi=XI, max_steps=STEPS, out=out, domain_id=domain, timeout_s=180,
                        log=lambda *a: None)
    assert res.ok, f"stack run failed: died={res.died}, logs in {res.run_dir}"
    return res


def test_stack_run_reports_every_episode(stack_run):
    eps = stack_run.result["episodes"]
    assert [e["episode"] for e in eps] == [0, 1] and [e["seed"] for e in eps] == [SEED, SEED + 1]
    assert all(e["steps"] == STEPS for e in eps)
    assert "episodes stacked" in stack_run.table()


def test_intention_stream_has_the_scheduler_period(stack_run):
    msgs = read_bag(stack_run.bag, [T.SACQ_INTENTION])[T.SACQ_INTENTION]
    points = [(v["episode"], v["step"]) for v, _ in (parse_record(m, "intention") for _, m in msgs)]
    assert points == [(e, s) for e in (0, 1) for s in range(0, STEPS, XI)]
    for _, m in msgs:  # uniform scheduler: its probabilities travel with the choice
        _, probs = parse_record(m, "intention", len(INTENTIONS))
        np.testing.assert_allclose(probs, 1 / len(INTENTIONS))


def test_bag_trajectories_equal_the_environment_and_carry_behaviour_probabilities(stack_run, tiny_checkpoint):
    from sim_bridge.stacking.env import StackEnv
    from skillgraph.sacq.agent import SACQAgent

    got = read_trajectories(stack_run.bag)
    assert got.dropped_partial == 0 and [t.episode for t in got.trajectories] == [0, 1]
    agent = SACQAgent.load(tiny_checkpoint)
    intentions = {(v["episode"], v["step"]): INTENTIONS.index(v["name"]) for v, _ in
                  (parse_record(m, "intention")
                   for _, m in read_bag(stack_run.bag, [T.SACQ_INTENTION])[T.SACQ_INTENTION])}
    env = StackEnv(max_steps=STEPS)
    try:
        for tr in got.trajectories:
            assert len(tr) == STEPS and tr.truncated[-1] and not tr.terminated.any()
            obs, _ = env.reset(seed=SEED + tr.episode)
            np.testing.assert_array_equal(tr.obs[0], obs)
            for t in range(STEPS):
                # the intention that acted is the one scheduled for this segment
                assert tr.intentions[t] == intentions[(tr.episode, t - t % XI)]
                # b is the acting head's probability of the action taken (sampled: not greedy)
                p = agent.probabilities(tr.obs[t], int(tr.intentions[t]))
                assert tr.behaviour_probs[t] == pytest.approx(p[tr.actions[t]], rel=1e-5)
                obs, _, _, _, info = env.step(int(tr.actions[t]))
                np.testing.assert_array_equal(tr.obs[t + 1], obs)
                np.testing.assert_array_equal(tr.rewards[t], info["rewards"])
    finally:
        env.close()
    replay = TrajectoryReplay(200, tr.obs.shape[1], len(INTENTIONS), 8)
    assert fill_trajectory_replay([stack_run.bag], replay) == (2, 2 * STEPS)
    assert len(replay) == 2 * STEPS


def test_trainer_learns_from_the_recorded_bag_with_no_simulator(stack_run, tmp_path):
    from skillgraph.sacq.agent import SACQAgent
    from skillgraph_cli.train import main as train_main

    out = tmp_path / "from-bags"
    code = train_main(["sac-q", "--from-bags", str(stack_run.bag), "--steps", "5", "--xi", str(XI),
                       "--max-steps", str(STEPS), "--hidden", "16", "16", "--no-progress", "--out", str(out)])
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["episodes"] == 2 and summary["steps"] == 2 * STEPS and summary["updates"] == 5
    assert SACQAgent.load(out / "agent").updates == 5
    assert (out / "agent" / "scheduler.json").is_file()


@pytest.fixture(scope="module")
def expert_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("expert_runs")
    with reserve_domain_id() as domain:
        res = run_stack(episodes=1, seed=SEED, record=True, policy="expert", epsilon=0.3, xi=XI, max_steps=STEPS,
                        out=out, domain_id=domain, timeout_s=180, static_every=5, log=lambda *a: None)
    assert res.ok, f"expert run failed: died={res.died}, logs in {res.run_dir}"
    return res


def test_expert_bags_carry_the_epsilon_soft_probability_of_every_action(expert_run):
    from sim_bridge.stacking.env import StackEnv
    from sim_bridge.stacking.expert import StackExpert

    (tr,) = read_trajectories(expert_run.bag).trajectories
    assert len(tr) == STEPS and (tr.intentions == INTENTIONS.index("stack")).all()
    expert = StackExpert()
    env = StackEnv(max_steps=STEPS)
    try:
        obs, _ = env.reset(seed=SEED)
        for t in range(STEPS):
            np.testing.assert_array_equal(tr.obs[t], obs)
            took_expert = tr.actions[t] == expert.act(obs)
            # b = (1 - eps) [a = expert] + eps / 8 with eps = 0.3: never 0, as Retrace needs
            assert tr.behaviour_probs[t] == pytest.approx(0.7 + 0.3 / 8 if took_expert else 0.3 / 8)
            obs, _, _, _, info = env.step(int(tr.actions[t]))
            np.testing.assert_array_equal(tr.rewards[t], info["rewards"])
    finally:
        env.close()


def test_stack_run_records_the_static_camera_for_a_gif(expert_run, tmp_path):
    from skillgraph.views.gif import image_array, write_gif

    frames = read_bag(expert_run.bag, [T.STATIC_IMAGE]).get(T.STATIC_IMAGE, [])
    assert 1 <= len(frames) <= 6  # steps 0, 5, ..., 25 (best effort: one may be lost)
    assert image_array(frames[0][1], "frame 0").shape == (200, 200, 3)
    assert write_gif(expert_run.bag, T.STATIC_IMAGE, tmp_path / "ep.gif") == len(frames)


def test_trainer_mixes_the_expert_bag_into_online_training(expert_run, tmp_path):
    from skillgraph_cli.train import main as train_main

    out = tmp_path / "mixed"
    code = train_main(["sac-q", "--from-bags", str(expert_run.bag), "--mix", "0.5", "--steps", "60",
                       "--learning-starts", "20", "--batch", "4", "--n-steps", "4", "--xi", str(XI),
                       "--max-steps", str(STEPS), "--hidden", "16", "16", "--eval-every", "60",
                       "--eval-episodes", "1", "--no-progress", "--out", str(out)])
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["env_steps"] == 60 and summary["episodes"] == 2  # the third episode did not fit
    assert summary["demonstrations"]["episodes"] == 1 and summary["demonstrations"]["windows_per_update"] == 2
    assert summary["demonstrations"]["sources"] == [str(expert_run.bag)]
    assert summary["updates"] > 0
    # A mix outside [0, 1], or one without bags, is refused with the reason (exit 2).
    assert train_main(["sac-q", "--from-bags", str(expert_run.bag), "--mix", "1.5", "--steps", "10",
                       "--out", str(tmp_path / "bad")]) == 2
    assert train_main(["sac-q", "--mix", "0.5", "--steps", "10", "--out", str(tmp_path / "bad2")]) == 2


def test_run_stack_refuses_a_bad_epsilon_or_a_scheduler_for_the_expert(tmp_path):
    from ros_nodes.launch.launcher import LaunchError

    with pytest.raises(LaunchError, match="epsilon"):
        run_stack(policy="expert", epsilon=1.5, out=tmp_path)
    with pytest.raises(LaunchError, match="scheduler main"):
        run_stack(policy="expert", scheduler="uniform", out=tmp_path)
    with pytest.raises(LaunchError, match="sac-q or expert"):
        run_stack(policy="greedy", out=tmp_path)


def _write_bag(path, with_actions: bool, bad_label: bool = False, second_actor: bool = False,
               publishers: dict | None = None) -> None:
    with BagWriter(path) as bag:
        if publishers is not None:
            bag.set_metadata(PUBLISHERS_KEY, json.dumps(publishers))
        topics = [T.SACQ_OBSERVATION, T.SACQ_REWARDS] + ([T.SACQ_ACTION] if with_actions else [])
        for t in topics:
            bag.add_topic(t, T.TOPIC_TYPES[t], qos.offered_qos(t))
        stamp = 1
        for step in range(3):
            bag.write(T.SACQ_OBSERVATION, stamp, convert.to_cdr(sacq_msgs.observation_to_msg(np.zeros(4), 0, step,
                                                                                             stamp)))
            if with_actions:
                msg = sacq_msgs.action_to_msg(2, 0.5, 0, 0, step, stamp)
                if bad_label:
                    msg.intention = "fly"
                bag.write(T.SACQ_ACTION, stamp + 1, convert.to_cdr(msg))
                if second_actor:  # another answer to an observation published once
                    bag.write(T.SACQ_ACTION, stamp + 1,
                              convert.to_cdr(sacq_msgs.action_to_msg(6, 1.0, 0, 0, step, stamp)))
            bag.write(T.SACQ_REWARDS, stamp + 2, convert.to_cdr(
                sacq_msgs.rewards_to_msg(np.zeros(len(INTENTIONS)), 0, step, False, step == 2, stamp + 3)))
            stamp += 3
        bag.write(T.SACQ_OBSERVATION, stamp, convert.to_cdr(sacq_msgs.observation_to_msg(np.zeros(4), 0, 3, stamp)))


def test_bag_without_behaviour_probabilities_is_refused_for_retrace(tmp_path):
    _write_bag(tmp_path / "no_b", with_actions=False)
    with pytest.raises(BehaviourProbabilityError, match="cannot be used for Retrace"):
        read_trajectories(tmp_path / "no_b")
    _write_bag(tmp_path / "ok", with_actions=True)
    assert len(read_trajectories(tmp_path / "ok").trajectories[0]) == 3
    _write_bag(tmp_path / "bad", with_actions=True, bad_label=True)
    with pytest.raises(BagError, match="unknown intention 'fly'"):
        read_trajectories(tmp_path / "bad")


def test_a_bag_with_a_second_publishers_actions_is_refused(tmp_path):
    _write_bag(tmp_path / "two_actors", with_actions=True, second_actor=True)
    with pytest.raises(BagError, match="2 /sacq/action records for episode 0 step 0, observed 1 time"):
        read_trajectories(tmp_path / "two_actors")
    _write_bag(tmp_path / "counted", with_actions=True, publishers={T.SACQ_ACTION: 2, T.SACQ_OBSERVATION: 1})
    with pytest.raises(BagError, match="2 publishers on /sacq/action"):
        read_trajectories(tmp_path / "counted")
    _write_bag(tmp_path / "one_each", with_actions=True, publishers={t: 1 for t in T.SACQ_TOPICS})
    assert len(read_trajectories(tmp_path / "one_each").trajectories) == 1


@pytest.mark.parametrize("scene", ["stack", "assembly"])
def test_bridge_ignores_and_counts_malformed_actions(ros_domain, scene):
    from skillgraph_interfaces.msg import SacqAction, SacqObservation, SacqRewards

    from sim_bridge.sacq_scenes import scene as sacq_scene

    intentions = sacq_scene(scene).intentions()
    bridge = ros_domain.start_node([script(f"skillgraph-{scene}-bridge"), "--ros-args", "-p", "episodes:=1",
                                    "-p", "max_steps:=2", "-p", "wait_for_subscribers:=1"])
    with ros_domain.context() as ros:
        node = ros.node("probe")
        obs, rewards = [], []
        node.create_subscription(SacqObservation, T.SACQ_OBSERVATION, obs.append, qos.qos_for(T.SACQ_OBSERVATION))
        node.create_subscription(SacqRewards, T.SACQ_REWARDS, rewards.append, qos.qos_for(T.SACQ_REWARDS))
        pub = node.create_publisher(SacqAction, T.SACQ_ACTION, qos.qos_for(T.SACQ_ACTION))
        ros.spin_until(lambda: obs and pub.get_subscription_count(), 30, "the first observation")
        bad = [sacq_msgs.action_to_msg(9, 0.5, 0, 0, 0, 0),  # no such action
               sacq_msgs.action_to_msg(1, float("nan"), 0, 0, 0, 0)]  # NaN b(a|s)
        wrong = sacq_msgs.action_to_msg(1, 0.5, 0, 0, 0, 0)
        wrong.stamp.nanosec = 2_000_000_000  # no simulated time
        bad.append(wrong)
        for msg in bad:
            pub.publish(msg)
        ros.spin_for(0.5)
        assert not rewards  # nothing was executed
        for step in range(2):  # the loop goes on with good actions
            pub.publish(sacq_msgs.action_to_msg(4, 1.0, 0, 0, step, step * round(1e9 / 15)))
            ros.spin_until(lambda step=step: len(rewards) > step, 10, f"rewards of step {step}")
        values, _ = parse_record(rewards[-1], "rewards", len(intentions), intentions)
        assert values["truncated"] and values["step"] == 1
    assert bridge.wait(30) == 0
    log = bridge.output()
    assert "'malformed': 3" in log and "unknown action index" in log


def test_actor_and_scheduler_ignore_and_count_malformed_records(ros_domain, tiny_checkpoint):
    """Bad observations and intentions are logged and counted; both nodes go on and answer
    the next good record (the scheduler an intention, the actor an action)."""
    from skillgraph_interfaces.msg import SacqAction, SacqIntention, SacqObservation

    from sim_bridge.stacking.env import STATE_SIZE

    actor = ros_domain.start_node([script("skillgraph-actor"), "--ros-args", "-p", f"checkpoint:={tiny_checkpoint}",
                                   "-p", f"xi:={XI}"])
    scheduler = ros_domain.start_node([script("skillgraph-scheduler"), "--ros-args", "-p", "mode:=uniform",
                                       "-p", f"xi:={XI}"])
    with ros_domain.context() as ros:
        node = ros.node("probe")
        actions, intentions = [], []
        node.create_subscription(SacqAction, T.SACQ_ACTION, actions.append, qos.qos_for(T.SACQ_ACTION))
        node.create_subscription(SacqIntention, T.SACQ_INTENTION,  # the scheduler's, not our own bad one
                                 lambda m: m.name != "fly" and intentions.append(m), qos.qos_for(T.SACQ_INTENTION))
        pub_obs = node.create_publisher(SacqObservation, T.SACQ_OBSERVATION, qos.qos_for(T.SACQ_OBSERVATION))
        pub_int = node.create_publisher(SacqIntention, T.SACQ_INTENTION, qos.qos_for(T.SACQ_INTENTION))
        # Intention subscribers: the probe's own and the actor's (>= 1 was met by the probe alone,
        # and the bad intention could then go out before the actor had matched).
        ros.spin_until(lambda: pub_obs.get_subscription_count() >= 2 and pub_int.get_subscription_count() >= 2
                       and node.count_publishers(T.SACQ_ACTION) and node.count_publishers(T.SACQ_INTENTION), 30,
                       "actor and scheduler on the graph")
        obs = np.zeros(STATE_SIZE)
        short = sacq_msgs.observation_to_msg(obs[:3], 0, 1, 0)  # wrong size: the actor refuses it (no scheduling step)
        nan = sacq_msgs.observation_to_msg(obs, 0, 0, 0)
        nan.state = [float("nan")] + list(nan.state[1:])  # NaN: both refuse it
        garbled = sacq_msgs.observation_to_msg(obs, 0, 0, 0)
        garbled.stamp.sec = -1  # before the simulation began: both refuse it
        for msg in (short, nan, garbled):
            pub_obs.publish(msg)
        unknown = sacq_msgs.intention_to_msg(0, np.full(len(INTENTIONS), 0.2), 0, 0, 0)
        unknown.name = "fly"
        pub_int.publish(unknown)
        ros.spin_for(0.5)
        assert not actions and not intentions  # nothing was answered
        pub_obs.publish(sacq_msgs.observation_to_msg(obs, 0, 0, 0))  # a good one: scheduled, then acted on
        ros.spin_until(lambda: intentions and actions, 15, "an intention and an action for the good observation")
        values, data = parse_record(actions[-1], "action")
        assert (values["episode"], values["step"]) == (0, 0) and 0 <= data[0] < 8 and 0 < data[1] <= 1
    assert actor.stop() == 0 and scheduler.stop() == 0
    actor_log, scheduler_log = actor.output(), scheduler.output()
    assert "'malformed': 4" in actor_log and "'actions': 1" in actor_log, actor_log[-2000:]
    assert "'malformed': 2" in scheduler_log and "'decisions': 1" in scheduler_log, scheduler_log[-2000:]
    assert "malformed intention ignored" in actor_log and "malformed observation ignored" in scheduler_log


def test_run_stack_refuses_a_missing_checkpoint(tmp_path):
    from ros_nodes.launch.launcher import LaunchError

    with pytest.raises(LaunchError, match="no/such/agent"):
        run_stack(checkpoint=tmp_path / "no/such/agent", out=tmp_path)


def test_sacq_report_averages_seeds_and_finds_the_first_success(tmp_path):
    from skillgraph_cli.sacq_report import main as report_main

    for name, rates in (("sac-q-s0", [0.0, 0.5, 1.0]), ("sac-q-s1", [0.0, 0.9, 0.9]), ("main-only-s0", [0, 0, 0])):
        d = tmp_path / "runs" / name
        d.mkdir(parents=True)
        rows = ["env_steps,updates,intention,success_rate,mean_return,main_success_rate,wall_s"]
        rows += [f"{i * 100},0,{'reach' if 'sac-q' in name else 'stack'},{r},0,0,{i}" for i, r in enumerate(rates)]
        (d / "eval.csv").write_text("\n".join(rows) + "\n")
    # training episodes: the first lift at 240 actions, lift in 2 of 3 episodes, stack never
    (tmp_path / "runs" / "sac-q-s0" / "log.csv").write_text(
        "episode,env_steps,return_lift,return_stack,wall_s\n0,120,0.0,0.0,1\n1,240,3.0,0.0,2\n2,360,1.0,0.0,3\n")
    assert report_main([str(tmp_path / "runs"), "--out", str(tmp_path / "out")]) == 0
    res = json.loads((tmp_path / "out" / "results.json").read_text())["runs"]
    assert res["sac-q"]["0"]["training_rewards"] == {
        "lift": {"first_fired_at_actions": 240, "episodes_fired": 2, "episodes": 3},
        "stack": {"first_fired_at_actions": None, "episodes_fired": 0, "episodes": 3}}
    assert res["sac-q"]["0"]["first_actions_at_80pct"] == {"reach": 200}
    assert res["sac-q"]["1"]["first_actions_at_80pct"] == {"reach": 100}
    assert res["main-only"]["0"]["last_success"] == {"stack": 0.0}
    assert (tmp_path / "out" / "curves.png").stat().st_size > 1000
    assert report_main([str(tmp_path / "nothing-here"), "--out", str(tmp_path / "o2")]) == 2
    # --compare: one method's runs from two folders side by side
    assert report_main(["--compare", f"few={tmp_path / 'runs'}", f"same={tmp_path / 'runs'}", "--out",
                        str(tmp_path / "cmp")]) == 0
    cmp = json.loads((tmp_path / "cmp" / "compare.json").read_text())
    assert set(cmp["runs"]) == {"few", "same"} and cmp["runs"]["few"]["1"]["last_success"] == {"reach": 0.9}
    assert (tmp_path / "cmp" / "compare.png").stat().st_size > 1000
    assert report_main(["--compare", "no-equals-sign", "--out", str(tmp_path / "o3")]) == 2
    assert report_main(["--compare", f"x={tmp_path / 'runs'}", "--method", "sac-u", "--out",
                        str(tmp_path / "o4")]) == 2  # no sac-u runs there


def _legacy_record(label: str, data) -> object:
    """A legacy labelled record (std_msgs/Float64MultiArray), as bags recorded before the typed messages hold."""
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension

    values = np.asarray(data, dtype=np.float64)
    msg = Float64MultiArray(data=values.tolist())
    msg.layout.dim = [MultiArrayDimension(label=label, size=values.size, stride=values.size)]
    return msg


@pytest.mark.parametrize("label, data, message", [
    ("rewards;intentions=reach,move,lift,hover,stack;episode=0;step=1;terminated=maybe;truncated=false",
     [0.0] * 5, "terminated='maybe'"),
    ("rewards;intentions=reach,stack;episode=0;step=1;terminated=false;truncated=false", [0.0] * 5, "intentions must"),
    ("rewards;episode=0;step=1", [0.0] * 5, "has keys"),
    ("observation;episode=-1;step=0", [0.0] * 5, "episode must be >= 0"),
    ("observation;episode=x;step=0", [0.0] * 5, "not an integer"),
    ("observation;episode=0;step=0;stamp_ns=soon", [0.0] * 5, "stamp_ns='soon' is not an integer"),
    ("observation;episode=0;step=0;stamp_ns=-5", [0.0] * 5, "stamp_ns must be >= 0"),
    ("observation;episode=0;stamp_ns=5;step=0", [0.0] * 5, "has keys"),
    ("observation;episode=0;step=0;stamp_ns=5;seed=3", [0.0] * 5, "has keys"),
    ("observation;episode=0;step=0;seed=x", [0.0] * 5, "seed='x' is not an integer"),
    ("observation;episode=0;step=0;seed=-2", [0.0] * 5, "seed must be >= 0"),
    ("action;intention=lift;episode=0;step=0;seed=3", [0.0] * 2, "has keys"),
])
def test_malformed_legacy_sacq_records_are_refused_with_the_reason(label, data, message):
    with pytest.raises(RecordError, match=message):
        parse_record(_legacy_record(label, data), label.split(";")[0])


def test_sacq_record_with_nan_or_wrong_size_is_refused():
    for msg in (sacq_msgs.observation_to_msg(np.array([0.0, np.nan]), 3, 4, 0),
                _legacy_record(make_label("observation", episode=3, step=4), [0.0, np.nan])):
        with pytest.raises(RecordError, match=r"episode 3, step 4\) holds NaN"):
            parse_record(msg, "observation")
    for msg in (sacq_msgs.observation_to_msg(np.zeros(4), 3, 4, 0),
                _legacy_record(make_label("observation", episode=3, step=4), [0.0] * 4)):
        with pytest.raises(RecordError, match="expected 5"):
            parse_record(msg, "observation", 5)


def test_the_stacking_graph_publishes_its_simulated_time(stack_run):
    """/clock advances 1/15 s per action over both episodes (nodes on use_sim_time need it)."""
    clocks = [convert.msg_to_clock(m) for _, m in read_bag(stack_run.bag, [T.CLOCK])[T.CLOCK]]
    assert clocks == sorted(clocks) and clocks[0] == 0
    assert clocks[-1] == 2 * STEPS * round(1e9 / 15)


def test_sacq_records_carry_the_simulated_time_of_their_step(stack_run):
    """Every /sacq record is stamped (issue 13): an observation, its intention and its action
    with the time of that state, the rewards with the time after the step, on /clock's time line."""
    msgs = read_bag(stack_run.bag, list(T.SACQ_TOPICS))
    kinds = {T.SACQ_OBSERVATION: "observation", T.SACQ_INTENTION: "intention", T.SACQ_ACTION: "action",
             T.SACQ_REWARDS: "rewards"}
    stamps = {kind: {(v["episode"], v["step"]): v["stamp_ns"] for v, _ in (parse_record(m, kind) for _, m in msgs[t])}
              for t, kind in kinds.items()}
    dt = round(1e9 / 15)
    obs = stamps["observation"]
    assert obs[(0, 0)] == 0 and obs[(1, 0)] == STEPS * dt  # the clock runs on over episodes
    for (ep, step), stamp in obs.items():
        assert stamp == (ep * STEPS + step) * dt, (ep, step, stamp)
    for key, stamp in stamps["action"].items():
        assert stamp == obs[key]
    for key, stamp in stamps["intention"].items():
        assert stamp == obs[key]
    for (ep, step), stamp in stamps["rewards"].items():
        assert stamp == obs[(ep, step + 1)]
    # A legacy record without a stamp (bags from before stamps) still reads, as None.
    old = _legacy_record(make_label("observation", episode=0, step=0), [0.0] * 3)
    assert parse_record(old, "observation")[0]["stamp_ns"] is None


def test_bag_episodes_carry_their_reset_seed_and_merge_by_it(stack_run):
    """Observations record the episode's reset seed (seed + episode), so bags from many robots
    merge by seed and stamp whatever order they are given or read in; seedless ones follow."""
    import dataclasses

    from skillgraph.sacq.bag import merge_order

    trs = read_trajectories(stack_run.bag).trajectories
    assert [t.seed for t in trs] == [SEED, SEED + 1]
    assert [t.stamp_ns for t in trs] == [0, STEPS * round(1e9 / 15)] and trs[0].bag == str(stack_run.bag)
    other = [dataclasses.replace(t, seed=t.seed - 1, bag="robot2") for t in trs]  # seeds 4, 5 from elsewhere
    old = [dataclasses.replace(t, seed=None, stamp_ns=None, bag="before") for t in trs]
    merged = [id(t) for t in merge_order([*old, *trs, *other])]
    assert [id(t) for t in merge_order([*other, *old, *trs[::-1]])] == merged  # the given order does not matter
    by_id = {id(t): t for t in [*old, *trs, *other]}
    assert [(by_id[i].seed, by_id[i].bag) for i in merged[:4]] == [
        (4, "robot2"), (5, str(stack_run.bag)), (5, "robot2"), (6, str(stack_run.bag))]
    assert merged[4:] == [id(t) for t in old]  # seedless episodes (older bags) follow, in the order given
    with pytest.raises(RecordError, match="observation records only"):
        make_label("action", seed=3, intention="lift", episode=0, step=0)


def test_held_out_evaluation_reports_greedy_and_sampled_success(tiny_checkpoint, tmp_path):
    from skillgraph_cli.sacq_eval import main as eval_main

    out = tmp_path / "eval"
    assert eval_main([str(tiny_checkpoint), "--episodes", "2", "--max-steps", "5", "--first-seed", "900000",
                      "--all-intentions", "--out", str(out)]) == 0
    doc = json.loads((out / "results.json").read_text())
    assert doc["protocol"]["seeds"] == "900000..900001"
    (res,) = doc["results"]
    assert set(res["modes"]) == {"greedy", "sampled"} and set(res["modes"]["greedy"]) == set(INTENTIONS)
    for per in res["modes"].values():
        for v in per.values():
            assert 0.0 <= v["success_rate"] <= 1.0 and v["successes"] == round(2 * v["success_rate"])
    assert eval_main([str(tmp_path / "not-an-agent")]) == 2
