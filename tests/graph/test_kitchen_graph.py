"""The shared nodes drive Franka Kitchen on the graph: the kitchen bridge under the tabletop's contract.

One expert demonstration and one run of the shipped kitchen skills, each recorded: the expert's
bag is a demonstration ``skillgraph-fit`` reads; the skills' run completes what the in-process
rollout of the same seed completes, in the same steps; ``/robot_description`` (read off the MJCF)
puts the hand, through ``/tf``, where ``/ee_pose`` says it is; every flag on ``/scene/lights`` is
the env's own completion test.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from msgs_py import convert
from msgs_py import topics as T
from policies import skills_dir
from ros_helpers import reserve_domain_id, ros_domain  # noqa: F401 - ros_domain is a fixture
from ros_nodes.launch.kitchen import KitchenRunSpec, run_kitchen
from sim_bridge.kitchen.description import EE_LINK
from sim_bridge.kitchen.rollout import run_task
from sim_bridge.kitchen.world import KitchenWorld
from skillgraph.bags.demo import read_demo
from skillgraph.bags.rosbag import read_bag
from skillgraph.bags.tf import _quat_mul, _rotate
from skillgraph.skill_ids import KITCHEN_SKILLS
from skillgraph.skills.skill_file import load_skills
from skillgraph.wire.topics import GRIPPER_CAMERA_FRAME

pytestmark = pytest.mark.slow  # separate node processes on DDS

TASK, SEED = "light_switch slide_cabinet", 2101


def _run(tmp_path: Path, **kw):
    with reserve_domain_id() as domain:
        res = run_kitchen(KitchenRunSpec(record=True, out=tmp_path, domain_id=domain, timeout_s=240, **kw),
                          log=lambda *_: None)
    assert res.ok, (res.died, res.interrupted, res.run_dir)
    return res


@pytest.fixture(scope="module")
def skills_run(tmp_path_factory):
    return _run(tmp_path_factory.mktemp("kitchen"), task=TASK, seed=SEED)


def test_the_skills_on_the_graph_do_what_they_do_in_process(skills_run) -> None:
    skills = load_skills(skills_dir("kitchen"), KITCHEN_SKILLS)
    with KitchenWorld() as world:
        local = run_task(world, skills, KITCHEN_SKILLS.parse_task(TASK), SEED)
    graph = skills_run.result
    assert graph["completed"] == local.completed == 2
    assert [s["steps"] for s in graph["skills"]] == [r.steps for r in local.results]
    assert skills_run.faults.trusted


def test_a_kitchen_run_gets_the_report_a_tabletop_run_gets(skills_run, tmp_path) -> None:
    from skillgraph.views.report import write_report

    report = write_report(skills_run.bag, tmp_path / "report")
    steps = sum(s["steps"] for s in skills_run.result["skills"])
    assert report.video_frames >= steps // 10  # the static camera, every 10th step
    assert report.sections["timeline"] and report.sections["trajectory"] and not report.sections["deltas"]
    page = report.path.read_text()
    assert all(f"<td>{s}</td>" in page for s in KITCHEN_SKILLS.parse_task(TASK)) and "<td>success</td>" in page


def test_the_tf_tree_of_the_mjcf_puts_the_hand_where_ee_pose_says(skills_run) -> None:
    msgs = read_bag(skills_run.bag, [T.TF, T.TF_STATIC, T.EE_POSE, T.ROBOT_DESCRIPTION])
    ((_, static),) = msgs[T.TF_STATIC]
    fixed = {t.child_frame_id: t for t in static.transforms}
    poses = {convert.ns_from_stamp(m.header.stamp): m.pose for _, m in msgs[T.EE_POSE]}
    checked = 0
    for _, tf in msgs[T.TF][::10]:
        edges = {t.child_frame_id: t for t in [*tf.transforms, *fixed.values()]}
        pos, quat, link = np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0]), EE_LINK
        chain = []
        while link != "panda_link0":
            chain.append(edges[link])
            link = edges[link].header.frame_id
        for t in reversed(chain):
            tr, ro = t.transform.translation, t.transform.rotation
            pos = pos + _rotate(quat, np.array([tr.x, tr.y, tr.z]))
            quat = _quat_mul(quat, np.array([ro.x, ro.y, ro.z, ro.w]))
        ee = poses[convert.ns_from_stamp(tf.transforms[0].header.stamp)]
        np.testing.assert_allclose(pos, [ee.position.x, ee.position.y, ee.position.z], atol=1e-6)
        ee_quat = [ee.orientation.x, ee.orientation.y, ee.orientation.z, ee.orientation.w]
        assert abs(abs(np.dot(quat, ee_quat)) - 1) < 1e-9
        checked += 1
    assert checked > 5
    ((_, desc),) = msgs[T.ROBOT_DESCRIPTION]
    assert "panda_joint7" in desc.data and EE_LINK in desc.data


def test_the_shipped_refiner_on_the_graph_refines_as_in_process_and_sees_its_camera(tmp_path) -> None:
    from policies import KITCHEN_SAC_N_GMM_AGENT
    from sim_bridge.kitchen.rollout import refiner_hook
    from skillgraph.sacngmm.policies import SACPolicy

    res = _run(tmp_path, task=TASK, seed=SEED, policy="sac-n-gmm")
    skills = load_skills(skills_dir("kitchen"), KITCHEN_SKILLS)
    hook = refiner_hook(SACPolicy(KITCHEN_SAC_N_GMM_AGENT, skills), skills)
    with KitchenWorld() as world:
        local = run_task(world, skills, KITCHEN_SKILLS.parse_task(TASK), SEED, refine=hook)
    assert [s["steps"] for s in res.result["skills"]] == [r.steps for r in local.results]
    assert res.result["completed"] == local.completed and res.faults.trusted
    msgs = read_bag(res.bag, [T.GRIPPER_IMAGE, T.GRIPPER_CAMERA_INFO, T.TF, T.PARAM_DELTA])
    stamps = [convert.ns_from_stamp(m.header.stamp) for _, m in msgs[T.GRIPPER_IMAGE]]
    assert len(stamps) == len(set(stamps)) >= sum(r.steps for r in local.results)  # every step's image
    assert {convert.ns_from_stamp(m.header.stamp) for _, m in msgs[T.GRIPPER_CAMERA_INFO]} == set(stamps)
    camera_tf = {convert.ns_from_stamp(t.header.stamp) for _, tf in msgs[T.TF] for t in tf.transforms
                 if t.child_frame_id == GRIPPER_CAMERA_FRAME}
    assert camera_tf == set(stamps) and msgs[T.PARAM_DELTA]  # its frame on /tf with each image; deltas sent


def test_an_expert_run_on_the_graph_is_a_demonstration(tmp_path) -> None:
    res = _run(tmp_path, task="kettle", seed=7, policy="expert")
    assert res.result["completed"] == 1
    demo = read_demo(res.bag)
    assert set(demo.skills_run()) == {"kettle"} and demo.target_position is not None
    assert demo.gripper_command.min() == 0.0 and demo.gripper_command.max() == pytest.approx(0.08)  # it grasped
    # The env's flag, raised by the run at the very step the sequencer judged the skill done (the
    # graph idles on after that, the hand held, and the kettle may settle out of the goal again).
    # By stamp: the bridge repeats its first state until the graph answers it, more often under load.
    lights = [(convert.ns_from_stamp(m.header.stamp), m.position[list(m.name).index("kettle")])
              for _, m in read_bag(res.bag, [T.SCENE_LIGHTS])[T.SCENE_LIGHTS]]
    first_up = min(t for t, on in lights if on)
    assert first_up == res.result["skills"][0]["steps"] * 80_000_000 and any(not on for _, on in lights)


def test_a_task_of_another_scene_is_refused_before_anything_starts(tmp_path) -> None:
    from ros_nodes.launch.launcher import LaunchError
    from skillgraph.errors import UnknownSkillError

    with pytest.raises(UnknownSkillError, match="another scene"):
        KitchenRunSpec(task="microwave A")
    with pytest.raises(LaunchError, match="demonstrates one skill"):
        KitchenRunSpec(task="microwave kettle", policy="expert")
    assert not list(tmp_path.iterdir())


def test_the_kitchen_bridge_never_steps_on_a_bad_command_and_waits_for_its_gripper(ros_domain, tmp_path) -> None:
    from geometry_msgs.msg import PoseStamped
    from std_msgs.msg import Float64
    from test_hostile_input import _raw_pose, _report

    from msgs_py import qos
    from skillgraph.wire import faults

    step_ns = 80_000_000
    sim = ros_domain.start_node(["skillgraph-kitchen-bridge", "--ros-args", "-p", "seed:=0", "-p", "static_every:=0"],
                                env={faults.REPORT_DIR_ENV: str(tmp_path)})
    with ros_domain.context() as ros:
        node = ros.node("probe")
        poses: list = []
        node.create_subscription(PoseStamped, T.EE_POSE, poses.append, qos.qos_for(T.EE_POSE))
        target = node.create_publisher(PoseStamped, T.POSE_TARGET, qos.qos_for(T.POSE_TARGET))
        grip = node.create_publisher(Float64, T.GRIPPER_COMMAND, qos.qos_for(T.GRIPPER_COMMAND))
        ros.spin_until(lambda: poses and target.get_subscription_count() and grip.get_subscription_count(), 60,
                       "the kitchen's first state")
        pos, quat = convert.msg_to_pose(poses[-1])
        target.publish(_raw_pose(0, [np.nan, 0, 0], quat))  # malformed: never takes the step
        target.publish(_raw_pose(0, pos, quat, frame="world_upside_down"))
        grip.publish(Float64(data=float("nan")))  # a malformed gripper command is no gripper command
        target.publish(convert.pose_to_msg(pos, quat, 0))  # good, but its gripper has not come
        ros.spin_for(1.0)
        assert all(convert.ns_from_stamp(m.header.stamp) == 0 for m in poses), "a step without its gripper command"
        grip.publish(Float64(data=0.04))  # its gripper: now the step is taken
        ros.spin_until(lambda: any(convert.ns_from_stamp(m.header.stamp) == step_ns for m in poses), 10,
                       "the step taken once its gripper came")
    assert sim.stop() == 0
    counters = _report(tmp_path, "kitchen_bridge")
    assert counters["steps"] == 1 and counters["malformed_targets"] == 3, counters
