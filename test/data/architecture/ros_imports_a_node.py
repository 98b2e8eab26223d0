# as: uwmanip_control.ros.bad_glue
# breaks: (ros) imports uwmanip_control.controller_node (node:controller)
"""glue that knows a node."""

from uwmanip_control.controller_node import ControllerNode  # noqa: F401
