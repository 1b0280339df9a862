"""Intention schedulers of SAC-X: which intention acts for the next ``xi`` steps.

* ``BoltzmannScheduler`` (SAC-Q): a table Q_S(T_{0:h-1}, T) of Monte-Carlo main-task
  returns for each history of scheduling choices; the next choice is drawn from
  P_S(T | T_{0:h-1}) = softmax_T(Q_S(T_{0:h-1}, T) / eta). After each episode, for every
  scheduling point h that was reached, Q_S(T_{0:h-1}, T_h) moves toward the discounted
  main-task return from h onward (the report's Eq. 4). The step size is a CONSTANT ``lr``,
  not 1/M: with 1/M (SAC-X Algorithm 3) the steps shrink as a history is visited, so the
  table stops moving long before the policies improve (the report, section 5.1).
* ``UniformScheduler`` (SAC-U): every intention, main included, with equal probability.
* ``FixedScheduler``: always one intention (the main one: the "main-only" agent).

All take histories and intentions by name or index (IntentionError otherwise), answer
``choose(history, rng) -> int``, ``probabilities(history) -> np.ndarray`` and
``update(intentions, main_rewards)``, and keep their state as plain JSON.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from skillgraph.errors import CheckpointError
from skillgraph.jsonfile import read_json
from skillgraph.rl.replay import NonFiniteError
from skillgraph.wire.intentions import (
    INTENTIONS,
    MAIN_INTENTION,
    IntentionError,
    check_intentions,
    intention_index,
)

SCHEDULER_FORMAT = "skillgraph-scheduler"


def segment_returns(main_rewards: Sequence[float] | np.ndarray, xi: int, gamma: float) -> np.ndarray:
    """R_M(T_{h:H}) for each scheduling point h reached by an episode of len(main_rewards) steps.

    The discounted main-task return from step h*xi to the episode's end, discounted from
    the start of segment h (the report's Eq. 4 counts gamma^t from the episode's start,
    which only scales every depth h by the constant gamma^{h xi}: a per-depth rescaling of
    eta; counting from the segment keeps one eta meaningful at every depth).
    """
    r = np.asarray(main_rewards, np.float64)
    if r.ndim != 1:
        raise ValueError(f"main_rewards must be 1-D (one per step), got shape {r.shape}")
    if not np.isfinite(r).all():
        raise NonFiniteError(f"main_rewards has NaN/inf at step {int(np.flatnonzero(~np.isfinite(r))[0])}")
    # Backward discounted sum: G_t = r_t + gamma G_{t+1}; R_h = G_{h xi}.
    g = np.zeros(len(r) + 1)
    for t in range(len(r) - 1, -1, -1):
        g[t] = r[t] + gamma * g[t + 1]
    n_points = -(-len(r) // xi)  # segments that started (ceil)
    return g[[h * xi for h in range(n_points)]]


class Scheduler:
    """Common interface; subclasses define ``probabilities``."""

    kind = "base"

    def __init__(self, intentions: Sequence[str] = INTENTIONS, xi: int = 40, horizon: int = 120) -> None:
        # Indices are shared with the env's reward vector and the agent's heads: the scene's order.
        intentions = check_intentions(intentions)
        if xi < 1 or horizon < 1:
            raise ValueError(f"xi and horizon must be >= 1, got xi={xi}, horizon={horizon}")
        self.intentions = tuple(intentions)
        self.k = len(self.intentions)
        self.xi = int(xi)
        self.horizon = int(horizon)
        self.n_points = -(-self.horizon // self.xi)  # H: scheduling points per episode

    def _indices(self, seq: Sequence[str | int], where: str) -> tuple[int, ...]:
        try:
            return tuple(intention_index(x, self.intentions) for x in seq)
        except IntentionError as exc:
            raise IntentionError(f"{where}: {exc}") from None

    def probabilities(self, history: Sequence[str | int]) -> np.ndarray:
        raise NotImplementedError

    def choose(self, history: Sequence[str | int], rng: np.random.Generator) -> int:
        """Index of the intention for the next ``xi`` steps given the choices so far."""
        p = self.probabilities(history)
        return int(min(np.searchsorted(np.cumsum(p), rng.random() * p.sum(), side="right"), self.k - 1))

    def update(self, intentions: Sequence[str | int], main_rewards: Sequence[float] | np.ndarray) -> None:
        """Learn from one finished episode (its scheduled intentions, its per-step main rewards)."""
        self._indices(intentions, "update: intentions")

    def state_dict(self) -> dict[str, Any]:
        return {"format": SCHEDULER_FORMAT, "kind": self.kind, "intentions": list(self.intentions),
                "xi": self.xi, "horizon": self.horizon}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if state.get("format") != SCHEDULER_FORMAT or state.get("kind") != self.kind:
            raise ValueError(f"scheduler state is {state.get('format')!r}/{state.get('kind')!r}, "
                             f"expected {SCHEDULER_FORMAT!r}/{self.kind!r}")
        if tuple(state.get("intentions", ())) != self.intentions:
            raise IntentionError(f"scheduler state has intentions {state.get('intentions')}, "
                                 f"expected {list(self.intentions)}")
        if state.get("xi") != self.xi or state.get("horizon") != self.horizon:
            raise ValueError(f"scheduler state has xi={state.get('xi')}, horizon={state.get('horizon')}; "
                             f"this scheduler has xi={self.xi}, horizon={self.horizon}")


class UniformScheduler(Scheduler):
    """SAC-U: each intention, main included, with probability 1/K at every point."""

    kind = "uniform"

    def probabilities(self, history: Sequence[str | int]) -> np.ndarray:
        self._indices(history, "probabilities: history")
        return np.full(self.k, 1.0 / self.k)


class FixedScheduler(Scheduler):
    """Always ``intention`` (default: the main task) — the main-only baseline."""

    kind = "fixed"

    def __init__(self, intention: str | int = MAIN_INTENTION, intentions: Sequence[str] = INTENTIONS, xi: int = 40,
                 horizon: int = 120) -> None:
        super().__init__(intentions, xi, horizon)
        self.intention = intention_index(intention, self.intentions)

    def probabilities(self, history: Sequence[str | int]) -> np.ndarray:
        self._indices(history, "probabilities: history")
        p = np.zeros(self.k)
        p[self.intention] = 1.0
        return p

    def choose(self, history: Sequence[str | int], rng: np.random.Generator) -> int:
        self._indices(history, "choose: history")
        return self.intention  # draws nothing: rng streams stay as without a scheduler

    def state_dict(self) -> dict[str, Any]:
        return {**super().state_dict(), "intention": self.intentions[self.intention]}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        super().load_state_dict(state)
        if intention_index(state.get("intention", ""), self.intentions) != self.intention:
            raise IntentionError(f"scheduler state fixes {state.get('intention')!r}, "
                                 f"this one {self.intentions[self.intention]!r}")


class BoltzmannScheduler(Scheduler):
    """SAC-Q: softmax over a table of Monte-Carlo main returns per scheduling history."""

    kind = "boltzmann"

    def __init__(self, intentions: Sequence[str] = INTENTIONS, xi: int = 40, horizon: int = 120, eta: float = 1.0,
                 lr: float = 0.1, gamma: float = 0.98) -> None:
        super().__init__(intentions, xi, horizon)
        if not (np.isfinite(eta) and eta > 0):
            raise ValueError(f"eta (scheduler temperature) must be > 0, got {eta}")
        if not 0 < lr <= 1:
            raise ValueError(f"scheduler lr must be in (0, 1], got {lr}")
        if not 0 <= gamma <= 1:
            raise ValueError(f"scheduler gamma must be in [0, 1], got {gamma}")
        self.eta = float(eta)
        self.lr = float(lr)
        self.gamma = float(gamma)
        self.table: dict[tuple[int, ...], np.ndarray] = {}  # history -> Q_S(history, .), 0 until visited
        self.visits: dict[tuple[int, ...], np.ndarray] = {}

    def values(self, history: Sequence[str | int]) -> np.ndarray:
        """Q_S(history, .): the estimated main return of each next choice (zeros if unseen)."""
        h = self._indices(history, "values: history")
        return self.table.get(h, np.zeros(self.k)).copy()

    def probabilities(self, history: Sequence[str | int]) -> np.ndarray:
        z = self.values(history) / self.eta
        z = np.exp(z - z.max())  # shift for overflow; the softmax is unchanged
        p: np.ndarray = z / z.sum()
        return p

    def update(self, intentions: Sequence[str | int], main_rewards: Sequence[float] | np.ndarray) -> None:
        seq = self._indices(intentions, "update: intentions")
        returns = segment_returns(main_rewards, self.xi, self.gamma)
        if len(seq) < len(returns):
            raise ValueError(f"update: {len(main_rewards)} steps with xi={self.xi} reach {len(returns)} scheduling "
                             f"points, but only {len(seq)} intentions were given")
        for h, ret in enumerate(returns):
            key = seq[:h]
            q = self.table.setdefault(key, np.zeros(self.k))
            q[seq[h]] += self.lr * (ret - q[seq[h]])  # constant step (the report's fix of 1/M)
            self.visits.setdefault(key, np.zeros(self.k, np.int64))[seq[h]] += 1

    def _key(self, history: tuple[int, ...]) -> str:
        return ",".join(self.intentions[i] for i in history)

    def state_dict(self) -> dict[str, Any]:
        return {**super().state_dict(), "eta": self.eta, "lr": self.lr, "gamma": self.gamma,
                "table": {self._key(h): q.tolist() for h, q in sorted(self.table.items())},
                "visits": {self._key(h): v.tolist() for h, v in sorted(self.visits.items())}}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        super().load_state_dict(state)
        table: dict[tuple[int, ...], np.ndarray] = {}
        visits: dict[tuple[int, ...], np.ndarray] = {}
        for name, store, dtype in (("table", table, np.float64), ("visits", visits, np.int64)):
            for key, row in state.get(name, {}).items():
                h = self._indices(key.split(",") if key else [], f"scheduler state {name} key {key!r}")
                arr = np.asarray(row, dtype)
                if arr.shape != (self.k,) or not np.isfinite(arr).all():
                    raise ValueError(f"scheduler state {name}[{key!r}] must be {self.k} finite numbers, got {row}")
                store[h] = arr
        self.eta, self.lr, self.gamma = float(state["eta"]), float(state["lr"]), float(state["gamma"])
        self.table, self.visits = table, visits


def make_scheduler(method: str, xi: int, horizon: int, eta: float = 1.0, lr: float = 0.1,
                   gamma: float = 0.98, intentions: Sequence[str] = INTENTIONS,
                   main: str = MAIN_INTENTION) -> Scheduler:
    """The scheduler of a SAC-X variant: "sac-q", "sac-u" or "main-only", over a scene's
    ``intentions`` (the stacking set by default) with its ``main`` task."""
    intentions = check_intentions(intentions, main)
    if method == "sac-q":
        return BoltzmannScheduler(intentions, xi=xi, horizon=horizon, eta=eta, lr=lr, gamma=gamma)
    if method == "sac-u":
        return UniformScheduler(intentions, xi=xi, horizon=horizon)
    if method == "main-only":
        return FixedScheduler(main, intentions, xi=xi, horizon=horizon)
    raise ValueError(f"unknown method {method!r}: expected sac-q, sac-u or main-only")


def scheduler_from_state(state: dict[str, Any]) -> Scheduler:
    """Rebuild a scheduler saved with ``state_dict`` (JSON), over the intentions it names."""
    kind = state.get("kind")
    common: dict[str, Any] = dict(intentions=check_intentions(state.get("intentions", ())), xi=int(state["xi"]),
                                  horizon=int(state["horizon"]))
    if kind == "boltzmann":
        s: Scheduler = BoltzmannScheduler(**common, eta=state["eta"], lr=state["lr"], gamma=state["gamma"])
    elif kind == "uniform":
        s = UniformScheduler(**common)
    elif kind == "fixed":
        s = FixedScheduler(state["intention"], **common)
    else:
        raise ValueError(f"unknown scheduler kind {kind!r}")
    s.load_state_dict(state)
    return s


def read_scheduler(path: str | Path) -> Scheduler:
    """The scheduler saved in ``path`` (a ``scheduler.json``); CheckpointError names the file."""
    state = read_json(path, "SAC-Q scheduler", CheckpointError)
    try:
        return scheduler_from_state(state)
    except (ValueError, KeyError, TypeError, AttributeError) as exc:  # AttributeError: not an object
        raise CheckpointError(f"SAC-Q scheduler {path}: {exc}") from exc
