# as: uwmanip_driver.link.bad_transport
# breaks: (link) imports uwmanip_driver.mock.firmware (mock)
"""the codec leaning on the mock."""

import uwmanip_driver.mock.firmware  # noqa: F401
