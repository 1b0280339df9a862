"""The wire contract in ROS-free form: topic names, the parameter-delta layout and the
SAC-Q records. ``msgs_py`` turns these into rclpy messages; bags and learners read them here."""
