"""Pose conventions of the robot (frames in ``skillgraph.wire.topics``), PyBullet-free."""

import numpy as np

# Gripper pointing straight down, fingers closing along the world y axis: rotation of pi about x, (x, y, z, w).
DOWN_QUAT_XYZW = np.array([1.0, 0.0, 0.0, 0.0])
