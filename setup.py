"""Shim for colcon's ament_python build: metadata lives in pyproject.toml.

colcon (and `ros2 run`) need the ament index marker and package.xml installed as
data files; pyproject.toml cannot declare data_files, so they live here.
"""
from setuptools import setup

setup(
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/skillgraph"]),
        ("share/skillgraph", ["package.xml"]),
    ],
)
