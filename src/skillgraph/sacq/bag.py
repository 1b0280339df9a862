"""SAC-Q trajectories from a recorded bag, for off-policy training with no simulator.

A bag of a SAC-Q graph (``skillgraph run --scene stack|assembly --record``) holds the four
``/sacq/*`` records of ``skillgraph.wire.sacq``: observation T, the action taken at T
with its behaviour probability b and the intention that acted, the rewards of every
intention for step T with the episode's terminated/truncated flags, and observation T+1.
The records are the typed ``skillgraph_interfaces/msg/Sacq*`` messages; bags recorded with
the legacy labelled Float64MultiArray records (the shipped ``recordings/demos_*``) read
the same way, record by record (``parse_record``).
:func:`read_trajectories` joins them by (episode, step) into whole episodes; an episode
the recorder caught only in part (started before it, cut at the end, actions missed) is
dropped and counted, never guessed. A bag without behaviour probabilities (no
``/sacq/action`` records at all) cannot train a Retrace critic: BehaviourProbabilityError
says so.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from skillgraph.bags.rosbag import read_bag_and_custom_data
from skillgraph.bags.trust import check_single_publishers
from skillgraph.errors import BagError
from skillgraph.sacq.trajectory_replay import BehaviourProbabilityError, TrajectoryReplay
from skillgraph.wire import topics as tn
from skillgraph.wire.intentions import INTENTIONS, N_ACTIONS, IntentionError, intention_index
from skillgraph.wire.sacq import RecordError, parse_record


@dataclass
class Trajectory:
    """One episode: T steps (``obs`` has T + 1 rows: the last is the final observation)."""

    episode: int
    obs: np.ndarray  # (T + 1, obs_dim) float32
    actions: np.ndarray  # (T,) int64
    behaviour_probs: np.ndarray  # (T,) float64
    intentions: np.ndarray  # (T,) int64
    rewards: np.ndarray  # (T, number of the scene's intentions) float32
    terminated: np.ndarray  # (T,) bool
    truncated: np.ndarray  # (T,) bool
    seed: int | None = None  # the episode's reset seed, where the bag records it
    stamp_ns: int | None = None  # simulated time of its first observation, where recorded
    bag: str = ""  # the bag it was read from

    def __len__(self) -> int:
        return int(self.actions.shape[0])


@dataclass
class BagTrajectories:
    trajectories: list[Trajectory] = field(default_factory=list)
    dropped_partial: int = 0  # episodes the bag holds only a part of
    missing_actions: int = 0  # steps of dropped episodes whose action (and b) the bag lacks
    intentions: tuple[str, ...] = INTENTIONS  # the scene's intentions, in reward order, as recorded


# A bag's messages per topic, as read_bag gives them: (log time ns, message) in time order.
_Messages = Mapping[str, Sequence[tuple[int, Any]]]
# One parsed record: its values (episode, step, stamp, names, flags) and its data.
_Record = tuple[dict[str, Any], npt.NDArray[np.float64]]


def _records(bag: Path, msgs: _Messages, topic: str, kind: str, size: int | None = None,
             intentions: tuple[str, ...] = INTENTIONS,
             counts: dict[tuple[int, int], int] | None = None) -> dict[tuple[int, int], _Record]:
    """(episode, step) -> (values, data) of ``topic``'s records, the last of each; ``counts``
    (when given) gets how many records each (episode, step) had."""
    out: dict[tuple[int, int], _Record] = {}
    for i, (_, m) in enumerate(msgs.get(topic, [])):
        try:
            values, data = parse_record(m, kind, size, intentions)
        except RecordError as exc:
            raise BagError(f"bag {bag}: {topic} message {i}: {exc}") from exc
        key = (values["episode"], values["step"])
        out[key] = (values, data)
        if counts is not None:
            counts[key] = counts.get(key, 0) + 1
    return out


def _check_one_action_per_step(bag: Path, obs_counts: dict[tuple[int, int], int],
                               action_counts: dict[tuple[int, int], int]) -> None:
    """The actor answers each observation once; a step observed once with two actions had a second source."""
    for key, n in sorted(action_counts.items()):
        if n > obs_counts.get(key, 0):
            raise BagError(f"bag {bag}: {n} {tn.SACQ_ACTION} records for episode {key[0]} step {key[1]}, observed "
                           f"{obs_counts.get(key, 0)} time(s): a second publisher's actions are mixed in; "
                           "not used for training")


def _recorded_intentions(bag: Path, msgs: _Messages) -> tuple[str, ...]:
    """The intention set named by the bag's first rewards record (its scene's)."""
    _, first = msgs[tn.SACQ_REWARDS][0]
    try:
        values, _ = parse_record(first, "rewards", intentions=None)
    except RecordError as exc:
        raise BagError(f"bag {bag}: {tn.SACQ_REWARDS} message 0: {exc}") from exc
    return tuple(str(values["intentions"]).split(","))


def read_trajectories(path: str | Path, intentions: tuple[str, ...] | None = None) -> BagTrajectories:
    """Every complete episode of a bag of a SAC-Q graph (stacking or assembly), by episode
    number (see module docstring). The scene's intentions come from the bag's rewards records;
    with ``intentions`` given, a bag of another intention set is refused with both named. (A
    task that is a part of what the bag recorded reads it through :func:`retarget`.)"""
    bag = Path(path)
    msgs, custom = read_bag_and_custom_data(bag, tn.SACQ_TOPICS)
    check_single_publishers(bag, custom, tn.SACQ_TOPICS)
    if not msgs.get(tn.SACQ_OBSERVATION) or not msgs.get(tn.SACQ_REWARDS):
        raise BagError(f"bag {bag} lacks {tn.SACQ_OBSERVATION} or {tn.SACQ_REWARDS}: not a recording of the "
                       f"stacking graph")
    if not msgs.get(tn.SACQ_ACTION):
        raise BehaviourProbabilityError(
            f"bag {bag} has no {tn.SACQ_ACTION} records: without the actions and their behaviour "
            f"probabilities b(a|s) it cannot be used for Retrace")
    recorded = _recorded_intentions(bag, msgs)
    if intentions is not None and tuple(intentions) != recorded:
        raise BagError(f"bag {bag} records the intentions {','.join(recorded)}; expected {','.join(intentions)} "
                       f"(a bag of another scene)")
    obs_counts: dict[tuple[int, int], int] = {}
    action_counts: dict[tuple[int, int], int] = {}
    obs = _records(bag, msgs, tn.SACQ_OBSERVATION, "observation", counts=obs_counts)
    actions = _records(bag, msgs, tn.SACQ_ACTION, "action", 2, counts=action_counts)
    _check_one_action_per_step(bag, obs_counts, action_counts)
    rewards = _records(bag, msgs, tn.SACQ_REWARDS, "rewards", len(recorded), recorded)
    result = BagTrajectories(intentions=recorded)
    for ep in sorted({e for e, _ in rewards}):
        steps = sorted(s for e, s in rewards if e == ep)
        t = len(steps)
        last = rewards[(ep, steps[-1])][0]
        complete = (steps == list(range(t)) and (last["terminated"] or last["truncated"])
                    and all((ep, s) in obs for s in range(t + 1)))
        if not complete:
            result.dropped_partial += 1
            continue
        missing = [s for s in range(t) if (ep, s) not in actions]
        if missing:  # the recorder missed some actions (joined late): this episode cannot be used
            result.dropped_partial += 1
            result.missing_actions += len(missing)
            continue
        acts = np.array([actions[(ep, s)][1][0] for s in range(t)])
        if not np.array_equal(acts, np.round(acts)) or acts.min() < 0 or acts.max() >= N_ACTIONS:
            raise BagError(f"bag {bag}: episode {ep} has action indices outside 0..{N_ACTIONS - 1}")
        try:
            ints = np.array([intention_index(actions[(ep, s)][0]["intention"], recorded) for s in range(t)],
                            np.int64)
        except IntentionError as exc:
            raise BagError(f"bag {bag}: episode {ep}: {exc}") from exc
        dims = {obs[(ep, s)][1].size for s in range(t + 1)}
        if len(dims) != 1:
            raise BagError(f"bag {bag}: episode {ep} has observations of sizes {sorted(dims)}")
        flags = [rewards[(ep, s)][0] for s in range(t)]
        if any(f["terminated"] or f["truncated"] for f in flags[:-1]):
            raise BagError(f"bag {bag}: episode {ep} ends before its last step")
        result.trajectories.append(Trajectory(
            episode=ep,
            obs=np.stack([obs[(ep, s)][1] for s in range(t + 1)]).astype(np.float32),
            actions=acts.astype(np.int64),
            behaviour_probs=np.array([actions[(ep, s)][1][1] for s in range(t)]),
            intentions=ints,
            rewards=np.stack([rewards[(ep, s)][1] for s in range(t)]).astype(np.float32),
            terminated=np.array([f["terminated"] for f in flags]),
            truncated=np.array([f["truncated"] for f in flags]),
            seed=obs[(ep, 0)][0].get("seed"), stamp_ns=obs[(ep, 0)][0].get("stamp_ns"), bag=str(bag),
        ))
    return result


def _subset_acting(acting: np.ndarray, recorded: tuple[str, ...], wanted: tuple[str, ...]) -> np.ndarray:
    main = len(wanted) - 1
    return np.array([wanted.index(recorded[i]) if recorded[i] in wanted else main for i in acting], np.int64)


def retarget(trajectories: list[Trajectory], recorded: tuple[str, ...], wanted: tuple[str, ...],
             rewards_of: Any, obs_of: Any = None) -> list[Trajectory]:
    """Episodes recorded with the intentions ``recorded`` as episodes of a task with ``wanted``:
    ``rewards_of(rewards, next_obs)`` maps the recorded reward columns, with the observation
    after each step, to the task's (e.g. one shaft of the assembly, whose main reward is
    derived, or rewards read from the observation); ``obs_of`` (when given) maps the recorded
    observations to the task's (e.g. cues computed from them); a step's acting intention not
    among ``wanted`` counts as the task's main (an expert's episodes act for the whole task)."""
    out = []
    for t in trajectories:
        rewards = np.asarray(rewards_of(t.rewards, t.obs[1:]), np.float32)
        if rewards.shape != (len(t), len(wanted)):
            raise BagError(f"bag {t.bag}: episode {t.episode}: the task's rewards have shape {rewards.shape}, "
                           f"expected {(len(t), len(wanted))}")
        obs = t.obs if obs_of is None else np.asarray(obs_of(t.obs), np.float32)
        out.append(replace(t, obs=obs, rewards=rewards, intentions=_subset_acting(t.intentions, recorded, wanted)))
    return out


def merge_order(trajectories: list[Trajectory]) -> list[Trajectory]:
    """Episodes of many bags in one order that does not depend on the order the bags were
    read or given: by recorded reset seed, then first stamp, bag and episode number. Episodes
    of bags recorded before seeds were (no seed) follow, in the order given."""
    seeded = sorted((t for t in trajectories if t.seed is not None),
                    key=lambda t: (t.seed, t.stamp_ns if t.stamp_ns is not None else -1, t.bag, t.episode))
    return seeded + [t for t in trajectories if t.seed is None]


def read_many(bags: Sequence[str | Path], intentions: tuple[str, ...] | None = None,
              pool: Any = None) -> tuple[list[Trajectory], int]:
    """(every complete episode of ``bags`` in ``merge_order``, partial episodes dropped),
    each bag read as one job of ``pool`` (``skillgraph.scale.engines.job_pool``: processes or
    Ray workers, e.g. bags recorded on many robots) or here when None."""
    if pool is None:
        results = [read_trajectories(b, intentions) for b in bags]
    else:
        futures = [pool.submit(read_trajectories, str(b), intentions) for b in bags]
        results = [f.result() for f in futures]
    trajectories = [t for r in results for t in r.trajectories]
    return merge_order(trajectories), sum(r.dropped_partial for r in results)


def fill_trajectory_replay(bags: Iterable[str | Path], replay: TrajectoryReplay,
                           intentions: tuple[str, ...] | None = None) -> tuple[int, int]:
    """Add every complete episode of ``bags`` to a ``TrajectoryReplay``; (episodes, steps)."""
    episodes = steps = 0
    for bag in bags:
        for tr in read_trajectories(bag, intentions).trajectories:
            replay.add_trajectory(tr.obs[:-1], tr.actions, tr.behaviour_probs, tr.rewards, tr.intentions,
                                  tr.terminated, tr.truncated, tr.obs[1:])
            episodes += 1
            steps += len(tr)
    return episodes, steps
