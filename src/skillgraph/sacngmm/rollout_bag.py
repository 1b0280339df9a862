"""Refiner rollout bags: the transitions an off-policy SAC-N-GMM learner needs, read back.

A rollout bag is an ordinary rosbag2 bag. Each refiner decision leaves:

* the observation it was taken in: ``/ee_pose`` (PoseStamped) and
  ``/gripper_camera/image_raw`` (Image), found by header stamp;
* the delta it published: ``/skill/param_delta`` (``ParamDelta``, stamped with the observation's stamp);
* ``/refiner/transition`` (``RefinerTransition``): the fields of ``TRANSITION_KEYS`` — reward,
  terminated/truncated (kept apart: truncation still bootstraps), skill, the stamps of
  the observation and next observation, env/episode/decision indices, seeds.

Bags recorded before the typed messages (the delta as a labelled Float64MultiArray, the
transition as DiagnosticStatus key/values) read the same way.

The learner's action is recovered from the delta (``RefinementSpace.to_action``, exact
for float32 actions), the conditioning vector from the skill id and the skill files, so
:func:`fill_replay` rebuilds the very buffer the online collector filled (a test checks
it, array for array). Written by ``skillgraph.sacngmm.rollout_writer`` during SSP training; any
bag with the same topics reads the same way -- a graph run recorded with the refiner
(``skillgraph run --refiner AGENT --record``: the refiner publishes its transitions).
Bags recorded without ``/refiner/transition`` cannot be learned from exactly
and are refused with a message saying so.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from skillgraph.bags.rosbag import read_bag_and_custom_data, rgb8_image
from skillgraph.bags.trust import check_single_publishers
from skillgraph.errors import BagError, DeltaError
from skillgraph.sacngmm.macro_step import action_dim, padded_action
from skillgraph.skills.refinement import RefinementSpace
from skillgraph.wire import topics as tn
from skillgraph.wire.delta import read_delta
from skillgraph.wire.stamp_join import time_ns

TRANSITION_KEYS: tuple[str, ...] = (
    "env", "episode", "decision", "skill", "episode_seed", "reward", "terminated", "truncated", "success",
    "control_steps", "obs_stamp_ns", "next_obs_stamp_ns",
)
ROLLOUT_TOPICS: tuple[str, ...] = (tn.EE_POSE, tn.GRIPPER_IMAGE, tn.PARAM_DELTA, tn.REFINER_TRANSITION)


_INT_KEYS = ("env", "episode", "decision", "episode_seed", "control_steps", "obs_stamp_ns", "next_obs_stamp_ns")
_FLAG_KEYS = ("terminated", "truncated", "success")


def transition_fields(*, env: int, episode: int, decision: int, skill: str, episode_seed: int, reward: float,
                      terminated: bool, truncated: bool, success: bool, control_steps: int, obs_stamp_ns: int,
                      next_obs_stamp_ns: int) -> dict[str, Any]:
    """The fields of one ``/refiner/transition`` by ``TRANSITION_KEYS``, as plain ints, float, bools
    (the message builders turn the two stamps into ``builtin_interfaces/Time``)."""
    return dict(env=int(env), episode=int(episode), decision=int(decision), skill=str(skill),
                episode_seed=int(episode_seed), reward=float(reward), terminated=bool(terminated),
                truncated=bool(truncated), success=bool(success), control_steps=int(control_steps),
                obs_stamp_ns=int(obs_stamp_ns), next_obs_stamp_ns=int(next_obs_stamp_ns))


def _legacy_fields(bag: Path, i: int, m: Any) -> dict[str, Any]:
    """An older bag's DiagnosticStatus transition: every key as a string."""
    kv = {v.key: v.value for v in m.values}
    missing = [k for k in TRANSITION_KEYS if k not in kv]
    if missing:
        raise BagError(f"bag {bag}: {tn.REFINER_TRANSITION} message {i} lacks {', '.join(missing)}")
    try:
        ints = {k: int(kv[k]) for k in _INT_KEYS}
        reward = float(kv["reward"])
    except ValueError as exc:
        raise BagError(f"bag {bag}: {tn.REFINER_TRANSITION} message {i}: {exc}") from exc
    flags = {k: _flag(bag, i, k, kv[k]) for k in _FLAG_KEYS}
    return {**ints, **flags, "skill": kv["skill"], "reward": reward}


