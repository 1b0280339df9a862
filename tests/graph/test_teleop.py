"""Teleop on the graph: a scripted person's Twist demonstrations, fitted and run; a stranger refused.

The scripted person (``ros_nodes.scripted_teleop``) follows the scripted expert of D by
velocity commands only, as a person with a joystick would; an intruder on the same topic sends
a wild velocity 50 times a second. Only the named publisher moves the arm.
"""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import numpy as np
from geometry_msgs.msg import PoseStamped, Twist
from rclpy.qos import QoSProfile
from rclpy.serialization import deserialize_message

from msgs_py import convert, qos
from msgs_py import topics as T
from policies import SKILLS_DIR
from ros_helpers import RclpyContext, ros_domain, wait_for  # noqa: F401 - a fixture
from ros_nodes.launch.launcher import run_task
from ros_nodes.runtime.sender_take import SenderTake
from sim_bridge.tabletop.skill_rollout import skill_success_rate
from sim_bridge.tabletop.world import TabletopWorld
from skillgraph.skills.skill_file import load_skill
from skillgraph_cli import fit

PERSON = "skillgraph-scripted-teleop"
EPISODES, DEMO_SEED = 6, 0
HELD_OUT_SEEDS = range(100, 120)  # the fitted skill runs from starts no demonstration had
# recordings/eval/teleop/teleop_fit.json: five sessions like this one solved 21-30 of the starts
# 100-129 (14-20 of 100-119), the expert's own six demonstrations fitted alike all 30. Below half the
# teleop path lost something.
MIN_SOLVED = 10


def _solves(skill, seed: int) -> bool:
    with TabletopWorld() as world:  # a fresh world each: what the graph's sim starts from
        return skill_success_rate(world, skill, [seed])[0].success


def test_each_message_is_taken_with_its_own_publisher_s_node(ros_domain) -> None:
    with ros_domain.context() as ros:
        owner = ros.node("owner")
        reader = SenderTake.create(owner, "twist_in", Twist, "/teleop/cmd_vel", QoSProfile(depth=10))
        alice, mallory = ros.node("alice"), ros.node("mallory")
        pubs = {n: n.create_publisher(Twist, "/teleop/cmd_vel", QoSProfile(depth=10)) for n in (alice, mallory)}
        ros.spin_until(lambda: reader.subscription.get_publisher_count() == 2, 10, "both publishers")
        for node, x in ((alice, 1.0), (mallory, 2.0)):
            msg = Twist()
            msg.linear.x = x
            pubs[node].publish(msg)
        got: list[tuple[float, str | None]] = []

        def take() -> bool:
            got.extend((deserialize_message(d, Twist).linear.x, reader.publisher_node(g)) for d, g in reader.take())
            return len(got) >= 2

        ros.spin_until(take, 10, "both messages")
        reader.close()
    assert sorted(got) == [(1.0, "/alice"), (2.0, "/mallory")]


def _session(ros_domain, out: Path, episodes: int, *extra: str):
    """A teleop session of D with the scripted person: the session and its ROS domain. The session
    reserves a domain of its own (as a user's would) and says which: the person joins it."""
    session = ros_domain.start_node(
        ["skillgraph", "teleop", "--skill", "D", "--trusted-publisher", "/scripted_person", "--episodes",
         str(episodes), "--seed", str(DEMO_SEED), "--out", str(out), "--timeout", "150", *extra],
        name="teleop", env={"PYTHONUNBUFFERED": "1"})
    found = wait_for(lambda: re.search(r"in ROS domain (\d+)", session.output()) or session.poll() is not None, 60,
                     "the session's domain")
    assert isinstance(found, re.Match), session.output()
    domain = int(found.group(1))
    ros_domain.start_node([PERSON, "--skill", "D", "--name", "scripted_person"], name="person",
                          env={"ROS_DOMAIN_ID": str(domain)})
    return session, domain


def test_garbage_poses_are_counted_the_stranger_untrusts_the_run_and_the_episode_is_whole(ros_domain, tmp_path):
    session, domain = _session(ros_domain, tmp_path / "runs", 1)
    with RclpyContext(domain) as ros:
        node = ros.node("pose_forger")
        pub = node.create_publisher(PoseStamped, T.EE_POSE, qos.qos_for(T.EE_POSE))
        wrong_frame = convert.pose_to_msg([0.4, 0.0, 0.3], [1.0, 0.0, 0.0, 0.0], 10**15)
        wrong_frame.header.frame_id = "world"
        node.create_timer(0.02, lambda: pub.publish(wrong_frame))
        ros.spin_until(lambda: session.poll() is not None, 150, "the session's end")
    assert session.wait(timeout=10) == 3, session.output()  # a foreign publisher of poses: not trusted
    run_dir = next((tmp_path / "runs").iterdir())
    assert [o["success"] for o in json.loads((run_dir / "result.json").read_text())["episodes"]] == [True]
    counters = json.loads((run_dir / "reports" / "teleop.json").read_text())["counters"]
    assert counters["malformed_inputs"] > 10 and counters["foreign_publishers"] >= 1, counters
    assert {"safety_workspace", "safety_lead", "teleop_stale_holds", "teleop_scaled"} <= set(counters)  # all reported


def test_a_teleop_demonstration_is_recorded_fitted_and_runs(ros_domain, tmp_path) -> None:
    session, domain = _session(ros_domain, tmp_path / "runs", EPISODES, "--record")
    ros_domain.start_node([PERSON, "--intruder", "--name", "intruder"], name="intruder",
                          env={"ROS_DOMAIN_ID": str(domain)})
    assert session.wait(timeout=200) == 0, session.output()
    run_dir = next((tmp_path / "runs").iterdir())
    result = json.loads((run_dir / "result.json").read_text())
    assert [o["success"] for o in result["episodes"]] == [True] * EPISODES, result
    assert [o["seed"] for o in result["episodes"]] == list(range(DEMO_SEED, DEMO_SEED + EPISODES))
    # The stranger was refused, every time, and named; the person's commands were taken.
    assert result["refused_from"].get("/intruder", 0) > 50, result
    assert set(result["refused_from"]) == {"/intruder"}
    assert result["counters"]["teleop_accepted"] > 100

    skills = tmp_path / "skills"
    shutil.copytree(SKILLS_DIR, skills)
    assert fit.main(["--demos", str(run_dir / "bag"), "--skill", "D", "--out", str(skills / "D.json"),
                     "--overwrite"]) == 0
    fitted = json.loads((skills / "D.json").read_text())
    assert len(fitted["metadata"]["demos"][0]["segments"]) == EPISODES  # one demonstration per episode
    assert not np.allclose(fitted["means"], json.loads((SKILLS_DIR / "D.json").read_text())["means"])
    # Held out: starts no demonstration had. In process first (the graph in lockstep runs the same
    # steps), then on the graph from the first start it solved.
    skill = load_skill(skills / "D.json")
    solved = [seed for seed in HELD_OUT_SEEDS if _solves(skill, seed)]
    assert len(solved) >= MIN_SOLVED, f"the fitted D solved only seeds {solved} of {list(HELD_OUT_SEEDS)}"
    res = run_task("D", seed=solved[0], policy="n-gmm", skills_dir=skills, out=tmp_path / "eval", images=False,
                   log=lambda _line: None)
    assert res.result is not None and res.result["completed"] == 1, (solved[0], res.table())
