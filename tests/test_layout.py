"""The layout shows the architecture: imports run one way only, checked from the source.

    core (src/skillgraph)  <-  msgs_py, sim_bridge  <-  ros_nodes

The core imports none of the project's other folders, nor rclpy or pybullet; msgs_py and
sim_bridge import only the core; sim_bridge imports neither rclpy nor msgs_py; ros_nodes
may import all three. Read with ``ast`` (every ``import``, including ones inside
functions), so a lazy import cannot hide a dependency.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
FOLDERS = {  # top-level package -> its folder
    "skillgraph": REPO / "src" / "skillgraph",
    "msgs_py": REPO / "msgs_py",
    "sim_bridge": REPO / "sim_bridge",
    "ros_nodes": REPO / "ros_nodes",
    "policies": REPO / "policies",
}
PROJECT = set(FOLDERS)
ROS = {"rclpy", "rosidl_runtime_py", "std_msgs", "sensor_msgs", "geometry_msgs", "diagnostic_msgs",
       "rosgraph_msgs", "builtin_interfaces", "msgs_py"}
# What each package may import among the project's packages and the ROS / simulator modules.
FORBIDDEN: dict[str, set[str]] = {
    "skillgraph": (PROJECT - {"skillgraph"}) | ROS | {"pybullet", "pybullet_data", "pybullet_utils"},
    "msgs_py": PROJECT - {"skillgraph", "msgs_py"},
    "sim_bridge": (PROJECT - {"skillgraph", "sim_bridge"}) | ROS,
    "ros_nodes": set(),
    "policies": PROJECT - {"policies"},
}


def _imported_roots(path: Path) -> list[tuple[int, str]]:
    """(line, top-level module) of every absolute import in a file."""
    tree = ast.parse(path.read_text(), filename=str(path))
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name.split(".")[0]) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative imports stay inside their package
                continue
            out.append((node.lineno, (node.module or "").split(".")[0]))
    return out


def _violations(package: str) -> list[str]:
    bad = []
    for path in sorted(FOLDERS[package].rglob("*.py")):
        for line, root in _imported_roots(path):
            if root in FORBIDDEN[package]:
                bad.append(f"{path.relative_to(REPO)}:{line} imports {root}")
    return bad


@pytest.mark.parametrize("package", sorted(FOLDERS))
def test_imports_run_one_way(package: str) -> None:
    assert FOLDERS[package].is_dir()
    assert _violations(package) == []


def test_checker_sees_a_forbidden_import(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # The check itself must be able to fail: a core file importing rclpy lazily is caught.
    core = tmp_path / "skillgraph"
    core.mkdir()
    (core / "ok.py").write_text("import numpy\nfrom skillgraph.errors import BagError\n")
    (core / "bad.py").write_text("def f():\n    from sim_bridge.robot import panda\n    import rclpy\n")
    monkeypatch.setitem(FOLDERS, "skillgraph", core)
    monkeypatch.setattr(__import__(__name__), "REPO", tmp_path)
    assert _violations("skillgraph") == ["skillgraph/bad.py:2 imports sim_bridge", "skillgraph/bad.py:3 imports rclpy"]


def test_every_folder_is_a_package_with_a_docstring() -> None:
    # A newcomer opening a room should read what it holds before its file names.
    for root in FOLDERS.values():
        for init in [root / "__init__.py", *root.rglob("*/__init__.py")]:
            if "__pycache__" in init.parts:
                continue
            doc = ast.get_docstring(ast.parse(init.read_text()))
            assert doc, f"{init.relative_to(REPO)} has no docstring saying what the folder holds"
