"""A preallocated numpy replay of whole trajectories, sampled as fixed-length windows for Retrace.

Per step: obs, action, the behaviour probability b(a|s) of the action taken (REQUIRED:
Retrace weighs every step after the first by min(1, pi/b), so data without b — e.g. a bag
recorded by a controller that did not log it — cannot train this critic), the reward of
every intention, the intention that acted, terminated/truncated flags and next obs.

Storage is a ring of ``capacity`` steps allocated once. Each trajectory gets an id; a
window of ``n_steps`` from a uniformly drawn start step keeps the steps that follow it in
the same trajectory (``mask``), so windows never cross an episode's end (a window that
starts near the end is shorter), nor into a trajectory that overwrote the ring.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from skillgraph.errors import SkillgraphError
from skillgraph.rl.replay import NonFiniteError
from skillgraph.wire.intentions import IntentionError


class BehaviourProbabilityError(SkillgraphError, ValueError):
    """A trajectory without usable behaviour probabilities b(a|s) (missing, <= 0 or > 1)."""


# b(a|s) above this: the recorded action was an epsilon-soft expert's own choice (for any
# epsilon <= 1/2 its action has b > 1/2, a uniform draw b = epsilon / n).
EXPERT_PROBABILITY_MIN = 0.5


@dataclass
class WindowBatch:
    """``batch`` windows of ``n_steps``: arrays shaped (B, N, ...); ``mask`` marks real steps."""

    obs: np.ndarray             # (B, N, obs_dim) float32
    actions: np.ndarray         # (B, N) int64
    behaviour_probs: np.ndarray  # (B, N) float32, b(a_j|s_j); 1 where masked
    rewards: np.ndarray         # (B, N, K) float32; 0 where masked
    intentions: np.ndarray      # (B, N) int64, the intention that acted
    terminated: np.ndarray      # (B, N) bool: bootstrapping stops here
    truncated: np.ndarray       # (B, N) bool: the episode ended here without termination
    next_obs: np.ndarray        # (B, N, obs_dim) float32
    mask: np.ndarray            # (B, N) bool: step j belongs to the window's trajectory


def concat_batches(a: WindowBatch, b: WindowBatch) -> WindowBatch:
    """The windows of ``a`` then those of ``b`` (same ``n_steps``): one batch from two replays."""
    if a.obs.shape[1:] != b.obs.shape[1:]:
        raise ValueError(f"windows of different shapes: {a.obs.shape[1:]} and {b.obs.shape[1:]}")
    return WindowBatch(**{f: np.concatenate([getattr(a, f), getattr(b, f)]) for f in WindowBatch.__dataclass_fields__})


class TrajectoryReplay:
    """Ring buffer of steps grouped in trajectories; ``sample`` returns ``WindowBatch``."""

    def __init__(self, capacity: int, obs_dim: int, n_intentions: int, n_actions: int) -> None:
        if min(capacity, obs_dim, n_intentions, n_actions) < 1:
            raise ValueError(f"capacity, obs_dim, n_intentions, n_actions must be >= 1, got {capacity}, "
                             f"{obs_dim}, {n_intentions}, {n_actions}")
        self.capacity = int(capacity)
        self.obs_dim = int(obs_dim)
        self.n_intentions = int(n_intentions)
        self.n_actions = int(n_actions)
        c = self.capacity
        self.obs = np.zeros((c, obs_dim), np.float32)
        self.next_obs = np.zeros((c, obs_dim), np.float32)
        self.actions = np.zeros(c, np.int64)
        self.behaviour_probs = np.ones(c, np.float32)
        self.rewards = np.zeros((c, n_intentions), np.float32)
        self.intentions = np.zeros(c, np.int64)
        self.terminated = np.zeros(c, bool)
        self.truncated = np.zeros(c, bool)
        self.traj_id = np.full(c, -1, np.int64)  # -1: never written
        self.pos = 0
        self.size = 0
        self.trajectories = 0

    def __len__(self) -> int:
        return self.size

    def add_trajectory(self, obs: npt.ArrayLike, actions: npt.ArrayLike, behaviour_probs: npt.ArrayLike | None,
                       rewards: npt.ArrayLike, intentions: npt.ArrayLike, terminated: npt.ArrayLike,
                       truncated: npt.ArrayLike, next_obs: npt.ArrayLike) -> None:
        """Store one trajectory of T steps (arrays with T rows). Validates everything first:
        on any error (BehaviourProbabilityError, NonFiniteError, ValueError) nothing is stored."""
        if behaviour_probs is None:
            raise BehaviourProbabilityError(
                "trajectory has no behaviour probabilities b(a|s): Retrace needs the probability of each taken "
                "action under the policy that acted; data recorded without it cannot train SAC-Q")
        obs = np.asarray(obs, np.float32)
        next_obs = np.asarray(next_obs, np.float32)
        t = len(obs)
        if t == 0:
            raise ValueError("empty trajectory")
        if t > self.capacity:
            raise ValueError(f"trajectory of {t} steps does not fit a replay of capacity {self.capacity}")
        fields = {
            "obs": (obs, (t, self.obs_dim)),
            "next_obs": (next_obs, (t, self.obs_dim)),
            "actions": (np.asarray(actions), (t,)),
            "behaviour_probs": (np.asarray(behaviour_probs, np.float64), (t,)),
            "rewards": (np.asarray(rewards, np.float64), (t, self.n_intentions)),
            "intentions": (np.asarray(intentions), (t,)),
            "terminated": (np.asarray(terminated), (t,)),
            "truncated": (np.asarray(truncated), (t,)),
        }
        for name, (arr, shape) in fields.items():
            if arr.shape != shape:
                raise ValueError(f"trajectory field {name} has shape {arr.shape}, expected {shape}")
            if arr.dtype.kind == "f" and not np.isfinite(arr).all():
                bad = int(np.flatnonzero(~np.isfinite(arr).reshape(t, -1).all(axis=1))[0])
                raise NonFiniteError(f"trajectory field {name} has NaN/inf at step {bad}")
        b = fields["behaviour_probs"][0]
        if not ((b > 0) & (b <= 1 + 1e-6)).all():
            bad = int(np.flatnonzero(~((b > 0) & (b <= 1 + 1e-6)))[0])
            raise BehaviourProbabilityError(f"behaviour probability at step {bad} is {b[bad]}: must be in (0, 1] "
                                            f"(the probability of the action that was taken)")
        acts = fields["actions"][0]
        if acts.dtype.kind not in "iu" and not np.array_equal(acts, np.round(acts)):
            raise IntentionError("trajectory actions must be integer indices")
        acts = acts.astype(np.int64)
        if acts.min() < 0 or acts.max() >= self.n_actions:
            raise IntentionError(f"trajectory actions must be in 0..{self.n_actions - 1}, "
                                 f"got {acts.min()}..{acts.max()}")
        ints = fields["intentions"][0].astype(np.int64)
        if ints.min() < 0 or ints.max() >= self.n_intentions:
            raise IntentionError(f"trajectory intentions must be in 0..{self.n_intentions - 1}, "
                                 f"got {ints.min()}..{ints.max()}")
        term = fields["terminated"][0].astype(bool)
        trunc = fields["truncated"][0].astype(bool)
        if (term[:-1] | trunc[:-1]).any():
            bad = int(np.flatnonzero(term[:-1] | trunc[:-1])[0])
            raise ValueError(f"trajectory ends (terminated/truncated) at step {bad} of {t}: add one episode "
                             f"per call")
        # The agent reads s_{j+1} of a window from obs[j+1] (one network pass over N+1
        # states): a trajectory must be contiguous, each step starting where the last ended.
        gap = np.abs(next_obs[:-1] - obs[1:]).max(axis=1) if t > 1 else np.zeros(0)
        if (gap > 1e-5 * (1.0 + np.abs(obs[1:]).max(axis=1))).any():
            bad = int(np.flatnonzero(gap > 1e-5 * (1.0 + np.abs(obs[1:]).max(axis=1)))[0])
            raise ValueError(f"trajectory is not contiguous: next_obs of step {bad} differs from obs of step "
                             f"{bad + 1} by {gap[bad]:.3g} (a dropped or reordered step?)")
        idx = (self.pos + np.arange(t)) % self.capacity
        self.obs[idx] = obs
        self.next_obs[idx] = next_obs
        self.actions[idx] = acts
        self.behaviour_probs[idx] = b
        self.rewards[idx] = fields["rewards"][0]
        self.intentions[idx] = ints
        self.terminated[idx] = term
        self.truncated[idx] = trunc
        self.traj_id[idx] = self.trajectories
        self.trajectories += 1
        self.pos = int((self.pos + t) % self.capacity)
        self.size = min(self.size + t, self.capacity)

    _ARRAYS = ("obs", "next_obs", "actions", "behaviour_probs", "rewards", "intentions", "terminated", "truncated",
               "traj_id")

    def save(self, path: str | Path) -> None:
        """Write the replay to ``path`` (NPZ, written aside then renamed): what :meth:`load` restores."""
        path = Path(path)
        tmp = path.with_name(path.name + ".tmp")
        with open(tmp, "wb") as f:
            np.savez(f, capacity=self.capacity, pos=self.pos, size=self.size, trajectories=self.trajectories,
                     shape=np.array([self.obs_dim, self.n_intentions, self.n_actions]),
                     **{name: getattr(self, name) for name in self._ARRAYS})
        os.replace(tmp, path)

    @classmethod
    def load(cls, path: str | Path) -> TrajectoryReplay:
        """A replay written by :meth:`save` (no pickle); SkillgraphError naming the file otherwise."""
        try:
            with np.load(path, allow_pickle=False) as z:
                obs_dim, k, n_actions = (int(v) for v in z["shape"])
                replay = cls(int(z["capacity"]), obs_dim, k, n_actions)
                for name in cls._ARRAYS:
                    value = z[name]
                    if value.shape != getattr(replay, name).shape:
                        raise ValueError(f"{name} has shape {value.shape}, expected {getattr(replay, name).shape}")
                    setattr(replay, name, value.astype(getattr(replay, name).dtype, copy=False))
                replay.pos, replay.size, replay.trajectories = int(z["pos"]), int(z["size"]), int(z["trajectories"])
        except (OSError, KeyError, ValueError) as exc:
            raise SkillgraphError(f"replay file {path}: cannot be read ({exc})") from exc
        return replay

    def grown(self, capacity: int) -> TrajectoryReplay:
        """This replay with room for ``capacity`` steps (a resumed run with a larger budget); itself
        when it is large enough already or has wrapped (its order is then the ring's)."""
        if capacity <= self.capacity or self.size == self.capacity:
            return self
        bigger = TrajectoryReplay(capacity, self.obs_dim, self.n_intentions, self.n_actions)
        for name in self._ARRAYS:
            getattr(bigger, name)[: self.size] = getattr(self, name)[: self.size]
        bigger.pos, bigger.size, bigger.trajectories = self.pos, self.size, self.trajectories
        return bigger

    def sample(self, batch: int, n_steps: int, rng: np.random.Generator) -> WindowBatch:
        """``batch`` windows of up to ``n_steps`` consecutive steps of one trajectory each."""
        if self.size == 0:
            raise ValueError("cannot sample from an empty trajectory replay")
        if batch < 1 or n_steps < 1:
            raise ValueError(f"batch and n_steps must be >= 1, got {batch}, {n_steps}")
        start = rng.integers(0, self.size, size=batch)  # slots 0..size-1 are the written ones
        idx = (start[:, None] + np.arange(n_steps)[None, :]) % self.capacity
        ids = self.traj_id[idx]
        # Steps of the start's trajectory only: contiguous in the ring, so equality suffices;
        # the cumulative product also stops a window at the first foreign step.
        mask = np.cumprod(ids == ids[:, :1], axis=1).astype(bool)
        rewards = self.rewards[idx]
        rewards[~mask] = 0.0
        b = self.behaviour_probs[idx]
        b[~mask] = 1.0
        return WindowBatch(obs=self.obs[idx], actions=self.actions[idx], behaviour_probs=b, rewards=rewards,
                           intentions=self.intentions[idx], terminated=self.terminated[idx] & mask,
                           truncated=self.truncated[idx] & mask, next_obs=self.next_obs[idx], mask=mask)
