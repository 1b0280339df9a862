"""rosbag2 MCAP bags without ROS: reading and writing with rosbags, demonstrations, and the
recorder's split writer with crash recovery (``reindex``)."""
