"""package.xml declares every dependency by a rosdep key that exists, and nothing else.

``rosdep install --from-paths src --ignore-src`` fails on a key rosdep does not know, so
every ``<*depend>`` must be in KNOWN_KEYS: keys checked against the rosdep database
(ROS packages of Jazzy, and rosdistro's python.yaml / base.yaml entries).  Every module the
package imports from outside the standard library must map to a declared key.
"""

import ast
import os
import sys
import xml.etree.ElementTree as ET

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), '..'))
# rosdep keys known to resolve on Ubuntu 24.04 for Jazzy (checked by hand, see docstring).
KNOWN_KEYS = {
    'rclpy', 'sensor_msgs', 'std_msgs', 'trajectory_msgs', 'diagnostic_msgs', 'std_srvs',
    'rosgraph_msgs', 'rcl_interfaces', 'builtin_interfaces', 'ament_index_python',
    'ament_flake8', 'ament_pep257', 'python3-numpy', 'python3-numba', 'python3-serial',
    'python3-matplotlib', 'python3-yaml', 'python3-pytest', 'python3-hypothesis',
    'python3-rosbags-pip',
}
# Top-level import name -> the key that provides it.
IMPORT_KEYS = {
    'rclpy': 'rclpy', 'numpy': 'python3-numpy', 'numba': 'python3-numba',
    'serial': 'python3-serial',
    'matplotlib': 'python3-matplotlib', 'yaml': 'python3-yaml', 'rosbags': 'python3-rosbags-pip',
    'ament_index_python': 'ament_index_python', 'sensor_msgs': 'sensor_msgs',
    'std_msgs': 'std_msgs', 'trajectory_msgs': 'trajectory_msgs',
    'diagnostic_msgs': 'diagnostic_msgs', 'std_srvs': 'std_srvs', 'rosgraph_msgs': 'rosgraph_msgs',
    'rcl_interfaces': 'rcl_interfaces', 'builtin_interfaces': 'builtin_interfaces',
    'rosidl_runtime_py': 'rclpy', 'ament_flake8': 'ament_flake8', 'ament_pep257': 'ament_pep257',
}
OWN = {'uwmanip_control', 'uwmanip_driver'}


def _declared():
    tree = ET.parse(os.path.join(ROOT, 'package.xml'))
    return [(el.tag, el.text.strip()) for el in tree.getroot() if el.tag.endswith('depend')]


def test_every_dependency_is_a_known_rosdep_key():
    unknown = sorted(key for _, key in _declared() if key not in KNOWN_KEYS)
    assert not unknown, f'not rosdep keys (rosdep install would fail): {unknown}'


def test_every_third_party_import_is_declared():
    declared = {key for _, key in _declared()}
    missing = set()
    for pkg in OWN:
        for dirpath, _, files in os.walk(os.path.join(ROOT, pkg)):
            for f in files:
                if not f.endswith('.py'):
                    continue
                tree = ast.parse(open(os.path.join(dirpath, f)).read())
                for node in ast.walk(tree):
                    mods = [a.name for a in node.names] if isinstance(node, ast.Import) else \
                        [node.module] if isinstance(node, ast.ImportFrom) and node.module \
                        else []
                    for m in mods:
                        top = m.split('.')[0]
                        if top in OWN or top in sys.stdlib_module_names:
                            continue
                        key = IMPORT_KEYS.get(top)
                        if key is None or key not in declared:
                            missing.add(f'{top} ({os.path.join(dirpath, f)})')
    assert not missing, f'imports without a package.xml dependency: {sorted(missing)}'


def test_the_license_file_matches_the_declared_license():
    tree = ET.parse(os.path.join(ROOT, 'package.xml'))
    assert tree.getroot().find('license').text == 'Apache-2.0'
    text = open(os.path.join(ROOT, 'LICENSE')).read()
    assert 'Apache License' in text and 'Version 2.0' in text
