"""package.xml declares, by rosdep keys that exist, exactly what the nodes import.

``rosdep install --from-paths src --ignore-src`` fails on a key rosdep does not know, so
every ``<*depend>`` must be in KNOWN_KEYS: keys checked against the rosdep database
(ROS packages of Jazzy, and rosdistro's python.yaml / base.yaml entries).  Every module the
four nodes can load imports from outside the standard library maps to a declared
exec_depend, and every exec_depend is such an import; the study's extras are not there.
"""

import ast
import os
import sys
import xml.etree.ElementTree as ET

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), '..'))
# rosdep keys known to resolve on Ubuntu 24.04 for Jazzy (checked by hand, see docstring).
KNOWN_KEYS = {
    'rclpy', 'sensor_msgs', 'std_msgs', 'trajectory_msgs', 'diagnostic_msgs', 'std_srvs',
    'geometry_msgs',
    'rosgraph_msgs', 'rcl_interfaces', 'builtin_interfaces', 'ament_index_python',
    'ament_flake8', 'ament_pep257', 'launch', 'launch_ros', 'python3-numpy', 'python3-serial',
    'python3-yaml',
    'python3-pytest', 'python3-hypothesis',
}
# Top-level import name -> the key that provides it.
IMPORT_KEYS = {
    'rclpy': 'rclpy', 'numpy': 'python3-numpy', 'serial': 'python3-serial',
    'yaml': 'python3-yaml',
    'ament_index_python': 'ament_index_python', 'sensor_msgs': 'sensor_msgs',
    'std_msgs': 'std_msgs', 'trajectory_msgs': 'trajectory_msgs',
    'diagnostic_msgs': 'diagnostic_msgs', 'std_srvs': 'std_srvs', 'rosgraph_msgs': 'rosgraph_msgs',
    'rcl_interfaces': 'rcl_interfaces', 'builtin_interfaces': 'builtin_interfaces',
    'rosidl_runtime_py': 'rclpy', 'ament_flake8': 'ament_flake8', 'ament_pep257': 'ament_pep257',
    'launch': 'launch', 'launch_ros': 'launch_ros', 'geometry_msgs': 'geometry_msgs',
}
OWN = {'uwmanip_control', 'uwmanip_driver'}


def _declared():
    tree = ET.parse(os.path.join(ROOT, 'package.xml'))
    return [(el.tag, el.text.strip()) for el in tree.getroot() if el.tag.endswith('depend')]


ROSDEP = os.path.join(ROOT, 'test', 'data', 'rosdep_keys.yaml')


def test_every_known_key_resolves_in_rosdistro_and_none_is_pip_only():
    """KNOWN_KEYS against rosdistro's own entries (test/data/rosdep_keys.yaml, with its
    source and date): a python3-* key resolves to apt packages on Ubuntu, a ROS key is a
    package of a Jazzy release repository."""
    import yaml
    data = yaml.safe_load(open(ROSDEP))
    for key in sorted(KNOWN_KEYS):
        if key.startswith('python3-'):
            ubuntu = data['python'][key]['ubuntu']
            assert isinstance(ubuntu, list) and ubuntu, (key, ubuntu)  # apt, not pip
        else:
            assert data['jazzy'].get(key), f'{key}: not a Jazzy package'
    assert 'pip' in data['python']['python3-rosbags-pip']['ubuntu']
    assert 'python3-rosbags-pip' not in KNOWN_KEYS


def test_every_dependency_is_a_known_rosdep_key():
    unknown = sorted(key for _, key in _declared() if key not in KNOWN_KEYS)
    assert not unknown, f'not rosdep keys (rosdep install would fail): {unknown}'


NODE_MODULES = ('uwmanip_control.controller_node', 'uwmanip_control.trajectory_node',
                'uwmanip_driver.serial_driver_node', 'uwmanip_driver.mock.mock_hardware_node')
STUDY_EXTRAS = {'numba', 'matplotlib', 'rosbags'}  # setup.py's 'study' extra


def _path(module: str) -> str:
    base = os.path.join(ROOT, *module.split('.'))
    return base + '.py' if os.path.exists(base + '.py') else os.path.join(base, '__init__.py')


