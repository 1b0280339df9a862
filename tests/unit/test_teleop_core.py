"""Teleop's core: velocity commands integrated into pose targets, and the sender trust rule."""

from __future__ import annotations

import numpy as np
import pytest

from skillgraph.errors import SkillgraphError
from skillgraph.skills.manifold import distance
from skillgraph.teleop import (
    SenderFilter,
    TeleopEpisodes,
    TeleopLimits,
    TwistIntegrator,
    format_episodes,
    full_node_name,
    twist_command,
)

DT = 1.0 / 30.0
DOWN = np.array([1.0, 0.0, 0.0, 0.0])  # the gripper pointing down (x, y, z, w)
MS = 1_000_000


def _run(integ: TwistIntegrator, cmd, steps: int, start=(0.4, 0.0, 0.2), follow: bool = True):
    """Step ``steps`` times at 30 Hz; the arm follows the target exactly when ``follow``."""
    arm = np.array(start, float)
    quat = DOWN
    for _ in range(steps):
        pos, quat = integ.step(cmd, cmd.received_ns, DT, arm, quat)  # a fresh command every step
        if follow:
            arm = pos
    return pos, quat


def test_a_steady_twist_moves_the_target_at_its_speed_in_the_base_frame() -> None:
    integ = TwistIntegrator()
    pos, quat = _run(integ, twist_command((0.1, 0.0, -0.05), (0, 0, 0), 0), 30)
    assert np.allclose(pos, [0.4 + 0.1, 0.0, 0.2 - 0.05], atol=1e-9)  # one second
    assert np.allclose(quat, DOWN)


def test_an_angular_velocity_turns_the_hand_about_the_base_axis() -> None:
    integ = TwistIntegrator()
    _, quat = _run(integ, twist_command((0, 0, 0), (0, 0, 0.5), 0), 30)  # 0.5 rad about base z
    expected = np.array([np.cos(0.25), np.sin(0.25), 0.0, 0.0])  # Rz(0.5) * Rx(pi), xyzw
    assert float(distance(quat, expected)) < 1e-9


def test_speeds_beyond_the_limits_are_scaled_to_them_and_counted() -> None:
    integ = TwistIntegrator(TeleopLimits(max_linear_m_s=0.2))
    pos, _ = _run(integ, twist_command((3.0, 4.0, 0.0), (0, 0, 0), 0), 15)
    assert np.allclose(pos - [0.4, 0.0, 0.2], [0.06, 0.08, 0.0], atol=1e-9)  # 0.2 m/s along (3, 4) for 0.5 s
    assert integ.counters["teleop_scaled"] == 15


def test_a_stale_command_holds_the_target() -> None:
    integ = TwistIntegrator(TeleopLimits(stale_s=0.25))
    cmd = twist_command((0.1, 0, 0), (0, 0, 0), received_ns=0)
    arm = np.array([0.4, 0.0, 0.2])
    first, _ = integ.step(cmd, 100 * MS, DT, arm, DOWN)
    held, _ = integ.step(cmd, 300 * MS, DT, first, DOWN)  # 0.3 s after it arrived: the person let go
    assert first[0] > arm[0] and np.array_equal(held, first)
    assert integ.counters["teleop_stale_holds"] == 1
    none, _ = integ.step(None, 400 * MS, DT, first, DOWN)
    assert np.array_equal(none, first)


def test_a_blocked_arm_never_winds_up_a_far_target() -> None:
    integ = TwistIntegrator(TeleopLimits(lead_m=0.05))
    pos, _ = _run(integ, twist_command((0.0, 0.0, -0.5), (0, 0, 0), 0), 60, follow=False)  # the arm never moves
    assert np.linalg.norm(pos - [0.4, 0.0, 0.2]) == pytest.approx(0.05)


def test_after_the_arm_jumps_the_target_starts_from_it() -> None:
    integ = TwistIntegrator()
    integ.step(None, 0, DT, np.array([0.4, 0.0, 0.2]), DOWN)
    moved = np.array([0.5, 0.2, 0.3])  # the world was reset
    pos, _ = integ.step(None, 0, DT, moved, DOWN)
    assert np.array_equal(pos, moved)


def test_a_non_finite_twist_is_refused_with_its_values() -> None:
    with pytest.raises(SkillgraphError, match="finite.*nan"):
        twist_command((float("nan"), 0, 0), (0, 0, 0), 0)


def test_only_the_named_node_s_messages_pass_and_unknown_senders_are_refused() -> None:
    graph = {b"a" * 16: "/joy_teleop", b"m" * 16: "/mallory"}
    f = SenderFilter("joy_teleop", graph.get)
    assert f.trusted_node == "/joy_teleop"
    assert f.accept(b"a" * 16)
    assert not f.accept(b"m" * 16)
    assert not f.accept(b"x" * 16)  # not on the graph (yet): never guessed
    assert f.counters == {"teleop_accepted": 1, "teleop_refused": 2}
    assert f.refused_from["/mallory"] == 1 and any("not on the graph" in k for k in f.refused_from)


def test_a_trusted_publisher_must_be_named() -> None:
    with pytest.raises(SkillgraphError, match="name the trusted node"):
        full_node_name(" ")
    assert full_node_name("/ns/joy") == "/ns/joy"


def test_episodes_take_consecutive_seeds_and_the_table_names_failures_and_refusals() -> None:
    s = TeleopEpisodes("D", 2, seed=7)
    assert s.next_seed == 7
    s.ended(True, 40)
    assert s.next_seed == 8 and not s.done
    s.ended(False, 160, "0/1 skills completed; D failed")
    assert s.done
    result = s.result({"teleop_refused": 3}, {"/mallory": 3})
    assert [o["seed"] for o in result["episodes"]] == [7, 8] and result["successes"] == 1
    table = format_episodes(result)
    assert "1/2 demonstrations succeeded" in table and "FAILED" in table and "/mallory: 3" in table
    with pytest.raises(SkillgraphError):
        TeleopEpisodes("D", 0, 0)