def read_transition_fields(bag: Path, i: int, m: Any) -> dict[str, Any]:
    """The fields (``transition_fields``) of transition message ``i`` of ``bag``: a typed
    ``RefinerTransition`` or an older bag's DiagnosticStatus. BagError when malformed."""
    if hasattr(m, "values"):
        return _legacy_fields(bag, i, m)
    if not np.isfinite(m.reward):
        raise BagError(f"bag {bag}: {tn.REFINER_TRANSITION} message {i}: reward {m.reward} is not finite")
    return transition_fields(env=m.env, episode=m.episode, decision=m.decision, skill=m.skill,
                             episode_seed=m.episode_seed, reward=m.reward, terminated=m.terminated,
                             truncated=m.truncated, success=m.success, control_steps=m.control_steps,
                             obs_stamp_ns=time_ns(m.obs_stamp), next_obs_stamp_ns=time_ns(m.next_obs_stamp))


@dataclass(frozen=True)
class RefinerTransition:
    """One decision as the replay stores it (observation parts before the conditioning)."""

    env: int
    episode: int
    decision: int
    skill: str
    episode_seed: int
    ee_pose: np.ndarray  # (7,) float32: position, quaternion xyzw
    image: np.ndarray  # (64, 64, 3) uint8
    action: np.ndarray  # (K * 10,) float32 in [-1, 1]
    reward: float
    next_ee_pose: np.ndarray
    next_image: np.ndarray
    terminated: bool
    truncated: bool
    success: bool
    control_steps: int


def _flag(bag: Path, i: int, key: str, text: str) -> bool:
    if text not in ("true", "false"):
        raise BagError(f"bag {bag}: {tn.REFINER_TRANSITION} message {i}: {key}={text!r} is not true/false")
    return text == "true"


def _pose(m: Any) -> np.ndarray:
    p, q = m.pose.position, m.pose.orientation
    return np.array([p.x, p.y, p.z, q.x, q.y, q.z, q.w], np.float32)


