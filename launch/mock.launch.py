"""The arm simulated: mock_hardware (plant, waves, servos at 1 kHz), controller, trajectory.

    ros2 launch uwmanip mock.launch.py

No hardware: the mock's servos take torque at once, so the loop closes as it starts (the
paper's Section 4.3 sine by default, ``profile:=hold`` or ``setpoint`` otherwise).
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, IncludeLaunchDescription
from launch.launch_description_sources import PythonLaunchDescriptionSource
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare


def generate_launch_description() -> LaunchDescription:
    share = FindPackageShare('uwmanip')
    config = PathJoinSubstitution([share, 'config'])
    return LaunchDescription([
        DeclareLaunchArgument('mock_params',
                              default_value=PathJoinSubstitution([config, 'mock_hardware.yaml']),
                              description='mock_hardware params file'),
        Node(package='uwmanip', executable='mock_hardware', name='mock_hardware',
             namespace=LaunchConfiguration('namespace', default=''), output='screen',
             parameters=[LaunchConfiguration('mock_params')]),
        IncludeLaunchDescription(PythonLaunchDescriptionSource(
            PathJoinSubstitution([share, 'launch', 'control.launch.py']))),
    ])
