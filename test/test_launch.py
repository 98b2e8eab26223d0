"""The launch files in launch/: tested as source here, and built where launch_ros imports.

Without launch_ros (not on PyPI) they are read as source: each one parses and defines
``generate_launch_description``; every node it starts is an executable of this package
under its own name; every ``LaunchConfiguration`` it reads is declared, by it or by the
file it includes, and every argument it declares is read; every params file an argument
names by default exists and loads through its node's own specs, with the launch file's
overrides applied, exactly as the node would load it.
"""

import ast
import glob
import os
from typing import Any, Dict, List, NamedTuple

import pytest
import yaml

from uwmanip_control.core.params_file import load_settings
from uwmanip_control.supervision import controller_params, trajectory_params
from uwmanip_driver.mock import mock_params
from uwmanip_driver.supervision import driver_params

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), '..'))
LAUNCH = os.path.join(ROOT, 'launch')
LAUNCH_FILES = sorted(glob.glob(os.path.join(LAUNCH, '*.launch.py')))
SPECS = {'controller': (controller_params.SPECS, controller_params.Settings),
         'trajectory': (trajectory_params.SPECS, trajectory_params.Settings),
         'mock_hardware': (mock_params.SPECS, mock_params.Settings),
         'serial_driver': (driver_params.SPECS, driver_params.Settings)}
# The argument that names each node's params file.
PARAMS_ARGS = {'controller_params': 'controller', 'trajectory_params': 'trajectory',
               'mock_params': 'mock_hardware', 'driver_params': 'serial_driver'}
PORT = '/dev/serial/by-id/usb-FTDI_FT232R_USB_UART_XXXX-if00-port0'


class LaunchFile(NamedTuple):
    declared: Dict[str, ast.Call]  # DeclareLaunchArgument by name
    nodes: List[ast.Call]  # Node(...) and LifecycleNode(...) calls
    read: Dict[str, bool]  # LaunchConfiguration names read -> with a default of its own
    includes: List[str]  # the launch files it includes (file names)
    tree: ast.Module


def _name(node: ast.Call) -> str:
    f = node.func
    return f.id if isinstance(f, ast.Name) else f.attr if isinstance(f, ast.Attribute) else ''


def _kwargs(node: ast.Call) -> Dict[str, ast.AST]:
    return {k.arg: k.value for k in node.keywords if k.arg}


def parse(path: str) -> LaunchFile:
    tree = ast.parse(open(path).read(), path)
    out = LaunchFile({}, [], {}, [], tree)
    for node in ast.walk(tree):
        if not isinstance(node, ast.Call):
            continue
        name = _name(node)
        if name == 'DeclareLaunchArgument':
            out.declared[node.args[0].value] = node
        elif name in ('Node', 'LifecycleNode'):
            out.nodes.append(node)
        elif name == 'LaunchConfiguration':
            out.read[node.args[0].value] = 'default' in _kwargs(node)
        elif name == 'IncludeLaunchDescription':
            out.includes.extend(c.value for c in ast.walk(node) if isinstance(c, ast.Constant)
                                and str(c.value).endswith('.launch.py'))
    return out


FILES = {os.path.basename(p): parse(p) for p in LAUNCH_FILES}


def _setup_executables() -> List[str]:
    tree = ast.parse(open(os.path.join(ROOT, 'setup.py')).read())
    for node in ast.walk(tree):
        if isinstance(node, ast.Assign) and getattr(node.targets[0], 'id', '') == 'NODES':
            return [k.value for k in node.value.keys]
    raise AssertionError('setup.py has no NODES')


def _default(arg: ast.Call) -> Any:
    """An argument's default: a constant, or the file name of ``[config, 'x.yaml']``."""
    value = _kwargs(arg).get('default_value')
    if isinstance(value, ast.Constant):
        return value.value
    if isinstance(value, ast.Call) and _name(value) == 'PathJoinSubstitution':
        return value.args[0].elts[-1].value
    return None


def test_the_launch_files_and_setup_installs_them():
    assert sorted(FILES) == ['arm.launch.py', 'chain.launch.py', 'control.launch.py',
                             'mock.launch.py']
    setup = open(os.path.join(ROOT, 'setup.py')).read()
    assert "('share/' + PACKAGE + '/launch', sorted(glob('launch/*.launch.py')))" in setup


