"""Shim for colcon's ament_python build: metadata lives in pyproject.toml.

colcon (and `ros2 run`) need the ament index marker and package.xml installed as
data files; pyproject.toml cannot declare data_files, so they live here. So do the Panda
meshes that ``/robot_description`` names as ``package://skillgraph/meshes/panda/...``
(``sim_bridge/robot/description.py``), installed under ``share/skillgraph/meshes/panda`` from
the pybullet_data the sim loads them from.

Two things in colcon's ament_python build need help from this file (pip does not care):

- colcon reads the package's metadata by running this file up to its configuration and
  ``ast.literal_eval``-ing the ``repr`` of the distribution's attributes. setuptools
  turns pyproject's ``requires-python`` into a ``SpecifierSet``, whose repr
  (``<SpecifierSet('...')>``) is no literal: colcon stopped with "invalid syntax". That
  one value gets a repr that is its string; its type, its value and the metadata stay.
- ``colcon build --symlink-install`` runs ``setup.py develop`` in the build directory,
  where it symlinks setup.py, setup.cfg and the packages but not pyproject.toml:
  setuptools then saw no metadata at all (no entry points, so no executables in
  ``lib/skillgraph``). When the working directory has no pyproject.toml, the one next
  to this file's real path is read instead.
"""
import importlib.util
import os
import sys
from pathlib import Path

from setuptools import setup
from setuptools.dist import Distribution

_PYPROJECT = Path(__file__).resolve().parent / "pyproject.toml"


def _with_literal_repr(spec):
    if isinstance(spec, str) or getattr(type(spec), "_literal_repr", False):
        return spec
    literal = type(type(spec).__name__, (type(spec),),
                   {"_literal_repr": True, "__repr__": lambda self: repr(str(self))})
    return literal(str(spec))


class _Distribution(Distribution):
    def parse_config_files(self, filenames=None, ignore_option_errors=False):
        if filenames is None and not Path("pyproject.toml").exists() and _PYPROJECT.exists():
            filenames = [*self.find_config_files(), str(_PYPROJECT)]
        super().parse_config_files(filenames, ignore_option_errors)
        for holder in (self, self.metadata):
            spec = getattr(holder, "python_requires", None)
            if spec is not None:
                holder.python_requires = _with_literal_repr(spec)


def _panda_meshes() -> list[tuple[str, list[str]]]:
    """pybullet_data's franka_panda meshes (and their licence) as data files of share/skillgraph/meshes/panda.

    Paths relative to the working directory, where setuptools looks for data files: colcon
    refuses absolute ones. None where pybullet_data is not importable (a build environment
    that only reads the metadata): said on stderr, as the URDF's meshes then do not resolve.
    """
    spec = importlib.util.find_spec("pybullet_data")
    if spec is None or not spec.submodule_search_locations:
        print("setup.py: pybullet_data is not importable: the Panda meshes are not installed", file=sys.stderr)
        return []
    root = Path(next(iter(spec.submodule_search_locations))) / "franka_panda"

    def rel(paths) -> list[str]:
        return sorted(os.path.relpath(path) for path in paths if path.is_file())

    return [("share/skillgraph/meshes/panda", rel([root / "LICENSE.txt"]))] + [
        (f"share/skillgraph/meshes/panda/{kind}", rel((root / "meshes" / kind).iterdir()))
        for kind in ("visual", "collision")]


setup(
    distclass=_Distribution,
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/skillgraph"]),
        ("share/skillgraph", ["package.xml"]),
        *_panda_meshes(),
    ],
)
