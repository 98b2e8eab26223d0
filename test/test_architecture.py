"""The layers the folders show, enforced by scanning imports with ``ast`` (no importing).

core (uwmanip_control/core): laws, TDE, trajectories, metrics, checks, parameter specs,
    hardware facts; imports nothing of ROS and nothing else of the project.
supervision (uwmanip_*/supervision): watchdogs, reference hold, limits, the host side of the
    protocol; the core and the codec only, no ROS.
link (uwmanip_driver/link): the codec and the serial transport; the core only, no ROS.
mock (uwmanip_driver/mock): the simulated arm; no ROS except its node.
ros (uwmanip_control/ros): the ROS glue; no node, mock or study.
study (uwmanip_control/study): offline and ROS studies; imported by nothing else.
nodes: the ``*_node.py`` modules, the only other place where rclpy may be imported.
"""

import ast
import os
from typing import Dict, List, Set

import pytest

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), '..')
ROS_TOP = {'rclpy', 'rcl_interfaces', 'builtin_interfaces', 'rosgraph_msgs', 'rosbags'}


def _is_ros(module: str) -> bool:
    top = module.split('.')[0]
    return top in ROS_TOP or top.endswith('_msgs') or top.endswith('_srvs')


def _modules() -> Dict[str, str]:
    """Dotted module name -> path, for every project module."""
    out = {}
    for pkg in ('uwmanip_control', 'uwmanip_driver'):
        for dirpath, _, files in os.walk(os.path.join(ROOT, pkg)):
            for f in files:
                if f.endswith('.py'):
                    rel = os.path.relpath(os.path.join(dirpath, f), ROOT)[:-3]
                    out[rel.replace(os.sep, '.')] = os.path.join(dirpath, f)
    return out


MODULES = _modules()


def _imports(path: str) -> Set[str]:
    """Every module an import statement names, anywhere in the file."""
    tree = ast.parse(open(path).read(), path)
    found: Set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            assert node.level == 0, f'{path}: relative import'
            found.add(node.module)
            for a in node.names:  # `from pkg import module` names a module too
                if f'{node.module}.{a.name}' in MODULES:
                    found.add(f'{node.module}.{a.name}')
    return found


def layer(module: str) -> str:
    parts = module.split('.')
    if parts[-1].endswith('_node'):
        return 'node'
    if len(parts) >= 3:
        return parts[1]  # core, supervision, link, mock, ros, study
    return 'top'


ALLOWED = {
    'core': {'core'},
    'supervision': {'core', 'link', 'supervision'},
    'link': {'core', 'link'},
    'mock': {'core', 'link', 'mock'},
    'ros': {'core', 'ros'},
    'study': {'core', 'supervision', 'link', 'mock', 'ros', 'study', 'node'},
    'node': {'core', 'supervision', 'link', 'mock', 'ros'},
    'top': set(),
}


def _project(imports: Set[str]) -> List[str]:
    return sorted(m for m in imports if m.split('.')[0] in ('uwmanip_control', 'uwmanip_driver')
                  and m in MODULES)


@pytest.mark.parametrize('module', sorted(MODULES))
def test_layer_imports_only_lower_layers(module):
    mine = layer(module)
    bad = [m for m in _project(_imports(MODULES[module]))
           if layer(m) not in ALLOWED[mine] and m.rsplit('.', 1)[0] != module.rsplit('.', 1)[0]]
    assert not bad, f'{module} ({mine}) must not import {bad}'


@pytest.mark.parametrize('module', sorted(MODULES))
def test_only_nodes_ros_glue_and_study_import_ros(module):
    ros = sorted(m for m in _imports(MODULES[module]) if _is_ros(m))
    if layer(module) in ('node', 'ros', 'study'):
        return
    assert not ros, f'{module} ({layer(module)}) imports ROS: {ros}'


def test_core_imports_neither_driver_nor_other_layers():
    for module, path in MODULES.items():
        if layer(module) == 'core':
            other = [m for m in _project(_imports(path))
                     if not m.startswith('uwmanip_control.core')]
            assert not other, f'{module} imports {other}'


def test_driver_outside_the_mock_imports_nothing_of_it():
    for module, path in MODULES.items():
        if module.startswith('uwmanip_driver.') and layer(module) != 'mock' and \
                not module.startswith('uwmanip_driver.mock.'):
            mock = [m for m in _project(_imports(path)) if m.startswith('uwmanip_driver.mock')]
            assert not mock, f'{module} imports the mock: {mock}'


def test_nothing_outside_the_study_imports_it():
    for module, path in MODULES.items():
        if not module.startswith('uwmanip_control.study'):
            study = [m for m in _project(_imports(path)) if m.startswith('uwmanip_control.study')]
            assert not study, f'{module} imports the study: {study}'


def test_the_scan_sees_a_violation():
    """The checks above are not vacuous: a core module that imports rclpy is caught."""
    tree_imports = {'rclpy.node', 'uwmanip_driver.link.protocol'}
    assert any(_is_ros(m) for m in tree_imports)
    assert layer('uwmanip_driver.link.protocol') not in ALLOWED['core']
    assert layer('uwmanip_driver.mock.mock_hardware_node') == 'node'
    assert layer('uwmanip_control.core.tde') == 'core'
