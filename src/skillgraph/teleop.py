"""Teleoperation: end-effector velocity commands (``geometry_msgs/Twist``) become pose targets.

A person (Foxglove's teleop panel, a joystick driver, a space mouse) sends the velocity of the
end effector in the robot base frame: ``linear`` in m/s, ``angular`` in rad/s, as MoveIt Servo
reads a Twist. :class:`TwistIntegrator` turns the latest one into the next pose target, once per
control step, from the *commanded* pose (not the measured one, so a slow arm does not lose the
person's motion) and keeps that target within ``lead_m`` of the arm, so a blocked arm never
winds up a far target. A command older than ``stale_s`` is no command: the target holds.

:class:`SenderFilter` is the trust rule: rclpy hands a node the message but not who sent it,
so the teleop node takes each Twist with its publisher's GID (``rcl_take_serialized_message``)
and lets through only those whose publisher belongs to the node the user named; every other
one is refused and counted, whoever it claims to be.
ROS-free: ``ros_nodes.teleop_node`` feeds these from the wire.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from skillgraph.errors import SkillgraphError
from skillgraph.skills.manifold import exp_map, multiply

__all__ = ["SenderFilter", "TeleopEpisodes", "TeleopLimits", "TwistCommand", "TwistIntegrator", "format_episodes",
           "full_node_name", "twist_command"]

IDENTITY_XYZW = np.array([0.0, 0.0, 0.0, 1.0])
JUMP_LEADS = 2.0  # a commanded pose this many leads from the arm: the arm was moved, not slow


@dataclass(frozen=True)
class TeleopLimits:
    """What a velocity command may ask (a Twist beyond them is scaled down to them, not refused)."""

    max_linear_m_s: float = 0.5
    max_angular_rad_s: float = 1.5
    lead_m: float = 0.05  # below the safety filter's 0.06 m: teleop never trips that fault
    stale_s: float = 0.25  # a joystick driver repeats at 10-50 Hz; older than this, the person let go

    def __post_init__(self) -> None:
        for name in ("max_linear_m_s", "max_angular_rad_s", "lead_m", "stale_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise SkillgraphError(f"teleop limit {name} must be > 0, got {value!r}")


@dataclass(frozen=True)
class TwistCommand:
    linear: np.ndarray  # (3,) m/s, base frame
    angular: np.ndarray  # (3,) rad/s, base frame
    received_ns: int  # when it arrived (the node's clock)


def twist_command(linear: Sequence[float] | np.ndarray, angular: Sequence[float] | np.ndarray,
                  received_ns: int) -> TwistCommand:
    """A checked command; SkillgraphError (with the values) for a non-finite one."""
    lin, ang = np.asarray(linear, float).reshape(3), np.asarray(angular, float).reshape(3)
    if not (np.all(np.isfinite(lin)) and np.all(np.isfinite(ang))):
        raise SkillgraphError(f"twist must be finite, got linear {lin.tolist()} angular {ang.tolist()}")
    return TwistCommand(lin, ang, int(received_ns))


def _clip_norm(v: np.ndarray, limit: float) -> np.ndarray:
    n = float(np.linalg.norm(v))
    return v if n <= limit else v * (limit / n)


@dataclass
class TwistIntegrator:
    """The commanded pose, moved by the latest command each control step (module docstring)."""

    limits: TeleopLimits = field(default_factory=TeleopLimits)
    position: np.ndarray | None = None
    quat_xyzw: np.ndarray | None = None
    counters: dict[str, int] = field(default_factory=lambda: {"teleop_stale_holds": 0, "teleop_scaled": 0})

    def reset(self, position: np.ndarray, quat_xyzw: np.ndarray) -> None:
        """Start from this pose (the arm's, at an episode's start)."""
        self.position = np.asarray(position, float).copy()
        self.quat_xyzw = np.asarray(quat_xyzw, float).copy()

    def step(self, command: TwistCommand | None, now_ns: int, dt_s: float, measured: np.ndarray,
             measured_quat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The next target (position, quaternion xyzw) after ``dt_s`` of ``command``; the first one,
        and the first after the arm jumped (a world reset), starts from the measured pose."""
        lim = self.limits
        arm = np.asarray(measured, float)
        if self.position is None or float(np.linalg.norm(self.position - arm)) > JUMP_LEADS * lim.lead_m:
            self.reset(arm, measured_quat)
        assert self.position is not None and self.quat_xyzw is not None
        if command is None or (now_ns - command.received_ns) * 1e-9 > lim.stale_s:
            if command is not None:
                self.counters["teleop_stale_holds"] += 1
            return self.position.copy(), self.quat_xyzw.copy()
        lin = _clip_norm(command.linear, lim.max_linear_m_s)
        ang = _clip_norm(command.angular, lim.max_angular_rad_s)
        if lin is not command.linear or ang is not command.angular:
            self.counters["teleop_scaled"] += 1
        pos = self.position + lin * dt_s
        pos = arm + _clip_norm(pos - arm, lim.lead_m)
        # A base-frame angular velocity turns the hand from the left: q' = exp(w dt / 2) q.
        turn = exp_map(IDENTITY_XYZW, ang * (dt_s / 2.0))
        quat = multiply(turn, self.quat_xyzw)
        self.position, self.quat_xyzw = pos, quat / np.linalg.norm(quat)
        return self.position.copy(), self.quat_xyzw.copy()