def _imports(module: str):
    """Every module an import statement of ``module`` names (anywhere in the file)."""
    tree = ast.parse(open(_path(module)).read())
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            yield from (a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            yield node.module
            for a in node.names:
                name = f'{node.module}.{a.name}'
                if os.path.exists(os.path.join(ROOT, *name.split('.')) + '.py'):
                    yield name


def node_third_party():
    """Top-level third-party imports of everything the four nodes can load: {top: file}."""
    seen, todo, found = set(), list(NODE_MODULES), {}
    while todo:
        module = todo.pop()
        if module in seen:
            continue
        seen.add(module)
        for name in _imports(module):
            top = name.split('.')[0]
            if top in OWN:
                parts = name.split('.')
                for k in range(2, len(parts) + 1):  # the package __init__s on the way too
                    prefix = '.'.join(parts[:k])
                    if os.path.exists(_path(prefix)):
                        todo.append(prefix)
            elif top not in sys.stdlib_module_names:
                found.setdefault(top, _path(module))
    return found


def launch_third_party():
    """Top-level imports of the launch files (launch/*.launch.py): {top: file}."""
    import glob
    found = {}
    for path in sorted(glob.glob(os.path.join(ROOT, 'launch', '*.launch.py'))):
        for node in ast.walk(ast.parse(open(path).read(), path)):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else \
                [node.module] if isinstance(node, ast.ImportFrom) and node.module else []
            for name in names:
                top = name.split('.')[0]
                if top not in sys.stdlib_module_names:
                    found.setdefault(top, path)
    return found


def test_package_xml_declares_exactly_what_the_nodes_import():
    """The vehicle installs what the nodes and the launch files import: no more (the
    study's extras are not exec_depends: numba and matplotlib pull 69 packages on Debian, a
    pip key blocks the build farm), no less."""
    declared = {key for tag, key in _declared() if tag == 'exec_depend'}
    imported = {**node_third_party(), **launch_third_party()}
    missing = sorted(f'{top} ({where})' for top, where in imported.items()
                     if IMPORT_KEYS.get(top) not in declared)
    assert not missing, f'node imports without an exec_depend: {missing}'
    needed = {IMPORT_KEYS[top] for top in imported}
    assert declared == needed, f'exec_depends no node imports: {sorted(declared - needed)}'
    assert not STUDY_EXTRAS & set(imported), 'a node or a launch file imports a study extra'


def test_the_study_imports_only_the_runtime_and_its_extras():
    """A study module may import the study extras, which setup.py offers as 'study'."""
    setup = open(os.path.join(ROOT, 'setup.py')).read()
    assert "STUDY = ['numba', 'matplotlib', 'rosbags']" in setup
    runtime = set(node_third_party())
    study = os.path.join(ROOT, 'uwmanip_control', 'study')
    for f in sorted(os.listdir(study)):
        if f.endswith('.py'):
            for name in _imports(f'uwmanip_control.study.{f[:-3]}'):
                top = name.split('.')[0]
                if top not in OWN and top not in sys.stdlib_module_names:
                    assert top in runtime | STUDY_EXTRAS, (f, top)


def test_the_license_file_matches_the_declared_license():
    tree = ET.parse(os.path.join(ROOT, 'package.xml'))
    assert tree.getroot().find('license').text == 'Apache-2.0'
    text = open(os.path.join(ROOT, 'LICENSE')).read()
    assert 'Apache License' in text and 'Version 2.0' in text


def test_the_version_and_the_changelog_agree_and_setup_reads_the_manifest():
    """One version, package.xml's: setup.py reads it (and the maintainer, the description,
    the license), and CHANGELOG.rst's newest section is that version, in the ROS format."""
    import re
    root = ET.parse(os.path.join(ROOT, 'package.xml')).getroot()
    version = root.findtext('version')
    changelog = open(os.path.join(ROOT, 'CHANGELOG.rst')).read()
    sections = re.findall(r'^(\d+\.\d+\.\d+) \((\d{4}-\d\d-\d\d)\)\n-+\n', changelog, re.M)
    assert sections and sections[0][0] == version, (sections[:1], version)
    setup = open(os.path.join(ROOT, 'setup.py')).read()
    assert "version=MANIFEST.findtext('version')" in setup
    assert "maintainer_email=MANIFEST.find('maintainer').get('email')" in setup
    email = root.find('maintainer').get('email')
    assert '@' in email and not email.endswith('@example.com'), email
    assert root.findtext('description').count('. ') == 0  # one sentence
