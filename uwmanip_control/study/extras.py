"""The study tools' optional packages, and what to install when one is missing.

``pip install 'uwmanip[study]'`` installs them.  The nodes need none of them: the vehicle
installs what the nodes import (package.xml).  numba only makes the study fast (the same
source runs without it); rosbags reads and writes bags without the ros2 CLI; matplotlib
draws the figures.
"""

import sys
from typing import List, Sequence

STUDY = ('numba', 'matplotlib', 'rosbags')  # setup.py's 'study' extra, by import name
# How to install each on the vehicle (Ubuntu 24.04, ROS from apt) or anywhere with pip.
INSTALL = {
    'rosbags': 'pip install rosbags',
    'matplotlib': 'sudo apt install python3-matplotlib (or pip install matplotlib)',
    'numba': 'sudo apt install python3-numba (or pip install numba)',
}


def missing(modules: Sequence[str]) -> List[str]:
    """Return the ones of ``modules`` (import names) that cannot be imported."""
    out = []
    for name in modules:
        try:
            __import__(name)
        except ImportError:
            out.append(name)
    return out


def require(command: str, modules: Sequence[str]) -> None:
    """Exit 2 with one line naming what to install when any of ``modules`` is missing."""
    absent = missing(modules)
    if absent:
        how = '; '.join(INSTALL[name] for name in absent)
        print(f"{command}: needs {', '.join(absent)}: pip install 'uwmanip[study]', or {how}",
              file=sys.stderr)
        raise SystemExit(2)
