"""``skillgraph serve`` driven by a plain rclpy client (``ros_nodes.commander.SkillCommander``).

One server for the module (``skillgraph serve --policy n-gmm``, in a ROS domain it reserves
itself and prints): an ``ExecuteTask`` goal runs with feedback on every judged step and ends
with the outcomes the sequencer published on ``/sequencer/result``; a cancel holds the end
effector from the step after the sequencer took it (targets equal the measured pose); a
second goal preempts the first (ABORTED, "preempted"); goals naming an unknown skill, another
policy or a seed below -1 are rejected. Every wait is bounded; the server runs in its own
session, is stopped with SIGTERM (exit 0) and none of its node processes outlives it.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from ros_helpers import alive, child_pids, wait_for

pytestmark = [pytest.mark.slow, pytest.mark.timeout(240)]  # a graph of node processes

START_TIMEOUT_S = 90
STEP_NS = 33_333_333  # one control step at 30 Hz (the stamps are sim time)
STATUS_SUCCEEDED, STATUS_CANCELED, STATUS_ABORTED = 4, 5, 6  # action_msgs/GoalStatus


@pytest.fixture(scope="module")
def commander(tmp_path_factory) -> Iterator:
    from ros_nodes.commander import SkillCommander
    from ros_nodes.launch.serve import ServerProcess

    server = ServerProcess("--policy", "n-gmm", "--out", str(tmp_path_factory.mktemp("serve")))
    sc = None
    try:
        sc = SkillCommander(domain_id=server.domain(START_TIMEOUT_S))
        sc.server_domain = server.domain()  # type: ignore[attr-defined]
        yield sc
    finally:
        if sc is not None:
            sc.close()
        nodes = child_pids(server.proc.pid)  # the graph's node processes
        code = server.stop()
        left = [p for p in nodes if alive(p)]
        for pid in left:
            os.kill(pid, signal.SIGKILL)
        assert code == 0, "\n".join(server.lines[-30:])
        assert len(nodes) >= 3 and not left, f"node processes {nodes}; left behind by the server: {left}"


def _watch(sc) -> dict[str, list]:
    """The client's own view of the graph: poses, targets, progress and results, as they arrive."""
    from geometry_msgs.msg import PoseStamped
    from skillgraph_interfaces.msg import SequencerProgress, TaskResult

    from msgs_py import qos
    from msgs_py import topics as T

    seen: dict[str, list] = {"pose": [], "target": [], "progress": [], "result": []}
    for key, typ, topic in (("pose", PoseStamped, T.EE_POSE), ("target", PoseStamped, T.POSE_TARGET),
                            ("progress", SequencerProgress, T.SEQUENCER_PROGRESS),
                            ("result", TaskResult, T.SEQUENCER_RESULT)):
        sc.node.create_subscription(typ, topic, seen[key].append, qos.qos_for(topic))
    return seen


def _ns(stamp) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def test_a_goal_runs_with_feedback_on_every_step_and_the_published_outcomes(commander):
    seen = _watch(commander)
    commander.spin(0.5)
    run = commander.send_task("ABCD", seed=3)
    result = commander.wait(run, 120)
    assert [o.skill for o in result.outcomes][:1] == ["A"] and result.message, result
    assert run.status == (STATUS_SUCCEEDED if result.completed == 4 else STATUS_ABORTED), (run.status, result)
    commander.spin(0.5)
    published = seen["result"][-1]
    assert published.task == "ABCD"
    assert [(s.skill, s.success, s.steps) for s in published.skills] == [
        (o.skill, o.success, o.steps) for o in result.outcomes]
    # Feedback on every judged step: within each skill the step counts 0, 1, 2, ... without a gap.
    for skill in {o.skill for o in result.outcomes}:
        steps = [f.step for f in run.feedback if f.skill == skill]
        assert steps == list(range(len(steps))), (skill, steps[:20])
    assert sum(1 for f in run.feedback if f.skill) == sum(o.steps for o in result.outcomes)
    assert {f.skill_count for f in run.feedback} == {4}


