"""The layers the folders show, enforced by scanning imports with ``ast`` (no importing).

Layers (a module's layer is its folder; each node has a layer of its own):

core (uwmanip_control/core): laws, TDE, trajectories, metrics, checks, parameter specs,
    hardware facts: numpy and YAML, nothing else of the project.
control_supervision (uwmanip_control/supervision): the controller's and the trajectory's
    watchdogs, reference, limits: the core only.
driver_supervision (uwmanip_driver/supervision): the host side of the protocol: the core
    and the link.
link (uwmanip_driver/link): the codec and the serial transport: the core and pyserial.
mock (uwmanip_driver/mock, but its node): the simulated arm: the core and the link.
ros (uwmanip_control/ros): the ROS glue: the core and rclpy.
node:<name> (each ``*_node.py``): wires its own supervision (or the mock) to ROS.
study (uwmanip_control/study): offline and ROS studies, the only user of the study extras
    (numba, matplotlib, rosbags); imported by nothing else.

The checker is tested too: each fixture in ``test/data/architecture`` breaks one rule as a
module at the path it names, and must be reported (with the scanner stubbed to see
nothing, or a package import dropped, they would not be).
"""

import ast
import functools
import os
import sys
from typing import Dict, List, Set, Tuple

import pytest

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), '..')
FIXTURES = os.path.join(os.path.dirname(os.path.abspath(__file__)), 'data', 'architecture')
OWN = ('uwmanip_control', 'uwmanip_driver')
ROS_TOP = {'rclpy', 'rcl_interfaces', 'builtin_interfaces', 'rosgraph_msgs', 'rosidl_runtime_py'}
STUDY_EXTRAS = {'numba', 'matplotlib', 'rosbags'}

# Layer -> the project layers it may import (besides itself).
ALLOWED: Dict[str, Set[str]] = {
    'top': set(),
    'core': set(),
    'control_supervision': {'core'},
    'driver_supervision': {'core', 'link'},
    'link': {'core'},
    'mock': {'core', 'link'},
    'ros': {'core'},
    'node:controller': {'core', 'control_supervision', 'ros'},
    'node:trajectory': {'core', 'control_supervision', 'ros'},
    'node:serial_driver': {'core', 'driver_supervision', 'link', 'ros'},
    'node:mock_hardware': {'core', 'link', 'mock', 'ros'},
    'study': {'core', 'control_supervision', 'driver_supervision', 'link', 'mock', 'ros',
              'node:controller', 'node:trajectory', 'node:mock_hardware',
              'node:serial_driver'},
}
# Layer -> third-party packages it may import (top-level names; ROS = rclpy and messages).
THIRD_PARTY: Dict[str, Set[str]] = {
    'top': set(),
    'core': {'numpy', 'yaml', 'ament_index_python'},
    'control_supervision': {'numpy'},
    'driver_supervision': {'numpy'},
    'link': {'numpy', 'serial'},
    'mock': {'numpy'},
    'ros': {'numpy', 'yaml', 'ament_index_python', 'ROS'},
    'study': {'numpy', 'yaml', 'ament_index_python', 'ROS'} | STUDY_EXTRAS,
}
for _name in ('controller', 'trajectory', 'serial_driver', 'mock_hardware'):
    THIRD_PARTY[f'node:{_name}'] = {'numpy', 'yaml', 'ament_index_python', 'ROS'}


def layer(module: str) -> str:
    """Return the layer of a project module (dotted; a package is its ``__init__``)."""
    parts = module.split('.')
    if parts[-1].endswith('_node'):
        return f'node:{parts[-1][:-5]}'
    if len(parts) < 2:
        return 'top'
    if parts[1] == 'supervision':
        return 'control_supervision' if parts[0] == 'uwmanip_control' else 'driver_supervision'
    return parts[1]


def _is_ros(top: str) -> bool:
    return top in ROS_TOP or top.endswith('_msgs') or top.endswith('_srvs')


