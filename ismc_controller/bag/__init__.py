"""
ROS-free MCAP layer: rosbag2-compatible schemas, QoS YAML, writing, reading and recovery.

The modules of this package import only the standard library, numpy, yaml, ``mcap`` and
``mcap_ros2``; the ROS adapters (recorder, player) stand on them.
"""
