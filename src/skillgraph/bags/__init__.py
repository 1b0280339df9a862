"""rosbag2 MCAP bags without ROS.

* ``rosbag``: :class:`BagWriter` (one-file bags, via rosbags) and reading (``read_bag``).
* ``demo``: demonstration bags as numpy arrays (``read_demo``).
* ``split``: the recorder's writer, whose bag may span several ``.mcap`` files.
* ``mcap_records``: the MCAP opcodes, record layouts and chunk writer ``split`` uses.
* ``metadata``: the rosbag2 ``metadata.yaml`` that ``split`` and ``reindex`` write.
* ``reindex``: recovery of a bag whose recorder was killed.
* ``recording``: the recorder's rules (QoS adaptation, per-topic counts, stats) without rclpy.
* ``playback``: the player's schedule (rate, lockstep, the synthesised ``/clock``) without rclpy.
* ``selection``: which topics a recorder or player takes (include / exclude, hidden topics).
* ``trust``: who published what a trainer reads (the recorder's per-topic publisher counts).
* ``typestore``: the one ROS 2 Jazzy typestore they share.
"""