def project_sources() -> Dict[str, str]:
    """Dotted module name -> source, for every module of the package (a package by name)."""
    out = {}
    for pkg in OWN:
        for dirpath, dirs, files in os.walk(os.path.join(ROOT, pkg)):
            dirs[:] = [d for d in dirs if d != '__pycache__']
            for f in files:
                if f.endswith('.py'):
                    rel = os.path.relpath(os.path.join(dirpath, f), ROOT)[:-3]
                    name = rel.replace(os.sep, '.')
                    if name.endswith('.__init__'):
                        name = name[:-len('.__init__')]
                    out[name] = open(os.path.join(dirpath, f)).read()
    return out


@functools.lru_cache(maxsize=None)  # the package's files, parsed once for every fixture
def scan(source: str, path: str) -> Tuple[Tuple[str, ...], bool]:
    """Return every name an import statement imports, anywhere in the file (``from a import
    b`` imports a.b), and whether the file has a relative import."""
    found: List[str] = []
    relative = False
    for node in ast.walk(ast.parse(source, path)):
        if isinstance(node, ast.Import):
            found.extend(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            relative = relative or node.level > 0
            if node.module:  # (``resolve`` finds the module a.b or, if b is a name, a)
                found.extend(f'{node.module}.{a.name}' for a in node.names)
    return tuple(found), relative


def resolve(name: str, modules: Set[str]) -> str:
    """The project module (or package) an imported name lands in: its longest prefix."""
    parts = name.split('.')
    for k in range(len(parts), 0, -1):
        candidate = '.'.join(parts[:k])
        if candidate in modules:
            return candidate
    return parts[0]


def violations(sources: Dict[str, str]) -> List[str]:
    """Every broken rule of ``sources`` (dotted name -> source), one line each."""
    modules = set(sources)
    out = []
    for module, source in sorted(sources.items()):
        mine = layer(module)
        if mine not in ALLOWED:
            out.append(f'{module}: layer {mine} has no rules here (a new node? add it)')
            continue
        names, relative = scan(source, module)
        if relative:
            out.append(f'{module}: a relative import')
        for name in names:
            top = name.split('.')[0]
            if top in OWN:
                target = resolve(name, modules)
                theirs = layer(target)
                if target == module or theirs == 'top' and name in OWN:
                    continue
                if theirs != mine and theirs not in ALLOWED[mine]:
                    out.append(f'{module} ({mine}) imports {target} ({theirs})')
            elif top not in sys.stdlib_module_names:
                kind = 'ROS' if _is_ros(top) else top
                if kind not in THIRD_PARTY[mine]:
                    out.append(f'{module} ({mine}) imports {top}')
    return sorted(set(out))


def fixtures() -> List[Tuple[str, str, str, str]]:
    """(file, module it stands for, the rule it breaks, source) of each fixture."""
    out = []
    for f in sorted(os.listdir(FIXTURES)):
        text = open(os.path.join(FIXTURES, f)).read()
        head = dict(line[2:].split(': ', 1) for line in text.splitlines()
                    if line.startswith('# ') and ': ' in line)
        out.append((f, head['as'], head['breaks'], text))
    return out


def test_the_package_keeps_its_layers():
    sources = project_sources()
    assert len(sources) > 60  # the scan sees the package
    edges = sum(len(scan(s, m)[0]) for m, s in sources.items())
    assert edges > 500  # and its imports
    assert violations(sources) == []


@pytest.mark.parametrize('fixture', fixtures(), ids=lambda f: f[0])
def test_each_broken_rule_is_reported(fixture):
    """A test of the test: the package plus one fixture module breaks exactly its rule."""
    name, module, rule, source = fixture
    sources = project_sources()
    sources[module] = source
    found = violations(sources)
    assert len(found) == 1 and rule in found[0], (name, found)


def test_every_layer_has_a_fixture_that_breaks_it():
    broken = {layer(module) for _, module, _, _ in fixtures()}
    assert broken >= {'core', 'control_supervision', 'driver_supervision', 'link', 'mock',
                      'ros', 'node:controller', 'node:serial_driver'}
