"""Commands of the ROS-free core: ``skillgraph-bag`` and ``skillgraph-fit``."""