def read_transitions(path: str | Path, spaces: Mapping[str, RefinementSpace]) -> list[RefinerTransition]:
    """Every refiner transition of a bag, in recording order.

    ``spaces`` maps skill ids to their refinement spaces (to turn deltas back into
    actions and check their size). Raises BagError naming the bag and the message when a
    topic is missing, a transition refers to an observation or delta the bag lacks, or a
    value is malformed.
    """
    bag = Path(path)
    msgs, custom = read_bag_and_custom_data(bag, ROLLOUT_TOPICS)
    check_single_publishers(bag, custom, ROLLOUT_TOPICS)
    if not msgs.get(tn.REFINER_TRANSITION):
        raise BagError(f"bag {bag} has no {tn.REFINER_TRANSITION} messages: it holds no rewards or episode "
                       f"boundaries, so it cannot fill a replay buffer (record rollouts with skillgraph-train "
                       f"--record-bags)")
    for topic in (tn.EE_POSE, tn.GRIPPER_IMAGE, tn.PARAM_DELTA):
        if not msgs.get(topic):
            raise BagError(f"bag {bag} lacks {topic}, needed to rebuild transitions")
    # By header stamp (the observation's sim time), not log time: a recorder's receive
    # time need not equal it.
    poses = {time_ns(m.header.stamp): m for _, m in msgs[tn.EE_POSE]}
    images = {time_ns(m.header.stamp): (i, m) for i, (_, m) in enumerate(msgs[tn.GRIPPER_IMAGE])}
    deltas: dict[int, tuple[str, np.ndarray]] = {}
    for i, (_, m) in enumerate(msgs[tn.PARAM_DELTA]):
        try:
            skill, stamp, delta = read_delta(m)
        except DeltaError as exc:
            raise BagError(f"bag {bag}: {tn.PARAM_DELTA} message {i}: {exc}") from exc
        deltas[stamp] = (skill, delta)

    def obs_at(stamp: int, i: int, what: str) -> tuple[np.ndarray, np.ndarray]:
        if stamp not in poses or stamp not in images:
            raise BagError(f"bag {bag}: transition {i}: no {tn.EE_POSE} and {tn.GRIPPER_IMAGE} at {what} "
                           f"stamp {stamp} ns")
        j, img = images[stamp]
        return _pose(poses[stamp]), rgb8_image(bag, j, img)

    out = []
    dim = action_dim(spaces)  # one policy's action over skills of different K (zero-padded)
    decisions: dict[tuple[int, int, int], int] = {}  # (env, episode, decision) -> the message that holds it
    for i, (_, m) in enumerate(msgs[tn.REFINER_TRANSITION]):
        f = read_transition_fields(bag, i, m)
        key = (f["env"], f["episode"], f["decision"])
        if (first := decisions.setdefault(key, i)) != i:
            raise BagError(f"bag {bag}: {tn.REFINER_TRANSITION} messages {first} and {i} are both env {key[0]} "
                           f"episode {key[1]} decision {key[2]}: a second publisher's? Not used for training")
        skill = f["skill"]
        if skill not in spaces:
            raise BagError(f"bag {bag}: transition {i} is for skill {skill!r}, which the loaded skills lack")
        stamp = f["obs_stamp_ns"]
        if stamp not in deltas:
            raise BagError(f"bag {bag}: transition {i}: no {tn.PARAM_DELTA} for the observation at {stamp} ns")
        d_skill, delta = deltas[stamp]
        if d_skill != skill:
            raise BagError(f"bag {bag}: transition {i} is for skill {skill} but its delta is for {d_skill}")
        try:
            action = padded_action(spaces[skill], delta, dim)
        except DeltaError as exc:
            raise BagError(f"bag {bag}: transition {i}: {exc}") from exc
        pose, image = obs_at(stamp, i, "observation")
        next_pose, next_image = obs_at(f["next_obs_stamp_ns"], i, "next observation")
        out.append(RefinerTransition(
            env=f["env"], episode=f["episode"], decision=f["decision"], skill=skill,
            episode_seed=f["episode_seed"], ee_pose=pose, image=image, action=action, reward=f["reward"],
            next_ee_pose=next_pose, next_image=next_image, terminated=f["terminated"], truncated=f["truncated"],
            success=f["success"], control_steps=f["control_steps"]))
    return out


def fill_replay(bags: Iterable[str | Path], replay: Any, spaces: Mapping[str, RefinementSpace],
                low: Callable[[str, np.ndarray], np.ndarray]) -> int:
    """Add every transition of ``bags`` (in order) to ``replay`` (``ImageReplay``-like:
    ``add(low, image, action, reward, next_low, next_image, terminated, truncated)``);
    ``low(skill, ee_pose)`` builds the image-free part of the observation. Returns the count."""
    n = 0
    for bag in bags:
        for t in read_transitions(bag, spaces):
            replay.add(low(t.skill, t.ee_pose), t.image, t.action, t.reward, low(t.skill, t.next_ee_pose),
                       t.next_image, t.terminated, t.truncated)
            n += 1
    return n


def find_bags(paths: Iterable[str | Path]) -> list[Path]:
    """Bag directories under each path (a bag itself, or a folder of bags), sorted; BagError if none."""
    found: list[Path] = []
    for p in map(Path, paths):
        if (p / "metadata.yaml").exists():
            found.append(p)
            continue
        if not p.is_dir():
            raise BagError(f"{p}: no such bag or folder")
        sub = sorted(q.parent for q in p.rglob("metadata.yaml"))
        if not sub:
            raise BagError(f"{p}: no rosbag2 bags (metadata.yaml) under it")
        found.extend(sub)
    return found
