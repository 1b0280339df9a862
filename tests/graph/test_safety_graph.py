"""The executor's e-stop service on the graph: the executor alone (free mode), driven by a probe.

While ``estop`` is engaged every pose target equals the pose it answers (the arm holds), the
holds are counted in ``/skill/status`` and in the fault report, which makes the run untrusted;
released, the skill's GMR targets come back. (Each limit's own test: tests/unit/test_safety.py.)
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from msgs_py import convert, qos, skill_msgs
from msgs_py import topics as T
from policies import SKILLS_DIR
from ros_helpers import ros_domain  # noqa: F401 - a fixture
from skillgraph.skills.skill_file import load_skills
from skillgraph.wire import faults

pytestmark = [pytest.mark.slow, pytest.mark.timeout(120)]
STEP_NS = 33_333_333


class ExecutorProbe:
    """A probe of the executor alone (free mode): poses in, C active, each pose's target out."""

    def __init__(self, ros, node) -> None:
        from geometry_msgs.msg import PoseStamped
        from std_msgs.msg import String

        self.ros, self.node, self.targets, self.stamp = ros, node, [], 0
        self.pub_pose = node.create_publisher(PoseStamped, T.EE_POSE, qos.qos_for(T.EE_POSE))
        pub_active = node.create_publisher(String, T.SKILL_ACTIVE, qos.qos_for(T.SKILL_ACTIVE))
        node.create_subscription(PoseStamped, T.POSE_TARGET, self.targets.append, qos.qos_for(T.POSE_TARGET))
        ros.spin_until(lambda: self.pub_pose.get_subscription_count() and node.count_publishers(T.POSE_TARGET), 30,
                       "the executor")
        pub_active.publish(convert.string_to_msg("C"))
        self.skill = load_skills(SKILLS_DIR)["C"]
        self.pos = self.skill.goal + np.array([-0.03, -0.05, 0.05])
        # /skill/active is latched: C is active once a target is GMR's.
        ros.spin_until(lambda: np.allclose(self.answer(), self.gmr(), atol=1e-12), 20, "C active")

    def gmr(self) -> np.ndarray:
        return self.skill.step(self.pos)[0]

    def answer(self) -> np.ndarray:
        """One pose in (the next step), its target out (by stamp)."""
        self.stamp += STEP_NS
        self.pub_pose.publish(convert.pose_to_msg(self.pos, [1.0, 0, 0, 0], self.stamp))
        mine = self.ros.spin_until(lambda: [t for t in self.targets if convert.ns_from_stamp(t.header.stamp)
                                            == self.stamp], 10, f"the target of step {self.stamp}")
        return convert.msg_to_pose(mine[0])[0]


def test_estop_holds_every_target_until_released_and_is_a_counted_fault(ros_domain, tmp_path):
    from diagnostic_msgs.msg import DiagnosticStatus
    from std_srvs.srv import SetBool

    ex = ros_domain.start_node(["skillgraph-skill-executor", "--ros-args", "-p", f"skills_dir:={SKILLS_DIR}",
                                "-p", "entry:=never", "-p", "lockstep:=false", "-p", "status_every:=1"],
                               env={faults.REPORT_DIR_ENV: str(tmp_path)})
    with ros_domain.context() as ros:
        node = ros.node("probe")
        estop = node.create_client(SetBool, "estop")
        statuses: list = []
        node.create_subscription(DiagnosticStatus, T.SKILL_STATUS, statuses.append, qos.qos_for(T.SKILL_STATUS))
        probe = ExecutorProbe(ros, node)
        ros.spin_until(estop.service_is_ready, 10, "the e-stop service")

        def call(on: bool):
            future = estop.call_async(SetBool.Request(data=on))
            ros.spin_until(future.done, 10, "the e-stop's answer")
            return future.result()

        assert "holding" in call(True).message
        held = [probe.answer() for _ in range(5)]
        for t in held:
            np.testing.assert_array_equal(t, probe.pos)  # the measured pose, not GMR's
        assert call(False).message == "e-stop released"
        np.testing.assert_allclose(probe.answer(), probe.gmr(), atol=1e-12)
        ros.spin_until(lambda: skill_msgs.msg_to_status(statuses[-1])[3].get("safety_estop_holds") == "5", 10,
                       "5 e-stop holds in /skill/status")
    assert ex.stop() == 0
    report = json.loads((tmp_path / "skill_executor.json").read_text())
    assert report["counters"]["safety_estop_holds"] == 5
    summary = faults.summarize(faults.read_reports(tmp_path), {"skill_executor": 0})
    assert not summary.trusted and any("safety_estop_holds" in u or "e-stop" in u for u in summary.untrusted)


def _set_params(ros, node, target: str, **values):
    """``ros2 param set`` from a plain client: one SetParameters call to ``target``."""
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter

    client = node.create_client(SetParameters, f"/{target}/set_parameters")
    ros.spin_until(client.service_is_ready, 20, f"{target}'s parameter service")
    future = client.call_async(SetParameters.Request(
        parameters=[Parameter(k, value=v).to_parameter_msg() for k, v in values.items()]))
    ros.spin_until(future.done, 10, "the parameter answer")
    return future.result().results


