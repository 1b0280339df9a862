"""Managed nodes (``ros_nodes.runtime.lifecycle``) and the launcher's lifecycle manager
(``ros_nodes.launch.lifecycle_manager``), on the graph.

A node is driven through configure / activate / deactivate / cleanup by a plain rclpy client
with the standard ``lifecycle_msgs`` services, as ``ros2 lifecycle set`` would; a configure that
fails answers no and leaves its reason; the launcher names the node and that reason and exits 2,
leaving no process behind.
"""

from __future__ import annotations

import re
import shutil

import numpy as np
import pytest

from msgs_py import convert, qos
from msgs_py import topics as T
from policies import SKILLS_DIR
from ros_helpers import pids_in_domain, ros_domain, wait_for  # noqa: F401 - ros_domain is a fixture
from skillgraph.skills.skill_file import load_skills
from skillgraph.wire import faults

pytestmark = [pytest.mark.slow, pytest.mark.timeout(180)]
STEP_NS = 33_333_333


class Lifecycle:
    """A plain client of one node's lifecycle services (ChangeState, GetState)."""

    def __init__(self, ros, node, name: str) -> None:
        from lifecycle_msgs.srv import ChangeState, GetState

        self.ros = ros
        self.change_client = node.create_client(ChangeState, f"/{name}/change_state")
        self.state_client = node.create_client(GetState, f"/{name}/get_state")
        ros.spin_until(lambda: self.change_client.service_is_ready() and self.state_client.service_is_ready(), 30,
                       f"{name}'s lifecycle services")

    def _call(self, client, request):
        future = client.call_async(request)
        self.ros.spin_until(future.done, 30, "a lifecycle answer")
        return future.result()

    def change(self, transition: str) -> bool:
        from lifecycle_msgs.msg import Transition
        from lifecycle_msgs.srv import ChangeState

        ids = {"configure": Transition.TRANSITION_CONFIGURE, "activate": Transition.TRANSITION_ACTIVATE,
               "deactivate": Transition.TRANSITION_DEACTIVATE, "cleanup": Transition.TRANSITION_CLEANUP}
        return self._call(self.change_client, ChangeState.Request(transition=Transition(id=ids[transition]))).success

    def state(self) -> str:
        from lifecycle_msgs.srv import GetState

        return self._call(self.state_client, GetState.Request()).current_state.label


class Poses:
    """Poses into the executor (free mode, skill C active), its targets out, by stamp."""

    def __init__(self, ros, node) -> None:
        from geometry_msgs.msg import PoseStamped
        from std_msgs.msg import String

        self.ros, self.node, self.targets, self.stamp = ros, node, [], 0
        self.pub = node.create_publisher(PoseStamped, T.EE_POSE, qos.qos_for(T.EE_POSE))
        self.active = node.create_publisher(String, T.SKILL_ACTIVE, qos.qos_for(T.SKILL_ACTIVE))  # latched
        self.active.publish(convert.string_to_msg("C"))
        node.create_subscription(PoseStamped, T.POSE_TARGET, self.targets.append, qos.qos_for(T.POSE_TARGET))
        self.skill = load_skills(SKILLS_DIR)["C"]
        self.pos = self.skill.goal + np.array([-0.03, -0.05, 0.05])

    def on_graph(self) -> bool:
        return bool(self.pub.get_subscription_count()) and bool(self.node.count_publishers(T.POSE_TARGET))

    def off_graph(self) -> bool:
        return not self.pub.get_subscription_count() and not self.node.count_publishers(T.POSE_TARGET)

    def answered_by_the_skill(self) -> bool:
        """One pose in; True once its target is C's GMR step (C is active)."""
        self.stamp += STEP_NS
        self.pub.publish(convert.pose_to_msg(self.pos, [1.0, 0, 0, 0], self.stamp))
        mine = self.ros.spin_until(lambda: [t for t in self.targets if convert.ns_from_stamp(t.header.stamp)
                                            == self.stamp], 10, f"the target of step {self.stamp}")
        return bool(np.allclose(convert.msg_to_pose(mine[0])[0], self.skill.step(self.pos)[0], atol=1e-12))


def _executor(ros_domain, skills_dir, report_dir, *extra: str):
    return ros_domain.start_node(["skillgraph-skill-executor", "--ros-args", "-p", f"skills_dir:={skills_dir}",
                                  "-p", "entry:=never", "-p", "lockstep:=false", "-p", "autostart:=false", *extra],
                                 name="skill_executor", env={faults.REPORT_DIR_ENV: str(report_dir)})


