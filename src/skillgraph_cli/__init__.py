"""The commands that need no ROS: training, evaluation, fitting, the bag tools and the
training reports. They may import the core, ``sim_bridge`` and ``policies``, never rclpy
or ``msgs_py``; the graph's own commands (``skillgraph run``, ``skillgraph-demos``) live in
``ros_nodes.launch``."""