@dataclass
class SenderFilter:
    """Lets a message through only when its publisher's GID belongs to ``trusted_node``.

    ``lookup(gid)`` names the node of a publisher GID (the graph's view, ``/ns/name``), or None
    when the graph does not know it (yet): an unknown sender is refused, never guessed.
    """

    trusted_node: str
    lookup: Callable[[bytes], str | None]
    counters: dict[str, int] = field(default_factory=lambda: {"teleop_accepted": 0, "teleop_refused": 0})
    refused_from: dict[str, int] = field(default_factory=dict)  # node (or gid) -> messages refused
    last_refused: str = ""
    _known: dict[bytes, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.trusted_node = full_node_name(self.trusted_node)

    def accept(self, gid: bytes) -> bool:
        node = self._known.get(gid)
        if node is None:
            node = self.lookup(gid)
            if node is not None:
                self._known[gid] = node
        if node == self.trusted_node:
            self.counters["teleop_accepted"] = self.counters.get("teleop_accepted", 0) + 1
            return True
        self.counters["teleop_refused"] = self.counters.get("teleop_refused", 0) + 1
        who = node or f"gid {gid.hex()[:16]}... (not on the graph)"
        self.refused_from[who] = self.refused_from.get(who, 0) + 1
        self.last_refused = who
        return False


def full_node_name(name: str) -> str:
    """``/ns/name`` as the graph spells a node; a bare ``name`` is in the root namespace."""
    name = name.strip()
    if not name or name == "/":
        raise SkillgraphError(f"name the trusted node as /namespace/name (or name), got {name!r}")
    return name if name.startswith("/") else "/" + name


@dataclass
class TeleopEpisodes:
    """The demonstrations of one teleop session: ``episodes`` of ``skill``, episode i from seed ``seed + i``."""

    skill: str
    episodes: int
    seed: int
    outcomes: list[dict[str, Any]] = field(default_factory=list)

    def __post_init__(self) -> None:
        if self.episodes < 1:
            raise SkillgraphError(f"teleop: episodes must be >= 1, got {self.episodes}")

    @property
    def done(self) -> bool:
        return len(self.outcomes) >= self.episodes

    @property
    def next_seed(self) -> int:
        return self.seed + len(self.outcomes)

    def ended(self, success: bool, steps: int, message: str = "") -> None:
        self.outcomes.append({"episode": len(self.outcomes), "seed": self.next_seed, "success": bool(success),
                              "steps": int(steps), **({"message": message} if message else {})})

    def result(self, counters: dict[str, int], refused_from: dict[str, int]) -> dict[str, Any]:
        return {"scene": "tabletop", "mode": "teleop", "skill": self.skill, "episodes": self.outcomes,
                "successes": sum(o["success"] for o in self.outcomes), "seed": self.seed,
                "counters": dict(counters), "refused_from": dict(refused_from)}


def format_episodes(result: dict[str, Any]) -> str:
    """The table a person reads at the end of a teleop session."""
    lines = [f"teleop demonstrations of {result['skill']}:", "  episode  seed  steps  outcome"]
    for o in result["episodes"]:
        outcome = "success" if o["success"] else "FAILED" + (f" ({o['message']})" if o.get("message") else "")
        lines.append(f"  {o['episode']:>7}  {o['seed']:>4}  {o['steps']:>5}  {outcome}")
    lines.append(f"{result['successes']}/{len(result['episodes'])} demonstrations succeeded")
    refused = result.get("refused_from") or {}
    if refused:
        lines.append("velocity commands refused (not from the trusted publisher): "
                     + ", ".join(f"{who}: {n}" for who, n in sorted(refused.items())))
    return "\n".join(lines)
