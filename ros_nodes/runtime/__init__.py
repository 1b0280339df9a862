"""What every node shares: the ``main`` shape and parameter table (``node_main``), the wait-set
spinner (``spinner``), start-up waits (``graph_wait``), ROS domain reservation and the
isolated environment (``domains``), an rclpy context for watching a graph (``context``), one
publisher per loop topic (``sources``), and the rclpy sides of the recorder (``recording``)
and the player (``replay``)."""
