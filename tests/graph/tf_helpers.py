"""Helpers for the TF tests: a bag without some topics, and the robot description's meshes
resolved the way ROS tools resolve ``package://`` URIs (the ament index) in an install."""

from __future__ import annotations

import filecmp
import os
import re
import subprocess
import sys
from contextlib import contextmanager
from pathlib import Path
from typing import cast

from rosbags.highlevel import AnyReader
from rosbags.interfaces import ConnectionExtRosbag2

from sim_bridge.robot.description import mesh_source, mesh_uris
from skillgraph.bags.rosbag import BagWriter, bag_custom_data

REPO = Path(__file__).resolve().parents[2]

__all__ = ["copy_without", "install_data", "unresolved_mesh_uris"]


def copy_without(src: Path, dst: Path, topics: set[str]) -> Path:
    """A copy of the bag ``src`` at ``dst`` without ``topics`` (every other message, QoS and custom data kept)."""
    with AnyReader([src]) as reader, BagWriter(dst) as out:
        kept = [c for c in reader.connections if c.topic not in topics]
        for c in kept:
            if c.topic not in out.topics:
                out.add_topic(c.topic, c.msgtype, cast(ConnectionExtRosbag2, c.ext).offered_qos_profiles)
        for conn, log_ns, raw in reader.messages(connections=kept):
            out.write(conn.topic, log_ns, raw)
        for key, value in bag_custom_data(src).items():
            out.set_metadata(key, value)
    return dst


def install_data(prefix: Path) -> Path:
    """The package's data files (setup.py's ``data_files``: the ament index marker,
    package.xml, the meshes) installed under ``prefix`` as an install puts them."""
    subprocess.run([sys.executable, "setup.py", "-q", "install_data", "--install-dir", str(prefix)], cwd=REPO,
                   check=True, capture_output=True, timeout=120)
    return prefix


@contextmanager
def _ament_prefix(prefix: Path):
    old = os.environ.get("AMENT_PREFIX_PATH")
    os.environ["AMENT_PREFIX_PATH"] = str(prefix)
    try:
        yield
    finally:
        if old is None:
            del os.environ["AMENT_PREFIX_PATH"]
        else:
            os.environ["AMENT_PREFIX_PATH"] = old


def unresolved_mesh_uris(urdf: str, prefix: Path) -> list[str]:
    """The URDF's mesh URIs that ``ament_index_python`` does not resolve, with the package
    installed under ``prefix`` (:func:`install_data`), to a file holding the bytes the sim loads;
    a URDF naming no mesh is one unresolved entry."""
    from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

    uris = sorted(set(mesh_uris(urdf)))
    bad = [] if uris else ["(no mesh)"]
    with _ament_prefix(install_data(prefix)):
        for uri in uris:
            m = re.fullmatch(r"package://([^/]+)/(.+)", uri)
            try:
                path = Path(get_package_share_directory(m[1])) / m[2] if m else None
            except PackageNotFoundError:
                path = None
            source = mesh_source(uri)
            if path is None or not path.is_file() or source is None or not filecmp.cmp(path, source, shallow=False):
                bad.append(uri)
    return bad
