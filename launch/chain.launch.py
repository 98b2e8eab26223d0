"""The serial chain without hardware: mock firmware on a pty, the real driver, the nodes.

mock_hardware plays the servo firmware on a pty at the link's baud, the real serial_driver
talks to it, and the controller (the link's gains) and the trajectory run as on the vehicle.

    ros2 launch uwmanip chain.launch.py

Everything between the host and the servos is what runs on the vehicle: the wire's rate,
the protocol, the driver's supervision.  The servos come up disabled, as real ones do;
enable them with ``ros2 lifecycle set /serial_driver activate`` (``autostart:=active`` does
it at start).
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, IncludeLaunchDescription
from launch.launch_description_sources import PythonLaunchDescriptionSource
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import LifecycleNode, Node
from launch_ros.substitutions import FindPackageShare


AUTOSTART = ['unconfigured', 'inactive', 'active']  # serial_driver's autostart choices


def generate_launch_description() -> LaunchDescription:
    share = FindPackageShare('uwmanip')
    config = PathJoinSubstitution([share, 'config'])
    namespace = LaunchConfiguration('namespace', default='')
    return LaunchDescription([
        DeclareLaunchArgument('port', default_value='/tmp/uwmanip_arm',
                              description='where the mock firmware puts its pty (a path '
                              'only it writes)'),
        DeclareLaunchArgument('baud', default_value='9600', description='the link [bit/s]'),
        DeclareLaunchArgument('autostart', default_value='inactive', choices=AUTOSTART,
                              description="the driver's lifecycle state at start (active: "
                              'the servos enabled)'),
        DeclareLaunchArgument('mock_params',
                              default_value=PathJoinSubstitution([config, 'mock_hardware.yaml']),
                              description='mock_hardware params file'),
        DeclareLaunchArgument('driver_params',
                              default_value=PathJoinSubstitution([config, 'serial_driver.yaml']),
                              description='serial_driver params file'),
        # control.launch.py's own argument, with the link's default
        DeclareLaunchArgument('controller_params',
                              default_value=PathJoinSubstitution([config, 'serial_link.yaml']),
                              description='controller params file (the link-tuned gains)'),
        Node(package='uwmanip', executable='mock_hardware', name='mock_hardware',
             namespace=namespace, output='screen',
             parameters=[LaunchConfiguration('mock_params'),
                         {'serial_port': LaunchConfiguration('port'),
                          'baud': LaunchConfiguration('baud')}]),
        LifecycleNode(package='uwmanip', executable='serial_driver', name='serial_driver',
                      namespace=namespace, output='screen',
                      parameters=[LaunchConfiguration('driver_params'),
                                  {'port': LaunchConfiguration('port'),
                                   'baud': LaunchConfiguration('baud'),
                                   'autostart': LaunchConfiguration('autostart')}]),
        IncludeLaunchDescription(PythonLaunchDescriptionSource(
            PathJoinSubstitution([share, 'launch', 'control.launch.py']))),
    ])
