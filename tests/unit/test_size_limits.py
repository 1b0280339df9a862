"""Size limits a reader can rely on: no function of the project (benchmarks aside) over 80
lines, no node file over 200. Read from the source, so later work cannot creep back over them."""

from __future__ import annotations

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
MAX_FUNCTION_LINES = 80
MAX_NODE_FILE_LINES = 200
CODE_DIRS = ("src", "ros_nodes", "msgs_py", "sim_bridge", "policies")
# Node files: one rclpy node each (the adapters, which hold no algorithm).
NODE_FILES = sorted({*REPO.glob("ros_nodes/*_node.py"), REPO / "ros_nodes" / "recorder.py",
                     REPO / "ros_nodes" / "player.py"})


def _long_functions(path: Path, limit: int, root: Path = REPO) -> list[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    return [f"{path.relative_to(root)}:{node.lineno} {node.name} ({node.end_lineno - node.lineno + 1} lines)"
            for node in ast.walk(tree)
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef)
            and node.end_lineno is not None and node.end_lineno - node.lineno + 1 > limit]


def test_no_function_is_over_80_lines():
    long = [f for d in CODE_DIRS for p in sorted((REPO / d).rglob("*.py"))
            for f in _long_functions(p, MAX_FUNCTION_LINES)]
    assert not long, "functions over 80 lines:\n" + "\n".join(long)


def test_no_node_file_is_over_200_lines():
    assert NODE_FILES, "no node files found"
    big = [f"{p.relative_to(REPO)} ({n} lines)" for p in NODE_FILES
           if (n := len(p.read_text().splitlines())) > MAX_NODE_FILE_LINES]
    assert not big, "node files over 200 lines:\n" + "\n".join(big)


def test_the_checker_finds_a_long_function(tmp_path):
    # The limit check itself can fail: a 90-line function is reported with its name and length.
    body = "\n".join(f"    x{i} = {i}" for i in range(89))
    src = tmp_path / "probe.py"
    src.write_text(f"def too_long():\n{body}\n\n\ndef short():\n    return 1\n")
    assert _long_functions(src, MAX_FUNCTION_LINES, tmp_path) == ["probe.py:1 too_long (90 lines)"]
