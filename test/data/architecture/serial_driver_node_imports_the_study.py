# as: uwmanip_driver.serial_driver_node
# breaks: (node:serial_driver) imports uwmanip_control.study.bench (study)
"""a node that loads the study."""

from uwmanip_control.study import bench  # noqa: F401
