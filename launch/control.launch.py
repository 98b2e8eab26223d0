"""The controller and the trajectory, for an arm side started beside them.

Included by ``arm.launch.py``, ``mock.launch.py`` and ``chain.launch.py``, which start the
arm's side (the driver, the mock, or both on a pty); on its own,

    ros2 launch uwmanip control.launch.py controller_params:=/path/to/gains.yaml

starts the two against an arm side already running in the same namespace.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare

PROFILES = ['sine', 'setpoint', 'hold']


def generate_launch_description() -> LaunchDescription:
    config = PathJoinSubstitution([FindPackageShare('uwmanip'), 'config'])
    namespace = LaunchConfiguration('namespace')
    return LaunchDescription([
        DeclareLaunchArgument('namespace', default_value='',
                              description='namespace of the nodes (two arms: two)'),
        DeclareLaunchArgument('controller_params',
                              default_value=PathJoinSubstitution([config, 'controller.yaml']),
                              description='controller params file'),
        DeclareLaunchArgument('trajectory_params',
                              default_value=PathJoinSubstitution([config, 'trajectory.yaml']),
                              description='trajectory params file'),
        DeclareLaunchArgument('profile', default_value='sine', choices=PROFILES,
                              description='the trajectory profile to start with'),
        Node(package='uwmanip', executable='controller', name='controller',
             namespace=namespace, output='screen',
             parameters=[LaunchConfiguration('controller_params')]),
        Node(package='uwmanip', executable='trajectory', name='trajectory',
             namespace=namespace, output='screen',
             parameters=[LaunchConfiguration('trajectory_params'),
                         {'profile': LaunchConfiguration('profile')}]),
    ])