def test_a_plain_client_drives_a_node_through_configure_activate_deactivate_cleanup(ros_domain, tmp_path):
    ex = _executor(ros_domain, SKILLS_DIR, tmp_path)
    with ros_domain.context() as ros:
        node = ros.node("probe")
        life = Lifecycle(ros, node, "skill_executor")
        poses = Poses(ros, node)
        assert life.state() == "unconfigured"
        assert life.change("activate") is False  # not from unconfigured: the state machine refuses
        assert life.change("configure") and life.state() == "inactive"
        ros.spin_for(1.0)
        assert poses.off_graph(), "an inactive node is on the graph's data flow"
        assert life.change("activate") and life.state() == "active"
        ros.spin_until(poses.on_graph, 20, "the active executor's subscription and publisher")
        ros.spin_until(poses.answered_by_the_skill, 20, "C active")
        assert life.change("deactivate") and life.state() == "inactive"
        ros.spin_until(poses.off_graph, 20, "the deactivated executor to leave the data flow")
        assert life.change("activate")  # the machine kept its state: C is still the active skill
        ros.spin_until(poses.on_graph, 20, "the executor again")
        ros.spin_until(poses.answered_by_the_skill, 20, "C active again")
        assert life.change("deactivate") and life.change("cleanup") and life.state() == "unconfigured"
        # Configured again from its parameters: nothing declared twice, the live checks work once more.
        assert life.change("configure") and life.change("activate") and life.state() == "active"
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter

        client = node.create_client(SetParameters, "/skill_executor/set_parameters")
        ros.spin_until(client.service_is_ready, 20, "the parameter service")
        future = client.call_async(SetParameters.Request(parameters=[Parameter("max_lead_m", value=-1.0)
                                                                     .to_parameter_msg()]))
        ros.spin_until(future.done, 10, "the parameter answer")
        (refused,) = future.result().results
        assert not refused.successful and "max_lead_m" in refused.reason
    assert ex.stop() == 0
    assert (tmp_path / "skill_executor.json").is_file()
    assert not list(tmp_path.glob("*-failed.txt"))
    log = ex.output()
    assert log.count("]: configured\n") == 2 and log.count("]: deactivated") == 2
    assert "change_state refused" in log  # the activate from unconfigured: answered no, the node lived on


def test_a_failed_configure_answers_no_leaves_its_reason_and_can_be_retried(ros_domain, tmp_path):
    skills = tmp_path / "skills"
    shutil.copytree(SKILLS_DIR, skills)
    (skills / "A.json").unlink()
    reports = tmp_path / "reports"
    reports.mkdir()
    ex = _executor(ros_domain, skills, reports)
    with ros_domain.context() as ros:
        node = ros.node("probe")
        life = Lifecycle(ros, node, "skill_executor")
        assert life.change("configure") is False
        assert life.state() == "unconfigured"  # FAILURE, not an error: back where it was, still up
        reason = faults.read_failure(reports, "skill_executor", "configure")
        assert reason is not None and "A.json" in reason and "does not exist" in reason, reason
        shutil.copy(SKILLS_DIR / "A.json", skills / "A.json")  # the file fixed: configure again, no restart
        assert life.change("configure") and life.change("activate") and life.state() == "active"
    assert ex.stop() == 0
    assert "configure failed: skill file" in ex.output()


def test_a_node_started_by_hand_configures_and_activates_itself(ros_domain):
    seq = ros_domain.start_node(["skillgraph-sequencer", "--ros-args", "-p", "task:=A"], name="sequencer")
    with ros_domain.context() as ros:
        life = Lifecycle(ros, ros.node("probe"), "sequencer")
        ros.spin_until(lambda: life.state() == "active", 30, "the autostarted sequencer to be active")
    assert seq.stop() == 0


def _corrupt_skill(skills):
    (skills / "B.json").write_text('{"not": "a skill"}\n')
    return "B.json"


def _missing_skill(skills):
    (skills / "C.json").unlink()
    return "C.json does not exist"


@pytest.mark.parametrize("spoil, args, node", [
    (_missing_skill, [], "skill_executor"),
    (_corrupt_skill, [], "skill_executor"),
    (None, ["--record", "--record-max-mb", "-1"], "recorder"),  # no RunSpec check: the recorder's configure refuses
])
def test_the_launcher_names_the_node_that_failed_to_configure_and_why(spoil, args, node, tmp_path, capsys):
    from ros_nodes.launch import launcher

    skills = tmp_path / "skills"
    shutil.copytree(SKILLS_DIR, skills)
    reason = spoil(skills) if spoil else "parameter 'max_bag_size_mb' must be positive, got -1.0"
    rc = launcher.main(["run", "--task", "AB", "--policy", "n-gmm", "--no-images", "--skills-dir", str(skills),
                        "--out", str(tmp_path / "runs"), *args])
    out, err = capsys.readouterr()
    assert rc == 2, out + err
    (line,) = [x for x in err.splitlines() if "failed to configure" in x]
    assert line.startswith(f"skillgraph run: error: {node} failed to configure: ") and reason in line, line
    domain = int(re.search(r"in ROS domain (\d+)", out).group(1))
    wait_for(lambda: not pids_in_domain("ros_nodes.", domain), 10, "no node process left")
