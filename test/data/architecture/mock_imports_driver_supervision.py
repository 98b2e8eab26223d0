# as: uwmanip_driver.mock.bad_firmware
# breaks: (mock) imports uwmanip_driver.supervision.servo_host (driver_supervision)
"""the mock judging by the host's rules."""

from uwmanip_driver.supervision.servo_host import ServoHost  # noqa: F401
