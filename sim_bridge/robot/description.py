"""The Panda's URDF for viewers (``/robot_description``).

RViz and Foxglove draw a robot from its URDF plus the transform of every link. The sim
bridge publishes the URDF on ``/robot_description`` (std_msgs/String, latched: what
robot_state_publisher publishes) and the joint positions on ``/joint_states``; on a full
ROS install ``robot_state_publisher`` turns those into ``/tf`` live. The Jazzy wheels on
PyPI lack ``tf2_msgs``, so the graph cannot publish ``/tf`` itself; for bags,
``skillgraph-bag tf`` computes it offline from the recorded URDF
(:mod:`skillgraph.bags.tf`) and writes it as ``tf2_msgs/msg/TFMessage``.

Mesh paths are ``file://`` URIs of the pybullet_data install on this machine (the URDF's
``package://meshes/...`` names a ROS package that does not exist here), so a viewer on the
same machine finds them. The root link is ``panda_link0``, the base frame of every pose.
"""

from __future__ import annotations

import functools
import os
import re

import pybullet_data

__all__ = ["panda_urdf"]


@functools.lru_cache(maxsize=1)
def panda_urdf() -> str:
    """The Panda's URDF text with mesh paths as ``file://`` URIs of this machine's pybullet_data."""
    root = os.path.join(pybullet_data.getDataPath(), "franka_panda")
    with open(os.path.join(root, "panda.urdf")) as f:
        text = f.read()
    return re.sub(r"package://", "file://" + root + "/", text)
