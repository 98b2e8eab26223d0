"""Read a controller params file (``ros__parameters`` YAML) into a ControllerConfig.  Pure.

Used by ``uwmanip-sim`` to simulate and check exactly the gains a node would load.
"""

import os
import sys
from typing import Any, Dict

import yaml

from uwmanip_control.core.sliding_mode import ControllerConfig, PER_JOINT
from uwmanip_control.core.validation import ParameterError

PACKAGE = 'uwmanip'


def config_path(name: str) -> str:
    """Path of a shipped config file (``config/<name>``), wherever the package is installed.

    Looks in the package's share directory (ament index: a colcon install or ROS from apt),
    then ``<prefix>/share/uwmanip/config`` (a pip install), then the source checkout.
    Raises FileNotFoundError naming every place it looked.
    """
    places = []
    try:
        from ament_index_python.packages import (PackageNotFoundError,
                                                 get_package_share_directory)
        try:
            places.append(os.path.join(get_package_share_directory(PACKAGE), 'config'))
        except PackageNotFoundError:
            pass
    except ImportError:
        pass
    places.append(os.path.join(sys.prefix, 'share', PACKAGE, 'config'))
    here = os.path.dirname(os.path.abspath(__file__))
    places.append(os.path.join(here, '..', '..', 'config'))
    for place in places:
        candidate = os.path.join(place, name)
        if os.path.isfile(candidate):
            return os.path.normpath(candidate)
    raise FileNotFoundError(f'config file {name!r} not found in: {", ".join(places)}')


CORE_KEYS = set(PER_JOINT) | {'law', 'delay_samples', 'accel_cutoff_hz', 'blend_time'}


def controller_values(path: str) -> Dict[str, Any]:
    """Return the ros__parameters of the first node entry that names a controller."""
    with open(path) as f:
        doc = yaml.safe_load(f) or {}
    for key, entry in doc.items():
        if isinstance(entry, dict) and 'ros__parameters' in entry and \
                str(key).rstrip('/').endswith('controller'):
            return dict(entry['ros__parameters'])
    raise ParameterError('params file', path, 'a YAML with a <...>/controller: '
                         'ros__parameters: entry')


def controller_config_from_yaml(path: str, n_joints: int = 2) -> ControllerConfig:
    values = controller_values(path)
    core = {k: v for k, v in values.items() if k in CORE_KEYS}
    if 'feedback_timeout' in values:
        core['max_gap'] = values['feedback_timeout']
    return ControllerConfig.create(n_joints, **core)
