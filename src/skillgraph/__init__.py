"""skillgraph core: ROS-free maths, skills, learning and bag reading.

Nothing in this package imports rclpy; the ROS 2 nodes in ``ros_nodes`` adapt it
to topics.

Conventions, stated once for the whole project:

* Units are SI: metres, radians, seconds.
* Positions and orientations are expressed in the robot base frame (``panda_link0``):
  x forward (toward the desk), y to the robot's left, z up.
* Quaternions are stored in **(x, y, z, w)** order everywhere, the order PyBullet
  and ``geometry_msgs/Quaternion`` use.
"""

__version__ = "0.1.0"
