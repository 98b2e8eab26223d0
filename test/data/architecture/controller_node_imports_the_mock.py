# as: uwmanip_control.controller_node
# breaks: (node:controller) imports uwmanip_driver.mock.plant (mock)
"""a node of control that reaches into the mock."""

from uwmanip_driver.mock.plant import UnderwaterArm  # noqa: F401
