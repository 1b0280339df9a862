"""The one ROS 2 Jazzy typestore (``rosbags``) that every bag module of the process shares.

Message definitions, ``ros2msg`` schema text and RIHS01 type hashes all come from it, so
a bag written here carries the same schemas and hashes as one written by ``ros2 bag``
on Jazzy.
"""

from __future__ import annotations

from functools import lru_cache
from typing import TYPE_CHECKING

from rosbags.typesys import Stores, get_typestore

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

__all__ = ["typestore"]


@lru_cache(maxsize=1)
def typestore() -> Typestore:
    """The ROS 2 Jazzy typestore, built on the first call (~0.1 s) and shared afterwards."""
    return get_typestore(Stores.ROS2_JAZZY)
