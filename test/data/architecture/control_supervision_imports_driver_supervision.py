# as: uwmanip_control.supervision.bad_reference
# breaks: (control_supervision) imports uwmanip_driver.supervision.servo_host (driver_supervision)
"""one shared layer name would hide this."""

from uwmanip_driver.supervision import servo_host  # noqa: F401
