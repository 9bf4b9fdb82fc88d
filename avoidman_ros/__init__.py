"""avoidman_ros: avoidance-manipulability control of redundant manipulators (ROS 2 Jazzy)."""

__version__ = "0.1.0"