def test_a_safety_limit_set_live_acts_from_the_next_target_and_a_bad_one_is_refused(ros_domain, tmp_path):
    ex = ros_domain.start_node(["skillgraph-skill-executor", "--ros-args", "-p", f"skills_dir:={SKILLS_DIR}",
                                "-p", "entry:=never", "-p", "lockstep:=false"],
                               env={faults.REPORT_DIR_ENV: str(tmp_path)})
    with ros_domain.context() as ros:
        node = ros.node("probe")
        probe = ExecutorProbe(ros, node)
        lead = float(np.linalg.norm(probe.gmr() - probe.pos))
        (refused,) = _set_params(ros, node, "skill_executor", max_lead_m=-1.0)
        assert not refused.successful and "max_lead_m" in refused.reason and "-1.0" in refused.reason
        np.testing.assert_allclose(probe.answer(), probe.gmr(), atol=1e-12)  # unchanged by the refusal
        (ok,) = _set_params(ros, node, "skill_executor", max_lead_m=lead / 2)
        assert ok.successful, ok.reason
        assert np.linalg.norm(probe.answer() - probe.pos) == pytest.approx(lead / 2, abs=1e-9)  # the next one obeys
    assert ex.stop() == 0
    report = json.loads((tmp_path / "skill_executor.json").read_text())
    assert report["counters"]["safety_lead"] == 1


def test_the_refiner_switched_off_live_publishes_zero_deltas(ros_domain, tmp_path):
    from geometry_msgs.msg import PoseStamped
    from skillgraph_interfaces.msg import ParamDelta, SequencerProgress

    from skillgraph.skills.refinement import RefinementSpace

    size = RefinementSpace(load_skills(SKILLS_DIR)["C"]).size
    policy = tmp_path / "constant.json"
    policy.write_text(json.dumps({"format": "skillgraph-refiner-constant", "version": 1,
                                  "deltas": {"C": [0.001] * size}}))
    ref = ros_domain.start_node(["skillgraph-skill-refiner", "--ros-args", "-p", f"policy:={policy}",
                                 "-p", f"skills_dir:={SKILLS_DIR}", "-p", "use_image:=false"])
    with ros_domain.context() as ros:
        node = ros.node("probe")
        pub_pose = node.create_publisher(PoseStamped, T.EE_POSE, qos.qos_for(T.EE_POSE))
        pub_prog = node.create_publisher(SequencerProgress, T.SEQUENCER_PROGRESS, qos.qos_for(T.SEQUENCER_PROGRESS))
        deltas: list = []
        node.create_subscription(ParamDelta, T.PARAM_DELTA, deltas.append, qos.qos_for(T.PARAM_DELTA))
        ros.spin_until(lambda: pub_pose.get_subscription_count() and pub_prog.get_subscription_count()
                       and node.count_publishers(T.PARAM_DELTA), 30, "the refiner")

        def decide(k: int) -> np.ndarray:
            n = len(deltas)
            pub_pose.publish(convert.pose_to_msg([0.4, 0.0, 0.3], [1.0, 0, 0, 0], k * STEP_NS))
            pub_prog.publish(skill_msgs.progress_to_msg(skill_msgs.Progress(k * STEP_NS, "C", 0, k, "running"), "C"))
            ros.spin_until(lambda: len(deltas) > n, 10, f"the decision at step {k}")
            return np.asarray(deltas[-1].delta)

        assert np.all(decide(0) == 0.001)
        (ok,) = _set_params(ros, node, "skill_refiner", enabled=False)
        assert ok.successful, ok.reason
        assert np.all(decide(16) == 0.0)
        (ok,) = _set_params(ros, node, "skill_refiner", enabled=True)
        assert np.all(decide(32) == 0.001)
    assert ref.stop() == 0


def test_an_injected_latency_delays_every_target_and_keeps_their_order(ros_domain):
    import time

    from geometry_msgs.msg import PoseStamped
    from std_msgs.msg import String

    ex = ros_domain.start_node(["skillgraph-skill-executor", "--ros-args", "-p", f"skills_dir:={SKILLS_DIR}",
                                "-p", "entry:=never", "-p", "lockstep:=false", "-p", "target_latency_ms:=200.0"])
    with ros_domain.context() as ros:
        node = ros.node("probe")
        pub_pose = node.create_publisher(PoseStamped, T.EE_POSE, qos.qos_for(T.EE_POSE))
        pub_active = node.create_publisher(String, T.SKILL_ACTIVE, qos.qos_for(T.SKILL_ACTIVE))
        arrived: list[tuple[float, int]] = []
        node.create_subscription(PoseStamped, T.POSE_TARGET, lambda m: arrived.append(
            (time.monotonic(), convert.ns_from_stamp(m.header.stamp))), qos.qos_for(T.POSE_TARGET))
        ros.spin_until(lambda: pub_pose.get_subscription_count() and node.count_publishers(T.POSE_TARGET), 30,
                       "the executor")
        pub_active.publish(convert.string_to_msg("C"))
        sent = {}
        for k in range(1, 6):
            sent[k * STEP_NS] = time.monotonic()
            pub_pose.publish(convert.pose_to_msg([0.4, 0.0, 0.3], [1.0, 0, 0, 0], k * STEP_NS))
            ros.spin_for(0.02)
        ros.spin_until(lambda: len(arrived) >= 5, 20, "five delayed targets")
    assert ex.stop() == 0
    assert [s for _, s in arrived] == sorted(sent)  # in order
    delays = [t - sent[s] for t, s in arrived]
    assert min(delays) >= 0.2, delays  # never sooner than the latency (load only adds to it)
