"""uwmanip: TDE-NRLSMC control of an underwater manipulator (ament_python)."""

from glob import glob
import os
import xml.etree.ElementTree as ElementTree

from setuptools import find_packages, setup

PACKAGE = 'uwmanip'
# Version, maintainer, description and license are package.xml's, read once from it.
MANIFEST = ElementTree.parse(os.path.join(os.path.dirname(os.path.abspath(__file__)),
                                          'package.xml')).getroot()

# The Jazzy wheels from PyPI, for machines without ROS from apt (pinned here only).
ROS_FROM_PYPI = [
    'ros-rclpy==7.1.6',
    'ros-rmw-fastrtps-cpp==8.4.3',
    'ros-jazzy-common-interfaces==5.3.6',
]
# The study tools' extras (uwmanip_control/study/extras.py): numba makes the study fast,
# rosbags reads and writes rosbag2 without the ros2 CLI, matplotlib draws the figures.  The
# nodes need none of them.
STUDY = ['numba', 'matplotlib', 'rosbags']
TEST = STUDY + ['mcap', 'pytest', 'pytest-xdist', 'hypothesis', 'wheel', 'flake8', 'flake8-quotes',
                'flake8-import-order', 'flake8-builtins', 'flake8-comprehensions',
                'flake8-blind-except', 'pydocstyle']

NODES = {
    'mock_hardware': 'uwmanip_driver.mock.mock_hardware_node',
    'serial_driver': 'uwmanip_driver.serial_driver_node',
    'controller': 'uwmanip_control.controller_node',
    'trajectory': 'uwmanip_control.trajectory_node',
}

setup(
    name=PACKAGE,
    version=MANIFEST.findtext('version'),
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml', 'README.md']),
        ('share/' + PACKAGE + '/config', sorted(glob('config/*.yaml') + glob('config/*.urdf'))),
        ('share/' + PACKAGE + '/launch', sorted(glob('launch/*.launch.py'))),
    ],
    # What the nodes import (package.xml's exec_depend for rosdep says the same).
    install_requires=['setuptools', 'numpy', 'pyserial', 'PyYAML'],
    extras_require={'ros': ROS_FROM_PYPI, 'study': STUDY, 'test': TEST},
    zip_safe=True,
    maintainer=MANIFEST.find('maintainer').text,
    maintainer_email=MANIFEST.find('maintainer').get('email'),
    description=MANIFEST.findtext('description'),
    license=MANIFEST.findtext('license'),
    entry_points={
        'console_scripts': [f'{name} = {module}:main' for name, module in NODES.items()] + [
            'uwmanip-sim = uwmanip_control.study.sim:main',
            'uwmanip-bench = uwmanip_control.study.bench:main',
            'uwmanip-demo = uwmanip_control.study.demo:main',
            'uwmanip-analyze = uwmanip_control.study.analyze:main',
            'uwmanip-experiment = uwmanip_control.study.experiment:main',
            'uwmanip-docs = uwmanip_control.study.reference_docs:main',
        ],
    },
)
