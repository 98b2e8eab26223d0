# as: uwmanip_driver.supervision.bad_host
# breaks: (driver_supervision) imports std_msgs
"""supervision that needs ROS to be built."""

from std_msgs.msg import Bool  # noqa: F401