def test_skillgraph_run_on_a_served_domain_sends_its_task_as_a_goal(commander, tmp_path):
    exe = Path(sys.executable).parent / "skillgraph"
    base = [str(exe), "run", "--task", "B", "--seed", "4", "--domain-id", str(commander.server_domain),
            "--out", str(tmp_path / "runs")]
    out = subprocess.run(base, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "goes to it as a goal" in out.stdout and re.search(r"task B: [01]/1 skills completed", out.stdout)
    assert not (tmp_path / "runs").exists()  # no graph of its own: the server ran it
    refused = subprocess.run(base + ["--policy", "sac-n-gmm"], capture_output=True, text=True, timeout=120)
    assert refused.returncode == 2 and "rejected the goal" in refused.stderr, refused.stdout + refused.stderr


def test_cancel_holds_the_pose_from_the_next_step(commander):
    seen = _watch(commander)
    run = commander.send_task("CD", seed=2)
    commander.spin(1.5)
    assert run.feedback, "no feedback in 1.5 s of a running goal"
    assert commander.cancel(run)
    result = commander.wait(run, 30)
    assert run.status == STATUS_CANCELED and "canceled" in result.message, (run.status, result.message)
    commander.spin(1.0)
    stops = [_ns(p.header.stamp) for p in seen["progress"] if p.state == "done" and not p.ended_skill]
    assert stops, "the sequencer published no stop"
    stop = stops[-1]
    poses = {_ns(p.header.stamp): p.pose for p in seen["pose"]}
    after = [t for t in seen["target"] if _ns(t.header.stamp) > stop and _ns(t.header.stamp) in poses]
    assert len(after) > 10, "too few targets after the cancel to judge the hold"
    first = min(_ns(t.header.stamp) for t in after)
    # Held from the very next step (stamps are rounded to the ns: one step is 33333333 or 33333334 ns).
    assert round((first - stop) / STEP_NS) <= 1, (first, stop)
    for t in after:
        p = poses[_ns(t.header.stamp)]
        got = np.array([t.pose.position.x, t.pose.position.y, t.pose.position.z])
        np.testing.assert_allclose(got, [p.position.x, p.position.y, p.position.z], atol=1e-9)


def test_a_second_goal_preempts_the_first(commander):
    first = commander.send_task("ABCD", seed=5)
    commander.spin(1.0)
    second = commander.send_task(skills=["B", "A"], seed=4)
    r1 = commander.wait(first, 30)
    assert first.status == STATUS_ABORTED and "preempted" in r1.message, (first.status, r1.message)
    r2 = commander.wait(second, 60)
    assert second.status in (STATUS_SUCCEEDED, STATUS_ABORTED) and r2.outcomes and r2.outcomes[0].skill == "B"


@pytest.mark.parametrize("goal", [dict(task="AZ"), dict(task="AB", policy="sac-q"), dict(task="AB", seed=-2),
                                  dict(task="")])
def test_bad_goals_are_rejected(commander, goal):
    from ros_nodes.commander import CommanderError

    with pytest.raises(CommanderError, match="rejected"):
        commander.send_task(**goal)


# ------------------------------------------------------------------ skills swapped while running

def _call(sc, client, request, timeout_s: float = 10.0):
    assert client.wait_for_service(timeout_sec=timeout_s), "no executor service"
    future = client.call_async(request)
    sc._ros.spin_until(future.done, timeout_s, "the executor's answer")
    return future.result()


def test_a_trusted_server_refuses_goals_while_a_stranger_s_client_is_on_the_graph(tmp_path):
    from rclpy.action import ActionClient
    from skillgraph_interfaces.action import ExecuteTask

    from ros_nodes.commander import CommanderError, SkillCommander
    from ros_nodes.launch.serve import ServerProcess

    server = ServerProcess("--policy", "n-gmm", "--trusted-client", "/skill_commander", "--out", str(tmp_path))
    try:
        with SkillCommander(domain_id=server.domain(START_TIMEOUT_S)) as sc:
            assert sc.run_task("B", seed=4, timeout_s=60).outcomes  # the trusted client alone: taken

            def refused() -> bool:
                try:
                    sc.cancel(sc.send_task("B", seed=4))
                except CommanderError as exc:
                    return "rejected" in str(exc)
                return False

            stranger = sc._ros.node("mallory")
            client = ActionClient(stranger, ExecuteTask, "execute_task")
            wait_for(refused, 20, "a goal refused while mallory's client is there", interval=0.5)
            client.destroy()
            stranger.destroy_node()
            wait_for(lambda: not refused(), 20, "goals taken again once mallory left", interval=0.5)
    finally:
        assert server.stop() == 0, "\n".join(server.lines[-30:])
    report = json.loads(next(tmp_path.glob("*/reports/sequencer.json")).read_text())
    assert report["counters"]["goals_foreign"] >= 1, report


def test_a_skill_swapped_mid_task_runs_from_its_next_start_and_the_bag_says_which(tmp_path):
    import json

    from rosbags.highlevel import AnyReader
    from skillgraph_interfaces.srv import ListSkills, LoadSkill

    from policies import SKILLS_DIR
    from ros_nodes.commander import SkillCommander
    from ros_nodes.launch.serve import ServerProcess
    from skill_helpers import shifted
    from skillgraph.skills.skill_file import load_skills, skill_from_dict, skill_to_dict, skill_version

    skills = load_skills(SKILLS_DIR)
    new_a, new_b = shifted(skills["A"], 0.01), shifted(skills["B"], 0.005)
    old_a = skill_version(skills["A"])
    server = ServerProcess("--policy", "n-gmm", "--record", "--out", str(tmp_path))
    try:
        with SkillCommander(domain_id=server.domain(START_TIMEOUT_S)) as sc:
            load = sc.node.create_client(LoadSkill, "load_skill")
            listing = sc.node.create_client(ListSkills, "list_skills")

            def request(skill, doc, version=""):
                return LoadSkill.Request(skill=skill, skill_json=json.dumps(doc), version=version)

            for req, reason in ((LoadSkill.Request(skill="A", skill_json="{not json"), "not JSON"),
                                (request("A", skill_to_dict(new_a), "0" * 16), "not the content hash"),
                                (request("B", skill_to_dict(new_a)), "is skill 'A', not 'B'"),
                                (request("A", skill_to_dict(shifted(skills["A"], 0.0, k=3))), "3 components")):
                resp = _call(sc, load, req)
                assert not resp.accepted and reason in resp.reason, resp
                assert resp.version == skill_version(skills[req.skill]), resp  # what it still runs
            run = sc.send_task("AB", seed=1)
            sc._ros.spin_until(lambda: any(f.skill == "A" and f.step >= 5 for f in run.feedback), 30, "A running")
            for skill, doc in (("A", new_a), ("B", new_b)):
                resp = _call(sc, load, request(skill, skill_to_dict(doc), skill_version(doc)))
                assert resp.accepted and resp.version == skill_version(doc), resp
            sc.wait(run, 60)
            listed = _call(sc, listing, ListSkills.Request())
            versions = dict(zip(listed.skills, listed.versions, strict=True))
            assert versions["A"] == skill_version(new_a) and versions["B"] == skill_version(new_b)
            second = sc.send_task("A", seed=1)
            sc.wait(second, 60)
            _push_from_the_command_line(sc, tmp_path, skills, listing)
    finally:
        assert server.stop() == 0, "\n".join(server.lines[-20:])
    (bag,) = tmp_path.glob("*_serve_*/bag")
    with AnyReader([bag]) as reader:
        conns = {c.topic: c for c in reader.connections}

        def messages(topic: str) -> list:
            return [reader.deserialize(r, c.msgtype) for c, _, r in reader.messages(connections=[conns[topic]])]
        loaded, statuses = messages("/skill/loaded"), messages("/skill/status")
    assert [(m.skill, m.version, m.previous_version) for m in loaded[:2]] == [
        ("A", skill_version(new_a), old_a), ("B", skill_version(new_b), skill_version(skills["B"]))]
    assert [m.skill for m in loaded[2:]] == ["C"]  # the one skillgraph-fit --push delivered
    for m in loaded:  # the bag holds the skill itself: a replay can run the very version
        assert skill_version(skill_from_dict(json.loads(m.skill_json))) == m.version
    ran = [(kv["skill"], kv["version"]) for kv in ({v.key: v.value for v in s.values} for s in statuses)
           if kv["skill"] in ("A", "B")]
    runs = [pair for i, pair in enumerate(ran) if i == 0 or ran[i - 1] != pair]  # A old, B new, A new
    assert runs == [("A", old_a), ("B", skill_version(new_b)), ("A", skill_version(new_a))], runs


def _push_from_the_command_line(sc, tmp_path, skills, listing) -> None:
    """skillgraph-fit --push and skillgraph-push-skill against the running server: fitted, delivered,
    listed; a corrupt file is named (exit 2), a refused skill says why (exit 1)."""
    import subprocess
    import sys

    from skillgraph_interfaces.srv import ListSkills

    from skill_helpers import shifted
    from skillgraph.skills.skill_file import load_skill, save_skill, skill_version

    domain = str(sc._ros.domain_id)
    bin_dir = Path(sys.executable).parent
    fitted = tmp_path / "C.json"
    out = subprocess.run([str(bin_dir / "skillgraph-fit"), "--demos", str(Path("recordings/demos/C").resolve()),
                          "--out", str(fitted), "--push", domain], capture_output=True, text=True, timeout=120,
                         cwd=Path(__file__).resolve().parents[2])
    assert out.returncode == 0 and "installed, version" in out.stdout, out.stdout + out.stderr
    listed = _call(sc, listing, ListSkills.Request())
    assert dict(zip(listed.skills, listed.versions, strict=True))["C"] == skill_version(load_skill(fitted))
    corrupt, fewer = tmp_path / "corrupt.json", tmp_path / "fewer.json"
    corrupt.write_text("{\"format\": ")
    save_skill(shifted(skills["D"], 0.0, k=2), fewer)
    push = [str(bin_dir / "skillgraph-push-skill"), "--domain-id", domain]
    bad = subprocess.run([*push, str(corrupt)], capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "corrupt.json" in bad.stderr, bad.stderr
    refused = subprocess.run([*push, str(fewer)], capture_output=True, text=True, timeout=60)
    assert refused.returncode == 1 and "REFUSED" in refused.stdout and "2 components" in refused.stdout, refused
