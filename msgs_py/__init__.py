"""msgs_py: the ROS 2 side of the wire contract.

* :mod:`msgs_py.topics` -- topic names (re-exported from ``skillgraph.wire.topics``)
  and the ROS 2 message type of each topic;
* :mod:`msgs_py.qos` -- the QoS profile of each topic, for rclpy and for rosbag2 metadata;
* :mod:`msgs_py.convert` -- fast numpy <-> rclpy message conversions and CDR helpers.

Only standard message types are used on the wire. Nothing is imported here so that
``import msgs_py.topics`` stays cheap; import the submodules you need (``convert`` and
``qos`` pull in rclpy message packages).
"""
