"""The SAC-Q scenes by name, for the graph's bridge and actor nodes and the launcher.

``stack`` (``skillgraph/Stack-v0``): the green cube on the red one, 5 intentions, 120 actions.
``assembly`` (``skillgraph/Assembly-v0``): three spacers and three gears on their shafts,
19 intentions, 300 actions. Both share the eight discrete actions and the flat state
observation layout of their env module; each has a scripted expert.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from skillgraph.errors import SkillgraphError


class SceneError(SkillgraphError, ValueError):
    """A SAC-Q scene name that does not exist, or an expert option it does not have."""


@dataclass(frozen=True)
class SacqScene:
    name: str
    env_id: str
    noun: str  # what success is called in a run's log: "stacked", "assembled"
    make_env: Callable[..., Any]
    make_expert: Callable[..., Any]  # (**options) -> object with act(obs) -> int
    state_size: Callable[[], int]
    intentions: Callable[[], tuple[str, ...]]


def _stack_env(max_steps: int | None = None, **kw):
    from sim_bridge.stacking.env import StackEnv

    horizon: dict[str, Any] = {} if max_steps is None else {"max_steps": max_steps}
    return StackEnv(**horizon, **kw)


def _stack_expert(order: str = ""):
    from sim_bridge.stacking.expert import StackExpert

    if order:
        raise SceneError(f"the stacking expert has no order (got {order!r}): it stacks green on red")
    return StackExpert()  # StackEnv's default cell and box sizes


def _stack_size() -> int:
    from sim_bridge.stacking.env import STATE_SIZE

    return STATE_SIZE


def _stack_intentions() -> tuple[str, ...]:
    from skillgraph.wire.intentions import INTENTIONS

    return INTENTIONS


def _assembly_env(max_steps: int | None = None, **kw):
    from sim_bridge.assembly.env import AssemblyEnv

    horizon: dict[str, Any] = {} if max_steps is None else {"max_steps": max_steps}
    return AssemblyEnv(**horizon, **kw)


def _assembly_expert(order: str = ""):
    from sim_bridge.assembly.expert import ORDERS, AssemblyExpert

    if order and order not in ORDERS:
        raise SceneError(f"unknown assembly order {order!r}: expected one of {', '.join(sorted(ORDERS))}")
    return AssemblyExpert(ORDERS[order or "forward"])


def _assembly_size() -> int:
    from sim_bridge.assembly.env import STATE_SIZE

    return STATE_SIZE


def _assembly_intentions() -> tuple[str, ...]:
    from sim_bridge.assembly.rewards import INTENTIONS

    return INTENTIONS


SCENES: dict[str, SacqScene] = {
    "stack": SacqScene("stack", "skillgraph/Stack-v0", "stacked", _stack_env, _stack_expert, _stack_size,
                       _stack_intentions),
    "assembly": SacqScene("assembly", "skillgraph/Assembly-v0", "assembled", _assembly_env, _assembly_expert,
                          _assembly_size, _assembly_intentions),
}


def _env_kwargs(env_id: str) -> dict[str, Any]:
    import gymnasium

    import sim_bridge.envs  # noqa: F401 - registers the ids

    try:
        return dict(gymnasium.spec(env_id).kwargs)
    except gymnasium.error.Error:
        return {}


def _cue_appender(name: str, env_kwargs: dict[str, Any]) -> tuple[int, Callable[[Any], Any]] | None:
    """(how many cues, state -> state with them) of scene ``name`` as an env made with
    ``env_kwargs`` appends them."""
    if name == "assembly":
        from sim_bridge.assembly.observation import PREDICATE_SIZE, SEAT_CUE_SIZE, with_predicates
        from sim_bridge.assembly.rewards import AssemblyRewardConfig

        assembly_cfg, seats = AssemblyRewardConfig(), bool(env_kwargs.get("seat_cues", False))
        return PREDICATE_SIZE + (SEAT_CUE_SIZE if seats else 0), lambda obs: with_predicates(obs, assembly_cfg, seats)
    if name == "stack":
        from sim_bridge.stacking.observation import CUE_SIZE, with_cues
        from sim_bridge.stacking.rewards import StackRewardConfig

        stack_cfg = StackRewardConfig()
        return CUE_SIZE, lambda obs: with_cues(obs, stack_cfg)
    return None


def scene(name: str) -> SacqScene:
    """The scene called ``name``; SceneError naming the known ones otherwise."""
    try:
        return SCENES[name]
    except KeyError:
        raise SceneError(f"unknown SAC-Q scene {name!r}: expected one of {', '.join(SCENES)}") from None


def agent_observation(name: str, obs_dim: int, env_id: str | None) -> Callable[[Any], Any]:
    """What turns scene ``name``'s state observation (what its bridge publishes) into the input
    of an agent taking ``obs_dim`` floats trained on ``env_id``: the observation itself, or
    with the scene's 0/1 cues appended for an agent of a ``...Cues`` id (computed as that
    env computes them). SceneError when the agent takes neither."""
    sc = scene(name)
    size = sc.state_size()
    if obs_dim == size:
        return lambda obs: obs
    env_kwargs = _env_kwargs(env_id) if env_id else {}
    if env_kwargs.get("predicates", False):
        appended = _cue_appender(name, env_kwargs)
        if appended is not None and obs_dim == size + appended[0]:
            return appended[1]
    raise SceneError(f"the agent takes {obs_dim} observation values (trained on {env_id or 'an unnamed env'}), "
                     f"but the {name} scene publishes {size}")
