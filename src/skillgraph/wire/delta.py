"""The wire layout of a parameter delta (``/skill/param_delta``, std_msgs/Float64MultiArray).

``data`` is the flat delta of ``skillgraph.skills.refinement`` (component-major, ``FIELDS``
per component); the layout has two dimensions whose labels carry what a reader needs to
check it::

    dim[0]: label "component;skill=A;stamp_ns=533333333", size K, stride K * 10
    dim[1]: label "field;in_x,in_y,in_z,out_x,out_y,out_z,rot_x,rot_y,rot_z,prior", size 10, stride 10

``stamp_ns`` is the simulated time of the observation the delta was computed from. Any
other label, size or stride is a malformed delta. ROS-free: ``msgs_py.skill_msgs`` builds
rclpy messages from these labels, the bag readers parse rosbags' messages with the same
:func:`parse_delta_layout`.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import numpy as np
import numpy.typing as npt

from skillgraph.errors import DeltaError
from skillgraph.skills.refinement import FIELDS, N_FIELDS

# N_FIELDS is re-exported: msgs_py.skill_msgs sizes the layout it builds with it.
__all__ = ["DIM_LABELS", "FIELD_LABEL", "N_FIELDS", "delta_layout_labels", "parse_delta_layout"]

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