@pytest.mark.parametrize('name', sorted(FILES))
def test_a_launch_file_names_only_what_exists(name):
    f = FILES[name]
    assert any(isinstance(n, ast.FunctionDef) and n.name == 'generate_launch_description'
               for n in f.tree.body)
    assert 'ros2 launch uwmanip' in ast.get_docstring(f.tree)
    executables = _setup_executables()
    assert f.nodes
    for call in f.nodes:
        kw = _kwargs(call)
        assert kw['package'].value == 'uwmanip' and kw['executable'].value in executables
        assert kw['name'].value == kw['executable'].value  # the name its params files use
    assert all(i in FILES for i in f.includes), f.includes
    included = [FILES[i] for i in f.includes]
    known = set(f.declared).union(*(i.declared for i in included))
    undeclared = sorted(n for n, has_default in f.read.items()
                        if n not in known and not has_default)
    assert not undeclared, f'read but declared nowhere: {undeclared}'
    read = set(f.read).union(*(i.read for i in included))
    assert not sorted(set(f.declared) - read), 'declared but never read'
    for arg_name, arg in f.declared.items():
        assert 'description' in _kwargs(arg), arg_name


@pytest.mark.parametrize('name', sorted(FILES))
def test_every_default_params_file_loads_through_the_nodes_own_specs(name, tmp_path):
    """Each ``*_params`` argument's default file, with the overrides the file's nodes add
    (each override at its argument's default), as the node loads it."""
    f = FILES[name]
    for arg_name, node_name in PARAMS_ARGS.items():
        if arg_name not in f.declared:
            continue
        config = os.path.join(ROOT, 'config', _default(f.declared[arg_name]))
        doc = yaml.safe_load(open(config))
        (key,) = [k for k in doc if k.endswith(node_name)]
        for call in f.nodes:
            params = _kwargs(call)['parameters'].elts
            if _kwargs(call)['executable'].value == node_name and len(params) > 1:
                for k, v in zip(params[1].keys, params[1].values):
                    arg = v.args[0].value
                    value = _default(f.declared[arg]) if arg in f.declared else None
                    doc[key]['ros__parameters'][k.value] = \
                        PORT if value is None else yaml.safe_load(str(value))
        merged = tmp_path / f'{name}.{node_name}.yaml'
        merged.write_text(yaml.safe_dump(doc))
        specs, settings = SPECS[node_name]
        load_settings(str(merged), node_name, specs, settings)  # raises on a bad value or key


def test_the_real_arm_needs_its_port_and_starts_holding_on_the_link_gains():
    arm, control = FILES['arm.launch.py'], FILES['control.launch.py']
    assert 'default_value' not in _kwargs(arm.declared['port'])  # no port, no launch
    choices = _kwargs(control.declared['profile'])['choices']  # a module constant
    (profiles,) = [ast.literal_eval(n.value) for n in control.tree.body
                   if isinstance(n, ast.Assign) and n.targets[0].id == choices.id]
    assert _default(arm.declared['profile']) == 'hold' and 'hold' in profiles
    assert _default(arm.declared['controller_params']) == 'serial_link.yaml'
    assert [_kwargs(n)['executable'].value for n in arm.nodes] == ['serial_driver']
    assert arm.includes == ['control.launch.py']
    driver = yaml.safe_load(open(os.path.join(ROOT, 'config', 'serial_driver.yaml')))
    assert driver['/**/serial_driver']['ros__parameters']['autostart'] == 'inactive'
    # a person enables the real arm: autostart may not reach active from this file
    assert _default(arm.declared['autostart']) == 'inactive'
    assert _constant_list(arm, 'AUTOSTART') == ['unconfigured', 'inactive']


def _constant_list(f: LaunchFile, name: str) -> List[str]:
    (value,) = [ast.literal_eval(n.value) for n in f.tree.body
                if isinstance(n, ast.Assign) and n.targets[0].id == name]
    return value


def test_the_driver_is_launched_as_a_managed_node_with_its_own_autostart_choices():
    """launch_ros knows it as a lifecycle node (so ChangeState events reach it), and the
    files offer only the states the node's own spec allows."""
    from uwmanip_driver.supervision.driver_lifecycle import AUTOSTART_CHOICES
    for name in ('arm.launch.py', 'chain.launch.py'):
        f = FILES[name]
        (driver,) = [n for n in f.nodes if _kwargs(n)['executable'].value == 'serial_driver']
        assert _name(driver) == 'LifecycleNode' and 'namespace' in _kwargs(driver)
        assert set(_constant_list(f, 'AUTOSTART')) <= set(AUTOSTART_CHOICES)
    assert _constant_list(FILES['chain.launch.py'], 'AUTOSTART') == list(AUTOSTART_CHOICES)


@pytest.mark.parametrize('name', sorted(FILES))
def test_launch_ros_builds_the_description(name):
    """With launch_ros (ROS from apt): the file loads and its description is built."""
    pytest.importorskip('launch_ros', reason='launch_ros is not on PyPI (ROS from apt has '
                        'it): the launch files are checked as source above')
    from launch.launch_description_sources import PythonLaunchDescriptionSource
    source = PythonLaunchDescriptionSource(os.path.join(LAUNCH, name))
    assert source.try_get_launch_description_without_context().entities
