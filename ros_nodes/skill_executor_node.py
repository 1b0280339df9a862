"""skill_executor: runs the active GMM skill through GMR and publishes pose targets.

For every ``/ee_pose`` (stamp t) it publishes a ``/skill/pose_target`` stamped t (and
``/gripper/command``, a constant, with the first target and then once a second): the active
skill's GMR output, or the current pose (hold) when no skill is active. Which skill is
active comes from ``/skill/active``, and in lockstep from ``/sequencer/progress`` stamped t
(so the skill switch happens at exactly the step the sequencer judged, whatever the DDS
timing).

``/skill/param_delta`` deltas go through the core's macro-step routine
(``skillgraph.sacngmm.macro_step``, the refiner's decision schedule too): the refinement
rule, bounded and non-cumulative, each delta applied to the skill's original parameters.
A malformed delta (wrong layout or labels, wrong length, NaN/inf, out of bounds, for
another skill) or an unknown skill id is logged with the reason (at a limited rate: a
flood costs a counter each, not a log line each), counted in ``/skill/status`` and ignored:
the node keeps executing on its last good parameters. A delta is checked when it arrives,
so a bad one never takes the place of the step's good one; in lockstep the first good
delta for a decision step is the one applied, a second is a counted duplicate, one for a
step already executed a counted stale one, one stamped far ahead of the run a counted
future one. A second publisher on a topic the node reads is a foreign one
(``ros_nodes.runtime.sources``); the counters go into the node's fault report.

    skillgraph-skill-executor --ros-args -p skills_dir:=policies/skills
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from rclpy.node import Node
from std_msgs.msg import Float64, Float64MultiArray, String

from msgs_py import cdr, qos, skill_msgs
from msgs_py import topics as T
from policies import SKILLS_DIR
from ros_nodes.runtime.node_main import Param, ParameterError, declare_params, parse_cli, run_node, steady_timer
from ros_nodes.runtime.sources import SourceWatch
from skillgraph.errors import SkillgraphError
from skillgraph.sacngmm.macro_step import MACRO_STEP, MacroStepRefiner
from skillgraph.skills.skill import Skill
from skillgraph.skills.skill_file import load_skills
from skillgraph.wire.faults import FUTURE_MARGIN_NS, RejectLog
from skillgraph.wire.topics import BASE_FRAME

# Rejects refresh /skill/status at most this often (a flood must not become a status flood).
STATUS_ON_REJECT_EVERY_S = 1.0
GRIPPER_RESEND_STEPS = 30  # the constant gripper command, once a second of simulated time

PARAMS = (
    Param("skills_dir", "",
          "folder of skill files <slug>.json, all seven loaded (default: the shipped policies/skills)"),
    Param("lockstep", True, "compute step t only once /sequencer/progress for step t has arrived"),
    Param("sync_refiner", False, "at macro-steps, wait for the refiner's delta for that step (lockstep)"),
    Param("macro_step", MACRO_STEP, "control steps per refinement macro-step"),
    Param("wait_timeout_s", 10.0, "lockstep: wall seconds to wait for progress/delta before going on "
          "(a safety net: any timeout makes the run depend on timing)"),
    Param("gripper_m", 0.0, "gripper opening commanded while a skill runs (skills keep it closed)"),
    Param("status_every", 30, "publish /skill/status every N steps (and on every change)"),
)


class SkillExecutor(Node):
    def __init__(self) -> None:
        super().__init__("skill_executor")
        p = declare_params(self, PARAMS)
        if p["macro_step"] < 1 or p["status_every"] < 1 or p["wait_timeout_s"] <= 0:
            raise ParameterError("parameters 'macro_step' and 'status_every' must be >= 1, 'wait_timeout_s' > 0")
        self.p = p
        folder = Path(p["skills_dir"] or SKILLS_DIR)
        self.skills: dict[str, Skill] = load_skills(folder)
        self.refinement = MacroStepRefiner(macro_step=p["macro_step"], skills=self.skills)  # applies, never decides
        self.active: str = ""
        self.current: Skill | None = None  # the active skill with its last good delta applied
        self.step_in_skill = 0
        self.counters = {"steps": 0, "deltas_applied": 0, "deltas_rejected": 0, "duplicate_deltas": 0,
                         "stale_deltas": 0, "future_stamps": 0, "unknown_skills": 0, "malformed_inputs": 0,
                         "wait_timeouts": 0, "repeated_states": 0, "speculated_targets": 0, "duplicate_progress": 0}
        self.last_reject = ""
        self.rejects = RejectLog(self.get_logger().warning)
        self._status_on_reject_at = -float("inf")
        self._newest_pose = -1
        self._poses: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        # (stamp, skill, target) computed while the step waited for its progress (see _on_pose)
        self._speculated: tuple[int, object, tuple[np.ndarray, np.ndarray] | None] = (-1, None, None)
        self._progress: dict[int, skill_msgs.Progress] = {}
        self._deltas: dict[int, skill_msgs.ParamDelta | None] = {}
        self._waiting_since: float | None = None
        self.status_published = 0
        self._seen_progress = False
        self._task_done = False  # the sequencer said "done": no more progress will come
        self._last_answered = -1

        self._gripper_cdr = cdr.float64_cdr(p["gripper_m"])  # a parameter: the same bytes every time
        self.gripper_published = 0
        self.pub_target = self.create_publisher(PoseStamped, T.relative(T.POSE_TARGET), qos.qos_for(T.POSE_TARGET))
        self.pub_gripper = self.create_publisher(Float64, T.relative(T.GRIPPER_COMMAND), qos.qos_for(T.GRIPPER_COMMAND))
        self.pub_status = self.create_publisher(DiagnosticStatus, T.relative(T.SKILL_STATUS),
                                                qos.qos_for(T.SKILL_STATUS))
        # Raw (CDR bytes, msgs_py.cdr): the pose is on the lockstep loop's critical path.
        self.create_subscription(PoseStamped, T.relative(T.EE_POSE), self._on_pose, qos.reader_qos(T.EE_POSE), raw=True)
        self.create_subscription(String, T.relative(T.SKILL_ACTIVE), self._on_active, qos.reader_qos(T.SKILL_ACTIVE))
        # Raw: a flood of malformed deltas is rejected from its bytes, without building messages.
        self.create_subscription(Float64MultiArray, T.relative(T.PARAM_DELTA), self._on_delta,
                                 qos.reader_qos(T.PARAM_DELTA), raw=True)
        if p["lockstep"]:
            self.create_subscription(DiagnosticArray, T.relative(T.SEQUENCER_PROGRESS), self._on_progress,
                                     qos.reader_qos(T.SEQUENCER_PROGRESS), raw=True)
            steady_timer(self, 0.05, self._watchdog)
        self.sources = SourceWatch(self, (T.EE_POSE, T.SKILL_ACTIVE, T.PARAM_DELTA)
                                   + ((T.SEQUENCER_PROGRESS,) if p["lockstep"] else ()), self.counters)
        self.get_logger().info(f"loaded {len(self.skills)} skills from {folder}; lockstep={p['lockstep']}")
        # The first status goes out with the first step: one published at start-up would
        # reach nobody (volatile QoS) and only confuse publish/record accounting.

    # -- activation and refinement -----------------------------------------------------------
    def _activate(self, skill_id: str) -> None:
        if skill_id == self.active:
            return
        if skill_id and skill_id not in self.skills:
            self.counters["unknown_skills"] += 1
            self._reject(f"unknown skill {skill_id!r} (known: {sorted(self.skills)}); keeping {self.active or 'idle'}",
                         "unknown skill")
            return
        self.active = skill_id
        self.current = self.skills[skill_id] if skill_id else None  # a new skill starts unrefined
        self.step_in_skill = 0
        self._publish_status("running" if skill_id else "idle")

    def _reject(self, reason: str, kind: str) -> None:
        self.last_reject = reason
        self.rejects.warn(kind, reason)
        now = time.monotonic()
        if now - self._status_on_reject_at >= STATUS_ON_REJECT_EVERY_S:
            self._status_on_reject_at = now
            self._publish_status("running" if self.active else "idle", level=skill_msgs.STATUS_WARN)

    def _apply(self, d: skill_msgs.ParamDelta) -> None:
        if d.skill_id != self.active:
            self.counters["deltas_rejected"] += 1
            self._reject(f"delta for skill {d.skill_id!r} while {self.active or 'no skill'} is active: ignored",
                         "delta for another skill")
            return
        try:
            self.current = self.refinement.apply(self.active, d.delta)
            self.counters["deltas_applied"] += 1
        except SkillgraphError as exc:
            self.counters["deltas_rejected"] += 1
            self._reject(f"delta rejected, keeping the last good parameters: {exc}", "bad delta")

    # -- callbacks ---------------------------------------------------------------------------
    def _on_active(self, msg: String) -> None:
        if not self.p["lockstep"]:
            self._activate(msg.data.strip())

    def _on_progress(self, data: bytes) -> None:
        try:
            prog = skill_msgs.cdr_to_progress(data)
        except SkillgraphError as exc:
            self.counters["malformed_inputs"] += 1
            self._reject(f"malformed sequencer progress ignored: {exc}", "malformed progress")
            return
        if self._is_future(prog.stamp_ns, "progress"):
            return
        if prog.stamp_ns <= self._last_answered:
            return  # for a step answered already (a late or repeated one): nothing to do
        # The first for a step counts; a different second one is another publisher's.
        if self._progress.setdefault(prog.stamp_ns, prog) != prog:
            self.counters["duplicate_progress"] += 1
            self._reject(f"a second, different progress for step stamp {prog.stamp_ns} ignored (two publishers?)",
                         "duplicate progress")
        self._seen_progress = True
        self._task_done = self._task_done or prog.state == "done"
        self._drain()

    def _on_delta(self, data: bytes) -> None:
        # Fully checked on arrival: a bad delta is never stored where a good one belongs.
        try:
            d = skill_msgs.cdr_to_delta(data)
            self.refinement.space(d.skill_id).check(d.delta)
        except SkillgraphError as exc:
            self.counters["deltas_rejected"] += 1
            self._reject(f"malformed delta rejected: {exc}", "malformed delta")
            return
        if not (self.p["lockstep"] and self.p["sync_refiner"]):
            self._apply(d)
            return
        if d.stamp_ns <= self._last_answered:
            self.counters["stale_deltas"] += 1
            self._reject(f"delta for step stamp {d.stamp_ns}, already executed: ignored", "stale delta")
            return
        if self._is_future(d.stamp_ns, "delta"):
            return
        if d.stamp_ns in self._deltas:
            self.counters["duplicate_deltas"] += 1
            self._reject(f"a second delta for step stamp {d.stamp_ns} ignored (two publishers?)", "duplicate delta")
            return
        self._deltas[d.stamp_ns] = d
        self._drain()

    def _is_future(self, stamp: int, what: str) -> bool:
        if self._newest_pose < 0 or stamp <= self._newest_pose + FUTURE_MARGIN_NS:
            return False
        self.counters["future_stamps"] += 1
        self._reject(f"{what} stamped {stamp} ns, far ahead of the newest state ({self._newest_pose} ns): ignored",
                     f"future {what}")
        return True

    def _on_pose(self, data: bytes) -> None:
        try:
            stamp, _, pos, quat = cdr.parse_pose_cdr(data)
            cdr.check_pose(pos, quat)
        except (ValueError, SkillgraphError) as exc:
            self.counters["malformed_inputs"] += 1
            self._reject(f"malformed EE pose ignored: {exc}", "malformed pose")
            return
        if stamp <= self._last_answered:
            # A state answered already (the sim repeats its first state until someone answers).
            self.counters["repeated_states"] += 1
            return
        if self._is_future(stamp, "EE pose"):
            return
        self._newest_pose = max(self._newest_pose, stamp)
        if not self.p["lockstep"]:
            self._compute(stamp, pos, quat)
            return
        self._poses.setdefault(stamp, (pos, quat))
        self._drain()
        if stamp in self._poses and self.current is not None and self._speculated[0] != stamp:
            # Still waiting for the step's progress (most steps: the sequencer answers after
            # the pose arrives): compute the target of the skill running now meanwhile. Skill.step
            # is a pure function of the position, so if progress keeps this skill (and no delta
            # changes it) the target is the one computed after it, only sooner.
            self._speculated = (stamp, self.current, self.current.step(pos))

    # -- the step ----------------------------------------------------------------------------
    def _ready(self, stamp: int) -> bool:
        prog = self._progress.get(stamp)
        if prog is None:
            return False
        if self.p["sync_refiner"] and prog.active and self.refinement.is_decision(prog.step):
            return stamp in self._deltas
        return True

    def _drain(self) -> None:
        """Answer every buffered pose whose progress (and delta, when synced) has arrived."""
        while self._poses:
            stamp = min(self._poses)
            if not self._ready(stamp):
                if self._waiting_since is None:
                    self._waiting_since = time.monotonic()
                return
            self._waiting_since = None
            pos, quat = self._poses.pop(stamp)
            prog = self._progress.pop(stamp)
            self._activate(prog.active)
            if self.active:
                self.step_in_skill = prog.step
            d = self._deltas.pop(stamp, None)
            if d is not None:
                self._apply(d)
            self._compute(stamp, pos, quat)
            for old in [s for s in self._progress if s < stamp] + [s for s in self._deltas if s < stamp]:
                self._progress.pop(old, None)
                self._deltas.pop(old, None)

    def _watchdog(self) -> None:
        # Before the first progress the sequencer is still gathering its subscribers: waiting
        # is right, and inventing an "idle" progress would shift the whole run by a step.
        if self._waiting_since is None or not self._poses or not self._seen_progress:
            return
        if self._task_done or time.monotonic() - self._waiting_since > self.p["wait_timeout_s"]:
            stamp = min(self._poses)
            if not self._task_done:  # after the end, holding without progress is expected
                self.counters["wait_timeouts"] += 1
                self.get_logger().warning(f"step at {stamp} ns: no progress/delta within {self.p['wait_timeout_s']} s; "
                                          "going on with what is known")
            self._progress.setdefault(stamp, skill_msgs.Progress(stamp, self.active, -1, self.step_in_skill,
                                                                 "running"))
            self._deltas.setdefault(stamp, None)  # gave up on this step's delta: keep the current one
            self._waiting_since = None
            self._drain()

    def _compute(self, stamp: int, pos: np.ndarray, quat: np.ndarray) -> None:
        self._last_answered = stamp
        spec_stamp, spec_skill, spec_target = self._speculated
        if self.current is not None:
            if spec_stamp == stamp and spec_skill is self.current:
                assert spec_target is not None  # set with its stamp (the initial -1 is no stamp)
                target_pos, target_quat = spec_target
                self.counters["speculated_targets"] += 1
            else:
                target_pos, target_quat = self.current.step(pos)
            self.step_in_skill += 1
        else:
            target_pos, target_quat = pos, quat  # idle: hold where we are
        # CDR bytes (msgs_py.cdr): the same messages without rclpy message objects. The
        # gripper opening is a parameter, so it goes out with the first target and then once
        # a second (for a late-joining sim), not every step: a publish on the critical path
        # costs more than the rest of the executor's work. When sent it goes first: the sim
        # applies it before the target of the same step.
        if self.counters["steps"] % GRIPPER_RESEND_STEPS == 0:
            self.pub_gripper.publish(self._gripper_cdr)
            self.gripper_published += 1
        self.pub_target.publish(cdr.pose_cdr(target_pos, target_quat, stamp, BASE_FRAME))
        self.counters["steps"] += 1  # = pose targets published
        if self.counters["steps"] == 1 or self.counters["steps"] % self.p["status_every"] == 0:
            self._publish_status("running" if self.active else "idle")

    def _publish_status(self, state: str, level: int = skill_msgs.STATUS_OK) -> None:
        values = {"skill": self.active, "state": state, "step": self.step_in_skill, **self.counters,
                  "last_reject_reason": self.last_reject}
        message = f"{state} {self.active}".strip()
        self.pub_status.publish(skill_msgs.status_to_msg("skill_executor", level, message, values))
        self.status_published += 1

    def destroy_node(self) -> bool:
        self.get_logger().info("published " + json.dumps({T.POSE_TARGET: self.counters["steps"],
                                                          T.GRIPPER_COMMAND: self.gripper_published,
                                                          T.SKILL_STATUS: self.status_published}, sort_keys=True))
        self.get_logger().info(f"skill_executor stopping: {self.counters}")
        return super().destroy_node()


def main(args: list[str] | None = None) -> int:
    argv = sys.argv if args is None else args
    parse_cli(argv, __doc__, PARAMS, prog="skillgraph-skill-executor")
    return run_node(SkillExecutor, argv, direct=True)


if __name__ == "__main__":
    sys.exit(main())
