"""Params files: find the shipped ones, and read one into a node's settings.  Pure.

Used by ``uwmanip-sim`` and the benches to simulate and check exactly what a node would
load, refusing what the node would refuse.
"""

import os
import sys
from typing import Any, Callable, Dict, Sequence

import yaml

from uwmanip_control.core.params import defaults, ParamSpec, unknown_keys
from uwmanip_control.core.validation import ParameterError

PACKAGE = 'uwmanip'


def config_path(name: str) -> str:
    """Path of a shipped config file (``config/<name>``), wherever the package is installed.

    Looks in the package's share directory (ament index: a colcon install or ROS from apt),
    then ``<prefix>/share/uwmanip/config`` (a pip install), ``share/uwmanip/config`` beside
    the packages (``pip install --target``), then the source checkout.
    Raises FileNotFoundError naming every place it looked.
    """
    places = []
    try:
        from ament_index_python.packages import get_package_share_directory
        # PackageNotFoundError (a KeyError) when not installed, OSError when no
        # AMENT_PREFIX_PATH is set (nothing sourced).
        places.append(os.path.join(get_package_share_directory(PACKAGE), 'config'))
    except (ImportError, LookupError, OSError):
        pass
    places.append(os.path.join(sys.prefix, 'share', PACKAGE, 'config'))
    here = os.path.dirname(os.path.abspath(__file__))
    places.append(os.path.join(here, '..', '..', 'share', PACKAGE, 'config'))  # pip --target
    places.append(os.path.join(here, '..', '..', 'config'))
    for place in places:
        candidate = os.path.join(place, name)
        if os.path.isfile(candidate):
            return os.path.normpath(candidate)
    raise FileNotFoundError(f'config file {name!r} not found in: {", ".join(places)}')


# Parameters every rclpy node has; a params file may set them.
STANDARD_PARAMETERS = ('use_sim_time', 'start_type_description_service')


def node_values(path: str, node: str) -> Dict[str, Any]:
    """Return the ros__parameters of the first entry of a params file for ``node``.

    The entry's key is the node's name, its fully qualified name, or a pattern such as
    ``/**/controller`` or ``/**``.  Raises ParameterError when the file holds none.
    """
    try:
        with open(path) as f:
            doc = yaml.safe_load(f) or {}
    except (OSError, yaml.YAMLError) as err:
        raise ParameterError('params file', path, f'a readable YAML file ({err})') from None
    if not isinstance(doc, dict):
        raise ParameterError('params file', path, 'a YAML mapping of node entries')
    for key, entry in doc.items():
        name = str(key).rstrip('/').rsplit('/', 1)[-1]
        if isinstance(entry, dict) and 'ros__parameters' in entry and name in (node, '**'):
            return dict(entry['ros__parameters'] or {})
    raise ParameterError('params file', path, f'a YAML with a <...>/{node}: '
                         'ros__parameters: entry')


def load_settings(path: str, node: str, specs: Sequence[ParamSpec],
                  settings: Callable[[Dict[str, Any]], Any]) -> Any:
    """Build a node's Settings from a params file exactly as the node would at start-up.

    Every key must name a parameter of the node (a typo is refused, as the node refuses it);
    keys not in the file take their defaults; the node's own validation applies.
    """
    values = node_values(path, node)
    unknown = unknown_keys(specs, values, STANDARD_PARAMETERS)
    if unknown:
        raise ParameterError('params file', path, f'keys of {node} only; unknown: '
                             f'{", ".join(unknown)}')
    merged = defaults(specs)
    merged.update({k: v for k, v in values.items() if k not in STANDARD_PARAMETERS})
    return settings(merged)
