"""The rclpy side: one thin node a file (``*_node.py``, ``recorder``, ``player``), what every
node shares (``runtime/``), and the commands that need the simulator or the graph (``cli/``).

Nodes hold no algorithm: they adapt the core (``skillgraph``) and the simulator
(``sim_bridge``) to topics, through the conversions in ``msgs_py``.
"""
