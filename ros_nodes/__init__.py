"""ros_nodes."""
