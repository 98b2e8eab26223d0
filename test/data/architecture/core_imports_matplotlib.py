# as: uwmanip_control.core.bad_plot
# breaks: (core) imports matplotlib
"""a study extra in core."""


def draw():
    import matplotlib  # noqa: F401
