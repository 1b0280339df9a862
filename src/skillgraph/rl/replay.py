"""A preallocated numpy replay buffer of transitions (obs, action, reward, next_obs, flags)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from skillgraph.errors import SkillgraphError


class NonFiniteError(SkillgraphError, ValueError):
    """NaN/inf where training needs finite numbers (an observation, a reward, a loss)."""


@dataclass
class Batch:
    obs: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    next_obs: np.ndarray
    terminated: np.ndarray  # bootstrapping stops only here: truncation is not termination
    truncated: np.ndarray


class ReplayBuffer:
    """Ring buffer of ``capacity`` transitions, float32 storage, allocated once."""

    def __init__(self, capacity: int, obs_dim: int, act_dim: int) -> None:
        if capacity < 1 or obs_dim < 1 or act_dim < 1:
            raise ValueError(f"capacity, obs_dim, act_dim must be >= 1, got {capacity}, {obs_dim}, {act_dim}")
        self.capacity = int(capacity)
        self.obs = np.zeros((capacity, obs_dim), np.float32)
        self.actions = np.zeros((capacity, act_dim), np.float32)
        self.rewards = np.zeros(capacity, np.float32)
        self.next_obs = np.zeros((capacity, obs_dim), np.float32)
        self.terminated = np.zeros(capacity, bool)
        self.truncated = np.zeros(capacity, bool)
        self.pos = 0
        self.size = 0

    def __len__(self) -> int:
        return self.size

    def add(self, obs: npt.ArrayLike, action: npt.ArrayLike, reward: float, next_obs: npt.ArrayLike,
            terminated: bool, truncated: bool) -> None:
        """Append one transition; NonFiniteError (nothing stored) on NaN/inf."""
        obs = np.asarray(obs, np.float32)
        next_obs = np.asarray(next_obs, np.float32)
        action = np.asarray(action, np.float32)
        if not (np.isfinite(obs).all() and np.isfinite(next_obs).all() and np.isfinite(action).all()
                and np.isfinite(reward)):
            raise NonFiniteError(f"transition {self.pos} has NaN/inf (obs, action, reward or next_obs)")
        i = self.pos
        self.obs[i] = obs
        self.actions[i] = action
        self.rewards[i] = reward
        self.next_obs[i] = next_obs
        self.terminated[i] = terminated
        self.truncated[i] = truncated
        self.pos = (i + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def sample(self, batch_size: int, rng: np.random.Generator) -> Batch:
        if self.size == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        idx = rng.integers(0, self.size, size=batch_size)
        return Batch(self.obs[idx], self.actions[idx], self.rewards[idx], self.next_obs[idx],
                     self.terminated[idx], self.truncated[idx])

    def contents(self) -> Batch:
        """Every stored transition, oldest first (for comparing buffers)."""
        order = (np.arange(self.size) if self.size < self.capacity
                 else (np.arange(self.capacity) + self.pos) % self.capacity)
        return Batch(self.obs[order], self.actions[order], self.rewards[order], self.next_obs[order],
                     self.terminated[order], self.truncated[order])
