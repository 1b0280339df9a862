"""`colcon build` of the repository as an ament_python package, as a ROS 2 user does it.

A workspace ``ws/src/skillgraph`` (a copy of the repository's sources) is built with
colcon, plain and with ``--symlink-install``; then, for each build:

- every console script of ``[project.scripts]`` is an executable file in
  ``install/skillgraph/lib/skillgraph/`` (where ``ros2 run skillgraph <exe>`` looks) and
  nothing else is there;
- the ament index marker and ``share/skillgraph/package.xml`` are installed, and
  ``ament_index_python.get_package_prefix`` finds the install prefix through
  ``AMENT_PREFIX_PATH``, which is how ros2run locates the package;
- after sourcing ``install/setup.sh``, the packages import from the workspace (not from
  the repository's editable install) and a few executables answer ``--help``, started
  the way ros2run starts them (``subprocess.run([path] + argv)``).

colcon comes from the ``test`` extra (``colcon-common-extensions`` and
``ros-jazzy-ament-package``, PyPI only, no system ROS). Without it the test is skipped.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap
import tomllib
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow  # colcon builds the package twice

REPO = Path(__file__).resolve().parents[2]
PKG = "skillgraph"
BUILD_TIMEOUT_S = 180
HELP_TIMEOUT_S = 60
# Nodes and the launcher: what `ros2 run skillgraph ...` is for.
HELP_CHECKED = ("skillgraph-sim-bridge", "skillgraph-sequencer", "skillgraph")
# Never copied into the workspace: environments, build outputs, bags, caches.
IGNORED = (
    ".git", ".venv", ".venv-*", "build", "install", "log", "recordings", "__pycache__",
    "*.egg-info", ".pytest_cache", ".hypothesis", "*.pyc",
)
# Environment that would leak another workspace or ROS install into the build.
SCRUBBED = ("AMENT_PREFIX_PATH", "COLCON_PREFIX_PATH", "CMAKE_PREFIX_PATH", "PYTHONPATH")


def _colcon() -> Path:
    beside = Path(sys.executable).parent / "colcon"
    if beside.exists():
        return beside
    found = shutil.which("colcon")
    if found is None:
        pytest.skip("colcon not installed: pip install colcon-common-extensions "
                    "ros-jazzy-ament-package")
    return Path(found)


def _console_scripts() -> set[str]:
    with open(REPO / "pyproject.toml", "rb") as f:
        return set(tomllib.load(f)["project"]["scripts"])


def _clean_env(tmp_path: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in SCRUBBED}
    env["COLCON_HOME"] = str(tmp_path / "colcon_home")  # no user defaults.yaml
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    return env


def _in_workspace(install: Path, env: dict[str, str], *cmd: str | Path,
                  timeout: float = HELP_TIMEOUT_S) -> subprocess.CompletedProcess[str]:
    """Run cmd after `. install/setup.sh`, as in a shell a user has sourced.

    The working directory is the workspace, never the repository: ``python -c`` puts
    the working directory first on sys.path, which would import the repository's copy.
    """
    script = '. "$1/setup.sh" && shift && exec "$@"'
    return subprocess.run(
        ["sh", "-c", script, "sh", str(install), *map(str, cmd)], env=env,
        cwd=install.parent, stdin=subprocess.DEVNULL, capture_output=True, text=True,
        timeout=timeout)


@pytest.fixture(scope="module", params=["plain", "symlink-install"])
def workspace(request, tmp_path_factory) -> tuple[Path, dict[str, str]]:
    colcon = _colcon()
    tmp_path = tmp_path_factory.mktemp(f"colcon-{request.param}")
    ws = tmp_path / "ws"
    shutil.copytree(REPO, ws / "src" / PKG, ignore=shutil.ignore_patterns(*IGNORED))
    env = _clean_env(tmp_path)
    cmd = [str(colcon), "build", "--event-handlers", "desktop_notification-",
           "terminal_title-"]
    if request.param == "symlink-install":
        cmd.append("--symlink-install")
    try:
        done = subprocess.run(cmd, cwd=ws, env=env, stdin=subprocess.DEVNULL,
                              capture_output=True, text=True, timeout=BUILD_TIMEOUT_S)
    except subprocess.TimeoutExpired as e:
        pytest.fail(f"colcon build took over {BUILD_TIMEOUT_S} s:\n{e.stdout}\n{e.stderr}")
    assert done.returncode == 0, (
        f"{' '.join(cmd)} failed:\n{done.stdout[-4000:]}\n{done.stderr[-4000:]}")
    return ws, env


def test_every_console_script_is_an_executable_in_lib_pkg(workspace):
    ws, _ = workspace
    lib = ws / "install" / PKG / "lib" / PKG
    assert lib.is_dir(), f"nothing installed under {lib}"
    found = {p.name for p in lib.iterdir() if p.is_file() and os.access(p, os.X_OK)}
    assert found == _console_scripts()
    if Path(_colcon()).parent == Path(sys.executable).parent:
        # colcon ran in this environment, so the scripts run with this interpreter
        # (which has the runtime dependencies) when executed directly, as ros2run does.
        shebang = (lib / "skillgraph-sim-bridge").read_text().splitlines()[0]
        assert Path(shebang[2:].strip()).parent == Path(sys.executable).parent, shebang


def test_ament_index_marker_manifest_and_prefix(workspace, monkeypatch):
    from ament_index_python.packages import get_package_prefix

    ws, _ = workspace
    prefix = ws / "install" / PKG
    assert (prefix / "share" / "ament_index" / "resource_index" / "packages" / PKG).is_file()
    manifest = prefix / "share" / PKG / "package.xml"
    assert manifest.is_file()
    assert f"<name>{PKG}</name>" in manifest.read_text()
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(prefix))
    assert Path(get_package_prefix(PKG)) == prefix


def test_sourced_workspace_imports_its_own_copy(workspace):
    ws, env = workspace
    install = ws / "install"
    probe = textwrap.dedent("""
        import json, os, pathlib
        import msgs_py, policies, ros_nodes, sim_bridge, skillgraph, skillgraph_cli
        from skillgraph.views.report import PLOTLY_BUNDLE, plotly_bundle
        skills = pathlib.Path(policies.__file__).with_name("skills")
        plotly_bundle()  # the vendored plotly.js is installed, and whole
        print(json.dumps({
            "files": [m.__file__ for m in (msgs_py, policies, ros_nodes, sim_bridge, skillgraph, skillgraph_cli)],
            "skills": len(list(skills.glob("*.json"))),
            "ament": os.environ.get("AMENT_PREFIX_PATH", ""),
            "plotly_bundle": str(PLOTLY_BUNDLE),
        }))
    """)
    done = _in_workspace(install, env, sys.executable, "-c", probe)
    assert done.returncode == 0, done.stderr[-4000:]
    out = json.loads(done.stdout.strip().splitlines()[-1])
    for f in [*out["files"], out["plotly_bundle"]]:
        assert Path(f).resolve().is_relative_to(ws.resolve()), f
    assert out["skills"] > 0, "policies/skills/*.json not installed"
    assert str(install / PKG) in out["ament"].split(os.pathsep)


@pytest.mark.parametrize("exe", HELP_CHECKED)
def test_installed_executable_answers_help(workspace, exe):
    ws, env = workspace
    path = ws / "install" / PKG / "lib" / PKG / exe
    # ros2run: subprocess.run([path] + argv); the shebang names the interpreter colcon
    # ran with. A colcon from elsewhere may lack the runtime deps: use ours then.
    same_env = Path(_colcon()).parent == Path(sys.executable).parent
    cmd = [path, "--help"] if same_env else [sys.executable, path, "--help"]
    done = _in_workspace(ws / "install", env, *cmd)
    assert done.returncode == 0, f"{exe} --help: rc {done.returncode}\n{done.stderr[-4000:]}"
    assert f"usage: {exe}" in done.stdout


def test_installed_launcher_runs_a_task_from_another_directory(workspace, tmp_path):
    """The shipped skills are found from the installed package, not the working directory."""
    ws, env = workspace
    path = ws / "install" / PKG / "lib" / PKG / "skillgraph"
    same_env = Path(_colcon()).parent == Path(sys.executable).parent
    cmd = [path] if same_env else [sys.executable, path]
    out = tmp_path / "runs"
    done = _in_workspace(ws / "install", env, *cmd, "run", "--task", "D", "--policy", "n-gmm", "--no-images",
                         "--out", out, timeout=180)
    assert done.returncode == 0, f"rc {done.returncode}\n{done.stdout[-2000:]}\n{done.stderr[-2000:]}"
    assert "task D: " in done.stdout and "faults (all nodes): none" in done.stdout
    (run_dir,) = out.iterdir()
    log = (run_dir / "logs" / "skill_executor.log").read_text()
    # From the workspace's copy (symlink-install: its src/ tree), never the repository's.
    assert f"loaded 7 skills from {ws.resolve()}" in log, log[-1000:]
