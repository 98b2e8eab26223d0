# as: uwmanip_control.core.bad_metrics
# breaks: (core) imports uwmanip_control.study (study)
"""core naming the study package only."""

from uwmanip_control import study  # noqa: F401
