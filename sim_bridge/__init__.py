"""The PyBullet side of skillgraph, in three rooms: ``robot`` (the Panda, its Cartesian
controller, cameras, timing), ``tabletop`` (the CALVIN-like scene, its skills, experts and
envs) and ``stacking`` (the SAC-Q scene).

No rclpy here: the ``sim_bridge`` ROS node in ``ros_nodes`` wraps ``TabletopWorld``.
Importing this package imports no simulator and no gymnasium (the graph's nodes use its
PyBullet-free parts); ``import sim_bridge.envs`` registers the Gymnasium ids.
"""
