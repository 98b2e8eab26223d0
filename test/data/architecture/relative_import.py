# as: uwmanip_control.core.bad_relative
# breaks: a relative import
"""a relative import."""

from . import tde  # noqa: F401
