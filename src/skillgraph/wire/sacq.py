"""The SAC-Q records on the wire: how a ``/sacq/*`` record is read, typed or from an older bag.

Each topic carries a typed message of the project's interface package
(``msgs_py/interfaces/skillgraph_interfaces/msg``); every one holds ``stamp`` (a
``builtin_interfaces/Time``), ``episode`` and ``step``, so a bag alone rebuilds the
trajectories exactly (``skillgraph.sacq.bag``)::

    /sacq/observation  SacqObservation  seed (the episode's reset seed, -1: unknown), state
    /sacq/intention    SacqIntention    name (the chosen intention), probabilities (the scheduler's)
    /sacq/action       SacqAction       intention (whose policy acted), index, probability b(a|s)
    /sacq/rewards      SacqRewards      intentions (the scene's, in order), rewards (one each),
                                        terminated, truncated

``step`` T of an action or a reward is the step it was taken in (observation T ->
action T -> rewards T, observation T+1). ``stamp`` is the simulated time of the record (an
observation's and its intention's and action's: the time of that state; rewards: the time
after the step), so the records line up with ``/clock`` and each other in a bag viewer.
The seed lets bags recorded on many robots merge by it (``skillgraph.sacq.bag.read_many``).

:func:`parse_record` reads any form of a record -- rclpy's message, the dataclass rosbags
deserialises (same field names), or the legacy record below -- into one ``(values, data)``
pair, telling them apart by their fields (the core imports no ROS package): ``values``
holds ``episode``, ``step``, ``seed`` (None when unknown), ``stamp_ns`` and the kind's
names and flags; ``data`` is a float64 array (the state, the probabilities, ``[index,
b(a|s)]``, the rewards). ``msgs_py.sacq_msgs`` builds the typed messages.

Legacy bags (the shipped ``recordings/demos_*``) carry ``std_msgs/Float64MultiArray``
records with ONE layout dimension whose label is ``kind;key=value;...`` and whose size is
the data length; they read the same way::

    /sacq/observation  observation;episode=E;step=T                data = state
    /sacq/intention    intention;name=lift;episode=E;step=T         data = the scheduler's probabilities
    /sacq/action       action;intention=lift;episode=E;step=T       data = [action index, b(a|s)]
    /sacq/rewards      rewards;intentions=reach,move,lift,hover,stack;episode=E;step=T;terminated=false;truncated=false
                                                                     data = one reward per intention

An observation label may carry ``;seed=S``, and every label may end in ``;stamp_ns=N``;
either is None when absent. :func:`make_label` writes such labels (tests, tools that
rebuild a legacy bag).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from skillgraph.errors import SkillgraphError
from skillgraph.wire.intentions import INTENTIONS

if TYPE_CHECKING:
    import numpy as np
    import numpy.typing as npt


class RecordError(SkillgraphError, ValueError):
    """A ``/sacq/*`` record that is malformed (wrong kind, size, names, NaN, bad label); says what and where."""


# The fields that tell the typed records apart (besides stamp, episode, step, which all have).
TYPED_FIELDS: dict[str, tuple[str, ...]] = {
    "observation": ("seed", "state"),
    "intention": ("name", "probabilities"),
    "action": ("intention", "index", "probability"),
    "rewards": ("intentions", "rewards", "terminated", "truncated"),
}
TYPE_NAMES = {"observation": "SacqObservation", "intention": "SacqIntention", "action": "SacqAction",
              "rewards": "SacqRewards"}
UNKNOWN_SEED = -1  # a typed observation's seed when the episode's is not known
_NS_PER_S = 1_000_000_000

# The keys of each kind of legacy label, in label order.
KINDS: dict[str, tuple[str, ...]] = {
    "observation": ("episode", "step"),
    "intention": ("name", "episode", "step"),
    "action": ("intention", "episode", "step"),
    "rewards": ("intentions", "episode", "step", "terminated", "truncated"),
}
INT_KEYS = ("episode", "step")
SEED_KEY = "seed"  # optional, observations only: the episode's reset seed, before stamp_ns
STAMP_KEY = "stamp_ns"  # optional, always last
FLAG_KEYS = ("terminated", "truncated")


def make_label(kind: str, stamp_ns: int | None = None, seed: int | None = None, **values: object) -> str:
    """``kind;key=value;...`` with the keys of ``KINDS[kind]`` in order (bools as true/false),
    then ``seed`` (observations: the episode's reset seed) and ``stamp_ns`` when given."""
    keys = KINDS[kind]
    if set(values) != set(keys):
        raise RecordError(f"{kind} label needs keys {keys}, got {sorted(values)}")
    parts = [kind]
    for k in keys:
        v = values[k]
        text = str(v).lower() if isinstance(v, bool) else str(v)
        if ";" in text or "=" in text:
            raise RecordError(f"{kind} label value {k}={text!r} may not contain ';' or '='")
        parts.append(f"{k}={text}")
    if seed is not None:
        if kind != "observation" or int(seed) < 0:
            raise RecordError(f"{kind} label: a seed (>= 0) goes on observation records only, got {seed}")
        parts.append(f"{SEED_KEY}={int(seed)}")
    if stamp_ns is not None:
        if int(stamp_ns) < 0:
            raise RecordError(f"{kind} label stamp_ns must be >= 0, got {stamp_ns}")
        parts.append(f"{STAMP_KEY}={int(stamp_ns)}")
    return ";".join(parts)


def parse_label(label: str, kind: str, intentions: Sequence[str] | None = INTENTIONS) -> dict[str, object]:
    """The values of a ``kind`` label (episode/step as int, flags as bool); RecordError otherwise.
    A rewards label must name exactly ``intentions`` (the stacking set by default; None
    accepts any scene's set, e.g. to learn which one a bag holds)."""
    parts = label.split(";")
    if parts[0] != kind:
        raise RecordError(f"label {label!r} is not a {kind} record")
    try:
        kv = dict(p.split("=", 1) for p in parts[1:])
    except ValueError:
        raise RecordError(f"{kind} label {label!r} has a part without '='") from None
    keys = KINDS[kind]
    allowed = [keys, (*keys, STAMP_KEY)]
    if kind == "observation":
        allowed += [(*keys, SEED_KEY), (*keys, SEED_KEY, STAMP_KEY)]
    if tuple(kv) not in allowed:
        extra = f"{SEED_KEY}, {STAMP_KEY}" if kind == "observation" else STAMP_KEY
        raise RecordError(f"{kind} label {label!r} has keys {tuple(kv)}, expected {keys} (+ {extra})")
    out: dict[str, object] = dict(kv)
    # Optional keys are None when absent; every integer key is a count or a time: >= 0.
    for k in (*INT_KEYS, SEED_KEY, STAMP_KEY):
        if k not in kv:
            out[k] = None
            continue
        try:
            value = int(kv[k])
        except ValueError:
            raise RecordError(f"{kind} label {label!r}: {k}={kv[k]!r} is not an integer") from None
        out[k] = value
        if value < 0:
            raise RecordError(f"{kind} label {label!r}: {k} must be >= 0")
    for k in FLAG_KEYS:
        if k in kv:
            if kv[k] not in ("true", "false"):
                raise RecordError(f"{kind} label {label!r}: {k}={kv[k]!r} is not true/false")
            out[k] = kv[k] == "true"
    if kind == "rewards" and intentions is not None and tuple(kv["intentions"].split(",")) != tuple(intentions):
        raise RecordError(f"rewards label {label!r}: intentions must be {','.join(intentions)}")
    return out


def rewards_label(episode: int, step: int, terminated: bool, truncated: bool,
                  intentions: Sequence[str] = INTENTIONS, stamp_ns: int | None = None) -> str:
    return make_label("rewards", stamp_ns, intentions=",".join(intentions), episode=episode, step=step,
                      terminated=bool(terminated), truncated=bool(truncated))


def _typed_kind(msg: Any) -> str | None:
    """The kind of a typed record by its fields, None when it is no SAC-Q record."""
    if not all(hasattr(msg, f) for f in ("stamp", "episode", "step")):
        return None
    kinds = [k for k, fields in TYPED_FIELDS.items() if all(hasattr(msg, f) for f in fields)]
    return kinds[0] if len(kinds) == 1 else None


def _stamp_ns(stamp: Any, where: str) -> int:
    sec, nanosec = int(stamp.sec), int(stamp.nanosec)
    if sec < 0 or not 0 <= nanosec < _NS_PER_S:
        raise RecordError(f"{where}: stamp sec={sec} nanosec={nanosec} is no simulated time "
                          "(sec >= 0, 0 <= nanosec < 1e9)")
    return sec * _NS_PER_S + nanosec


def _names(names: Sequence[Any], what: str, where: str) -> list[str]:
    # Names travel on as a comma-joined string (the legacy label's form): no commas, none empty.
    out = [str(n) for n in names]
    if any(not n or "," in n for n in out):
        raise RecordError(f"{where}: {what} {out!r} must be non-empty and without ','")
    return out


def _parse_typed(msg: Any, kind: str) -> tuple[dict[str, Any], Any]:
    """(values, data before conversion) of a typed record (rclpy's or rosbags')."""
    got = _typed_kind(msg)
    if got is None:
        raise RecordError(f"a {type(msg).__name__} is not a SAC-Q record (expected a {TYPE_NAMES[kind]} or a "
                          "legacy labelled Float64MultiArray)")
    episode, step = int(msg.episode), int(msg.step)
    if got != kind:
        raise RecordError(f"a {TYPE_NAMES[got]} ({got} record, episode {episode}, step {step}) where a "
                          f"{TYPE_NAMES[kind]} ({kind} record) was expected")
    where = f"{kind} record (episode {episode}, step {step})"
    if episode < 0 or step < 0:  # unsigned on the wire; a duck-typed record might not be
        raise RecordError(f"{where}: episode and step must be >= 0")
    values: dict[str, Any] = {"episode": episode, "step": step, SEED_KEY: None,
                              STAMP_KEY: _stamp_ns(msg.stamp, where)}
    if kind == "observation":
        seed = int(msg.seed)
        if seed < UNKNOWN_SEED:
            raise RecordError(f"{where}: seed must be >= 0 (or {UNKNOWN_SEED}: not known), got {seed}")
        values[SEED_KEY] = None if seed == UNKNOWN_SEED else seed
        return values, msg.state
    if kind == "intention":
        values["name"] = _names([msg.name], "name", where)[0]
        return values, msg.probabilities
    if kind == "action":
        values["intention"] = _names([msg.intention], "intention", where)[0]
        return values, [float(msg.index), float(msg.probability)]
    values["intentions"] = ",".join(_names(msg.intentions, "intentions", where))
    values["terminated"], values["truncated"] = bool(msg.terminated), bool(msg.truncated)
    return values, msg.rewards


def _parse_legacy(msg: Any, kind: str, intentions: Sequence[str] | None
                  ) -> tuple[dict[str, Any], npt.NDArray[np.float64]]:
    """(label values, data) of a labelled Float64MultiArray record (bags recorded before the typed messages)."""
    import numpy as np

    dims = list(msg.layout.dim)
    if len(dims) != 1:
        raise RecordError(f"{kind} record must have 1 layout dimension, got {len(dims)}")
    values = parse_label(dims[0].label, kind, intentions)
    data = np.asarray(msg.data, dtype=np.float64)
    if dims[0].size != data.size or msg.layout.data_offset != 0:
        raise RecordError(f"{kind} record says {dims[0].size} values (offset {msg.layout.data_offset}) "
                          f"but carries {data.size}")
    return values, data


def parse_record(msg: Any, kind: str, size: int | None = None, intentions: Sequence[str] | None = INTENTIONS
                 ) -> tuple[dict[str, Any], npt.NDArray[np.float64]]:
    """(values, data as float64 array) of a ``/sacq/*`` record of ``kind``: a typed message (rclpy's
    or rosbags') or a legacy labelled Float64MultiArray (see the module docstring); RecordError
    when it is of another kind, malformed, holds NaN/inf, or carries other than ``size`` values.
    A rewards record must name exactly ``intentions`` (the stacking set by default; None
    accepts any scene's set, e.g. to learn which one a bag holds) and one reward for each."""
    import numpy as np

    if hasattr(msg, "layout"):  # only the legacy Float64MultiArray has a layout
        values, data = _parse_legacy(msg, kind, intentions)
    else:
        values, raw = _parse_typed(msg, kind)
        data = np.asarray(raw, dtype=np.float64).ravel()
    where = f"{kind} record (episode {values['episode']}, step {values['step']})"
    if kind == "rewards":
        names = str(values["intentions"]).split(",")
        if intentions is not None and tuple(names) != tuple(intentions):
            raise RecordError(f"{where}: intentions must be {','.join(intentions)}, got {','.join(names)}")
        if data.size != len(names):
            raise RecordError(f"{where} carries {data.size} rewards for {len(names)} intentions")
    if size is not None and data.size != size:
        raise RecordError(f"{where} carries {data.size} values, expected {size}")
    if not np.all(np.isfinite(data)):
        raise RecordError(f"{where} holds NaN/inf")
    return values, data
