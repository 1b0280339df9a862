"""The kitchen's lockstep loop waits on no start-up timeout, and no paired step on a timer.

The launcher names the recorder among a topic's readers only when it records that topic (else the
sequencer waits out its start timeout for a subscriber that never comes); checked on the node
parameters, without a DDS graph. On the bridge's own callbacks fed CDR bytes (as the direct spinner
feeds them): a paired step (pose target + gripper command) is taken by the callback that completes
it, never by the watchdog tick, and a hostile command never takes one.
"""

from __future__ import annotations

import struct
from types import SimpleNamespace

import numpy as np
from test_thin_nodes import STEP_NS, FakeWorld

from msgs_py import cdr
from ros_nodes.launch.kitchen import KitchenRunSpec
from ros_nodes.runtime.stepped_bridge import SteppedBridge
from skillgraph.sim_stepper import SimStepper
from skillgraph.wire import topics as tn
from skillgraph.wire.faults import RejectLog
from skillgraph.wire.topics import BASE_FRAME

POS, QUAT = np.array([0.45, 0.0, 0.45]), np.array([1.0, 0.0, 0.0, 0.0])


# ------------------------------------------------------------------ the start-up waits

def _waits(tmp_path, **kw) -> tuple[list[str], int, list[str], int]:
    nodes = KitchenRunSpec(out=tmp_path, **kw).nodes(tmp_path)
    bridge, seq = nodes["kitchen_bridge"], nodes["sequencer"]
    names = lambda v: [n.strip(" '") for n in v.strip("[]").split(",") if n.strip()]  # noqa: E731
    return (names(bridge["wait_for_nodes"]), bridge["wait_for_subscribers"], names(seq["expected_nodes"]),
            seq["expected_subscribers"])


def test_a_recorder_of_other_topics_is_no_progress_reader_to_wait_for(tmp_path) -> None:
    pose, n_pose, progress, n_progress = _waits(tmp_path, record=True, recorder={"include": [tn.EE_POSE]})
    assert "recorder" in pose and n_pose == len(pose) == 3  # executor, sequencer, recorder
    assert progress == ["skill_executor"] and n_progress == 1  # the recorder never subscribes to it
    pose, n_pose, progress, n_progress = _waits(tmp_path, record=True,
                                                recorder={"include": [tn.SEQUENCER_PROGRESS]})
    assert "recorder" not in pose and n_pose == 2 and "recorder" in progress and n_progress == 2


def test_a_recorder_of_every_topic_or_of_a_matching_pattern_is_waited_for(tmp_path) -> None:
    for recorder in ({}, {"include": ["/ee_.*", "/sequencer/.*"]}):
        pose, n_pose, progress, n_progress = _waits(tmp_path, record=True, recorder=recorder)
        assert "recorder" in pose and "recorder" in progress and (n_pose, n_progress) == (3, 2)
    pose, _, progress, _ = _waits(tmp_path)
    assert "recorder" not in pose + progress


# ------------------------------------------------------------------ the bridge's paired step

def _bridge() -> SimpleNamespace:
    world, logged = FakeWorld(), []
    stepper = SimStepper(world, (POS, QUAT), RejectLog(logged.append), log=logged.append, clock=lambda: 0.0,
                         pair_gripper=True)
    published: list[int] = []
    return SimpleNamespace(world=world, stepper=stepper, counters=stepper.counters, rejects=stepper.rejects,
                           published=published, publish_state=lambda: published.append(world.sim_time_ns))


def _target(b, stamp: int, pos=POS, frame: str = BASE_FRAME) -> None:
    data = bytearray(cdr.pose_cdr(np.nan_to_num(pos), QUAT, stamp, frame))  # pose_cdr refuses NaN, rightly
    data[-56:-32] = struct.pack("<3d", *pos)  # the position's three doubles, as a hostile sender writes them
    SteppedBridge._on_target(b, bytes(data))


def _gripper(b, value: float) -> None:
    SteppedBridge._on_gripper(b, cdr.float64_cdr(0.0)[:4] + struct.pack("<d", value))  # NaN too, unlike float64_cdr


def test_a_paired_step_is_taken_by_whichever_command_completes_it_never_by_a_tick() -> None:
    b = _bridge()
    _gripper(b, 0.03)
    _target(b, 0)  # the gripper came first: the target steps, from its callback
    assert b.published == [STEP_NS] and b.world.grips[-1] == 0.03
    _target(b, STEP_NS, POS + 0.01)
    assert b.published == [STEP_NS]  # its gripper is on its way
    _gripper(b, 0.02)  # the target came first: the gripper steps, from its callback
    assert b.published == [STEP_NS, 2 * STEP_NS] and (b.world.taken[-1], b.world.grips[-1]) == (tuple(POS + 0.01), 0.02)
    assert b.counters["timeouts"] == 0 and b.counters["steps"] == 2


def test_a_hostile_command_never_takes_a_paired_step_nor_displaces_a_good_one() -> None:
    b = _bridge()
    _target(b, 0)  # good, waiting for its gripper
    _target(b, 0, np.array([np.nan, 0.0, 0.0]))  # malformed: rejected before the stepper
    _target(b, 0, POS + 0.5, frame="world")  # another frame: rejected too
    _gripper(b, float("nan"))  # a malformed gripper command is no gripper command
    SteppedBridge._on_gripper(b, b"\x00\x01")  # nor are bytes that are no Float64
    assert b.published == [] and b.counters["malformed_targets"] == 4
    _gripper(b, 0.04)  # its gripper: the good target steps
    assert b.published == [STEP_NS] and (b.world.taken, b.world.grips) == ([tuple(POS)], [0.04])
    _gripper(b, 0.01)
    _target(b, 0, POS + 0.2)  # a second target for the step taken: a duplicate, no step
    _target(b, 5 * STEP_NS)  # an answer to no state of this run: stale, no step
    assert b.published == [STEP_NS]
    assert b.counters["duplicate_targets"] == 1 and b.counters["stale_targets"] == 1
