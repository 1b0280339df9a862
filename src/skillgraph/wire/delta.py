"""A parameter delta on the wire (``/skill/param_delta``), read from either message it has had.

``skillgraph_interfaces/msg/ParamDelta`` (what the graph publishes): ``stamp``, ``skill``, the
flat ``delta`` and its shape, ``n_components`` x ``fields_per_component``. Read by
:func:`read_delta`, which also takes the layout bags recorded before the typed message
carried, a ``std_msgs/Float64MultiArray`` whose ``data`` is the flat delta of
``skillgraph.skills.refinement`` (component-major, ``FIELDS`` per component) and whose
layout has two dimensions whose labels carry what a reader needs to check it::

    dim[0]: label "component;skill=A;stamp_ns=533333333", size K, stride K * 10
    dim[1]: label "field;in_x,in_y,in_z,out_x,out_y,out_z,rot_x,rot_y,rot_z,prior", size 10, stride 10

``stamp_ns`` is the simulated time of the observation the delta was computed from. Any
other label, size or stride is a malformed delta. ROS-free: ``msgs_py.skill_msgs`` (rclpy's
messages) and the bag readers (rosbags') check a delta with the same functions.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import numpy as np
import numpy.typing as npt

from skillgraph.errors import DeltaError
from skillgraph.skills.refinement import FIELDS, N_FIELDS
from skillgraph.wire.stamp_join import time_ns

# N_FIELDS is re-exported: msgs_py.skill_msgs sizes the layout it builds with it.
__all__ = ["DIM_LABELS", "FIELD_LABEL", "N_FIELDS", "check_delta_shape", "delta_layout_labels", "flat_delta",
           "parse_delta_layout", "read_delta"]

DIM_LABELS: tuple[str, str] = ("component", "field")  # the two dimensions of the layout
FIELD_LABEL = f"{DIM_LABELS[1]};" + ",".join(FIELDS)


def delta_layout_labels(skill_id: str, stamp_ns: int) -> tuple[str, str]:
    """The two wire labels of a delta's layout (component dimension, field dimension)."""
    return f"{DIM_LABELS[0]};skill={skill_id};stamp_ns={int(stamp_ns)}", FIELD_LABEL


def parse_delta_layout(dims: Iterable[Any], data_offset: int, data: npt.ArrayLike) -> tuple[str, int, np.ndarray]:
    """Check a labelled delta layout (any message with ``label``/``size``/``stride`` dims:
    rclpy's or rosbags') and return (skill id, stamp_ns, flat delta); DeltaError says
    what is malformed. Checks the layout, not the values (bounds are ``check``'s job)."""
    dims = list(dims)
    if len(dims) != 2:
        raise DeltaError(f"delta layout must have 2 dimensions (component, field), got {len(dims)}")
    head, fields = dims
    if fields.label != FIELD_LABEL:
        raise DeltaError(f"delta field labels {fields.label!r} differ from {FIELD_LABEL!r}")
    parts = head.label.split(";")
    if parts[0] != DIM_LABELS[0] or len(parts) != 3:
        raise DeltaError(f"delta component label {head.label!r} is not 'component;skill=..;stamp_ns=..'")
    kv = dict(p.split("=", 1) for p in parts[1:] if "=" in p)
    if set(kv) != {"skill", "stamp_ns"} or not kv["skill"]:
        raise DeltaError(f"delta component label {head.label!r} lacks skill= or stamp_ns=")
    try:
        stamp = int(kv["stamp_ns"])
    except ValueError:
        raise DeltaError(f"delta stamp_ns {kv['stamp_ns']!r} is not an integer") from None
    values = np.asarray(data, dtype=np.float64)
    if fields.size != N_FIELDS or fields.stride != N_FIELDS:
        raise DeltaError(f"delta field dimension has size {fields.size}/stride {fields.stride}, expected {N_FIELDS}")
    if head.size * N_FIELDS != values.size or head.stride != values.size or data_offset != 0:
        raise DeltaError(f"delta layout says {head.size} components (stride {head.stride}, offset "
                         f"{data_offset}) but carries {values.size} values")
    return kv["skill"], stamp, values


def flat_delta(skill_id: str, delta: npt.ArrayLike) -> np.ndarray:
    """The flat float64 delta a ``ParamDelta`` carries for ``skill_id``, before it is sent: DeltaError
    for an empty skill id or a size that is not a whole number of components."""
    if not isinstance(skill_id, str) or not skill_id:
        raise DeltaError(f"bad skill id for a delta: {skill_id!r}")
    d = np.asarray(delta, dtype=np.float64).ravel()
    if d.size == 0 or d.size % N_FIELDS:
        raise DeltaError(f"delta for skill {skill_id} has {d.size} values, not a multiple of {N_FIELDS} fields")
    return d


def check_delta_shape(skill: str, n_components: int, fields_per_component: int, data: npt.ArrayLike) -> np.ndarray:
    """The flat delta of a typed ``ParamDelta`` as float64, once its shape fields agree with it;
    DeltaError says what is malformed (values are ``check``'s to judge)."""
    values = np.asarray(data, dtype=np.float64).ravel()
    if not isinstance(skill, str) or not skill:
        raise DeltaError(f"delta names no skill ({skill!r})")
    if fields_per_component != N_FIELDS:
        raise DeltaError(f"delta of {skill} has fields_per_component {fields_per_component}, expected {N_FIELDS}")
    if n_components < 1 or n_components * N_FIELDS != values.size:
        raise DeltaError(f"delta of {skill} says {n_components} components but carries {values.size} values")
    return values


def read_delta(msg: Any) -> tuple[str, int, np.ndarray]:
    """(skill id, stamp_ns, flat delta) of a delta message, rclpy's or rosbags': the typed
    ``ParamDelta`` or the labelled Float64MultiArray of older bags. DeltaError when malformed."""
    if hasattr(msg, "layout"):
        return parse_delta_layout(msg.layout.dim, msg.layout.data_offset, msg.data)
    flat = check_delta_shape(msg.skill, int(msg.n_components), int(msg.fields_per_component), msg.delta)
    return msg.skill, time_ns(msg.stamp), flat
