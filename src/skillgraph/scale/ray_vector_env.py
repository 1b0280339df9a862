"""A gymnasium vector env whose sub-envs live in Ray actors: ``AsyncVectorEnv`` on a cluster.

SSP (SAC-N-GMM) decides from the gripper image in one batched forward pass per step, so its
learner keeps the policy and the workers only simulate: each actor owns one env and runs its
macro-steps, this process sends every worker its action at once (``step_async``), learns
while they simulate, and collects the results (``step_wait``). The batching, autoreset and
info merging are gymnasium's own ``SyncVectorEnv`` code over proxies of the remote envs, so
the observations, rewards and infos equal ``AsyncVectorEnv``'s for the same seeds, array for
array (tested). A step that ends an episode is reset in the same remote call (autoreset
``SAME_STEP``: the reset uses the env's own generator, no seed, as gymnasium does).

Ray is started here for the vector env (``workers`` CPUs) or joined at ``address`` and shut
down by ``close()`` when it was started here. An actor that dies is replaced by a new one
with a fresh env; the step it lost comes back truncated with ``info["worker_restarted"]``, so
the trainer drops that episode (counted in ``restarts``). The fresh env is not seeded: the
run goes on, but no longer equals one without the crash.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Sequence
from types import ModuleType
from typing import TYPE_CHECKING, Any, cast

import numpy as np
from gymnasium import Env
from gymnasium.vector import AutoresetMode, SyncVectorEnv
from gymnasium.vector.utils import iterate

from skillgraph.scale.engines import ray_runtime

if TYPE_CHECKING:
    from ray import ObjectRef

__all__ = ["RayVectorEnv"]

# What an env's step and reset return: (obs, reward, terminated, truncated, info) and (obs, info).
_StepResult = tuple[Any, Any, Any, Any, dict[str, Any]]
_ResetResult = tuple[Any, dict[str, Any]]
# What the actor's step returns: the step, and the reset that followed it (SAME_STEP) or None.
_HostStep = tuple[_StepResult, _ResetResult | None]


class _EnvHost:
    """The actor's side: one env."""

    def __init__(self, env_fn: Callable[[], Any]) -> None:
        self.env = env_fn()

    def spaces(self) -> tuple[Any, Any, dict[str, Any], Any]:
        return self.env.observation_space, self.env.action_space, dict(self.env.metadata), self.env.render_mode

    def reset(self, seed: int | None, options: dict[str, Any] | None) -> _ResetResult:
        obs_info: _ResetResult = self.env.reset(seed=seed, options=options)
        return obs_info

    def step(self, action: Any, autoreset: bool) -> _HostStep:
        out: _StepResult = self.env.step(action)
        # SAME_STEP autoreset in the same call: the vector env will ask for the reset next.
        reset = self.env.reset() if autoreset and (out[2] or out[3]) else None
        return out, reset

    def close(self) -> None:
        self.env.close()


class _RemoteEnv:
    """What ``SyncVectorEnv`` sees of one actor: an env whose step may already be under way."""

    def __init__(self, ray: ModuleType, actor: Any, autoreset: bool) -> None:
        self._ray, self._actor, self._autoreset = ray, actor, autoreset
        self.observation_space, self.action_space, self.metadata, self.render_mode = ray.get(actor.spaces.remote())
        self._pending: ObjectRef[_HostStep] | None = None
        self._arrived: _HostStep | None = None  # the result of the pending step, fetched with the others
        self._reset_ready: _ResetResult | None = None

    def send(self, action: Any) -> None:
        self._pending = self._actor.step.remote(action, self._autoreset)

    def step(self, action: Any) -> _StepResult:
        ref, self._pending = self._pending, None
        if self._arrived is not None:  # fetched by step_wait with the other workers' results
            got, self._arrived = self._arrived, None
        else:  # stepped without step_async: run it now
            got = self._ray.get(ref if ref is not None else self._actor.step.remote(action, self._autoreset))
        out, self._reset_ready = got
        return out

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None) -> _ResetResult:
        if seed is None and options is None and self._reset_ready is not None:
            ready, self._reset_ready = self._reset_ready, None
            return ready
        self._reset_ready = None
        fetched: _ResetResult = self._ray.get(self._actor.reset.remote(seed, options))
        return fetched

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self._ray.get(self._actor.close.remote(), timeout=10)


class RayVectorEnv(SyncVectorEnv):
    """``len(env_fns)`` envs, one per Ray actor (1 CPU each), stepped in parallel."""

    def __init__(self, env_fns: Sequence[Callable[[], Any]], address: str | None = None,
                 autoreset_mode: AutoresetMode = AutoresetMode.SAME_STEP, connect_timeout_s: float = 30.0) -> None:
        self._runtime = contextlib.ExitStack()
        ray = self._runtime.enter_context(ray_runtime(len(env_fns), address, connect_timeout_s))
        try:
            host = ray.remote(num_cpus=1)(_EnvHost)
            self._host, self._env_fns = host, list(env_fns)
            self.restarts = 0  # actors replaced after they died
            actors = [host.remote(fn) for fn in env_fns]
            same_step = AutoresetMode(autoreset_mode) == AutoresetMode.SAME_STEP
            proxies = [_RemoteEnv(ray, a, same_step) for a in actors]
            # The proxies stand in for envs: duck-typed, they have what SyncVectorEnv uses of an Env.
            factories = [cast("Callable[[], Env[Any, Any]]", lambda p=p: p) for p in proxies]
            super().__init__(factories, autoreset_mode=autoreset_mode)
            self._ray = ray
        except BaseException:
            self._runtime.close()
            raise
        self._actions: np.ndarray | None = None

    @property
    def _proxies(self) -> list[_RemoteEnv]:
        """``envs``, as what they are: SyncVectorEnv types them as Env."""
        return cast("list[_RemoteEnv]", self.envs)

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions
        for env, action in zip(self._proxies, iterate(self.action_space, actions), strict=True):
            env.send(action)

    def step_wait(self, **kwargs: Any) -> tuple[Any, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        if self._actions is None:
            raise RuntimeError("step_wait without step_async")
        actions, self._actions = self._actions, None
        # One wait for all the workers' results, not one round trip per worker.
        try:
            results = self._ray.get([env._pending for env in self._proxies])
        except self._ray.exceptions.RayActorError:
            results = [self._result_or_restart(i) for i in range(self.num_envs)]
        for env, got in zip(self._proxies, results, strict=True):
            env._arrived = got
        return self.step(actions)

    def _result_or_restart(self, i: int) -> _HostStep:
        """Env i's step, or -- its actor died -- a new actor with a fresh env whose reset ends
        the lost episode as truncated, marked ``worker_restarted`` in its info: the learner
        drops that step instead of storing a transition that never happened."""
        env = self._proxies[i]
        try:
            got: _HostStep = self._ray.get(env._pending)
            return got
        except self._ray.exceptions.RayActorError:
            fresh = _RemoteEnv(self._ray, self._host.remote(self._env_fns[i]), env._autoreset)
            self._proxies[i] = fresh
            self.restarts += 1
            obs, info = fresh.reset()
            return (obs, 0.0, False, True, {"worker_restarted": True}), (obs, info)

    def kill_actor(self, i: int = 0) -> None:
        """Kill env i's actor (for tests of the restart path)."""
        self._ray.kill(self._proxies[i]._actor, no_restart=True)

    def close_extras(self, **kwargs: Any) -> None:
        try:
            for env in self.envs:
                env.close()
        finally:
            self._runtime.close()
