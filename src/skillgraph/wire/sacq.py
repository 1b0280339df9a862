"""The SAC-Q records on the wire: labels of the four ``/sacq/*`` Float64MultiArray topics.

Every record is a ``std_msgs/Float64MultiArray`` with ONE layout dimension whose label is
``kind;key=value;...`` and whose size is the data length. The label carries what a
learner needs to put the numbers in order (episode, step, flags) so a bag alone rebuilds
the trajectories exactly (``skillgraph.sacq.bag``)::

    /sacq/observation  observation;episode=E;step=T                data = state (float32 values)
    /sacq/intention    intention;name=lift;episode=E;step=T         data = the scheduler's probabilities
    /sacq/action       action;intention=lift;episode=E;step=T       data = [action index, b(a|s)]
    /sacq/rewards      rewards;intentions=reach,move,lift,hover,stack;episode=E;step=T;terminated=false;truncated=false
                                                                     data = one reward per intention

``step`` T of an action or a reward is the step it was taken in (observation T ->
action T -> rewards T, observation T+1). Every label may end in ``;stamp_ns=N``: the
simulated time of the record (an observation's and its intention's and action's: the time
of that state; rewards: the time after the step), so the records line up in time with
``/clock`` and each other in a bag viewer. An observation label may also carry
``;seed=S`` before the stamp: the reset seed of its episode, so bags recorded on many
robots are merged by seed (``skillgraph.sacq.bag.read_many``), not by arrival. The bridge and nodes write it;
bags recorded before it was added read as before (``stamp_ns`` is then None). These label functions are ROS-free
so the core's bag reader and ``msgs_py`` (which builds the messages) share one definition.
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
    """A ``/sacq/*`` record whose layout label is malformed; says what and where."""


# The keys of each kind, in label order.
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


def parse_record(msg: Any, kind: str, size: int | None = None, intentions: Sequence[str] | None = INTENTIONS
                 ) -> tuple[dict[str, Any], npt.NDArray[np.float64]]:
    """(label values, data as float64 array) of a ``/sacq/*`` Float64MultiArray (rclpy's or
    rosbags'); RecordError when the layout or the data length is wrong (``intentions``: see
    ``parse_label``)."""
    import numpy as np

    dims = list(msg.layout.dim)
    if len(dims) != 1:
        raise RecordError(f"{kind} record must have 1 layout dimension, got {len(dims)}")
    values = parse_label(dims[0].label, kind, intentions)
    data = np.asarray(msg.data, dtype=np.float64)
    if dims[0].size != data.size or msg.layout.data_offset != 0:
        raise RecordError(f"{kind} record says {dims[0].size} values (offset {msg.layout.data_offset}) "
                          f"but carries {data.size}")
    if size is not None and data.size != size:
        raise RecordError(f"{kind} record carries {data.size} values, expected {size}")
    if not np.all(np.isfinite(data)):
        raise RecordError(f"{kind} record (episode {values['episode']}, step {values['step']}) holds NaN/inf")
    return values, data
