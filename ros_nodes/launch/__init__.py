"""The commands that run the graph or speak ROS messages: the launcher (``skillgraph run``),
demonstrations written as rosbag2 bags (``skillgraph-demos``) and the graph's example runs."""
