# as: uwmanip_control.core.bad_tde
# breaks: (core) imports rclpy
"""core with ROS in it."""

import rclpy  # noqa: F401
