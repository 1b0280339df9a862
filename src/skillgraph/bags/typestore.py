"""The one ROS 2 Jazzy typestore (``rosbags``) that every bag module of the process shares.

Message definitions, ``ros2msg`` schema text and RIHS01 type hashes all come from it, so
a bag written here carries the same schemas and hashes as one written by ``ros2 bag``
on Jazzy. It holds Jazzy's types and this project's own (``skillgraph_interfaces/msg/*``),
registered from the ``.msg`` files the interface package is built from, so a bag written
without rclpy (a training rollout) types its topics as the live graph does.
"""

from __future__ import annotations

import importlib.util
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING

from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from skillgraph.errors import SkillgraphError

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

__all__ = ["INTERFACE_PACKAGE", "interface_msg_dir", "typestore"]

INTERFACE_PACKAGE = "skillgraph_interfaces"


def interface_msg_dir() -> Path:
    """The folder of ``skillgraph_interfaces``' ``.msg`` files (``msgs_py/interfaces/...``).

    Found through ``msgs_py``'s import spec, which executes nothing: the core reads the
    definitions as text and imports neither msgs_py nor rclpy.
    """
    spec = importlib.util.find_spec("msgs_py")
    roots = list(spec.submodule_search_locations or []) if spec else []
    for root in roots:
        folder = Path(root) / "interfaces" / INTERFACE_PACKAGE / "msg"
        if folder.is_dir():
            return folder
    raise SkillgraphError(f"the {INTERFACE_PACKAGE} message definitions (msgs_py/interfaces/{INTERFACE_PACKAGE}/msg)"
                          f" are not installed beside msgs_py (searched {roots or 'nothing: no msgs_py'})")


def interface_types() -> dict[str, object]:
    """rosbags field definitions of every ``skillgraph_interfaces/msg/*.msg``, by type name."""
    types: dict[str, object] = {}
    for path in sorted(interface_msg_dir().glob("*.msg")):
        types.update(get_types_from_msg(path.read_text(encoding="utf-8"), f"{INTERFACE_PACKAGE}/msg/{path.stem}"))
    return types


@lru_cache(maxsize=1)
def typestore() -> Typestore:
    """The Jazzy typestore with this project's types, built on the first call (~0.1 s) and shared."""
    store = get_typestore(Stores.ROS2_JAZZY)
    store.register(interface_types())  # type: ignore[arg-type]
    return store
