"""The real arm: serial_driver on the servo electronics, controller and trajectory.

    ros2 launch uwmanip arm.launch.py port:=/dev/serial/by-id/usb-FTDI_..._port0

The driver is a managed node: it configures itself (the port opened, the board's VERSION
checked) and waits, the servos disabled, until an operator activates it (``ros2 lifecycle
set /serial_driver activate``); ``autostart:=unconfigured`` leaves every transition to a
lifecycle manager.  The controller takes the gains tuned for the 9600 bps link
(``serial_link.yaml``) and the trajectory starts with ``profile:=hold`` (the reference
holds where the arm is) unless told otherwise.  Every params file and the namespace are
arguments (``ros2 launch uwmanip arm.launch.py --show-args``).
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, IncludeLaunchDescription
from launch.launch_description_sources import PythonLaunchDescriptionSource
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import LifecycleNode
from launch_ros.substitutions import FindPackageShare


# serial_driver's autostart choices but active: a person enables the real arm
AUTOSTART = ['unconfigured', 'inactive']


def generate_launch_description() -> LaunchDescription:
    share = FindPackageShare('uwmanip')
    config = PathJoinSubstitution([share, 'config'])
    return LaunchDescription([
        DeclareLaunchArgument('port', description="the servo electronics' serial port, "
                              'by its stable path: /dev/serial/by-id/...'),
        DeclareLaunchArgument('autostart', default_value='inactive', choices=AUTOSTART,
                              description="the driver's lifecycle state at start "
                              '(unconfigured: a lifecycle manager drives it)'),
        DeclareLaunchArgument('driver_params',
                              default_value=PathJoinSubstitution([config, 'serial_driver.yaml']),
                              description='serial_driver params file'),
        # control.launch.py's own arguments, with this arm's defaults
        DeclareLaunchArgument('controller_params',
                              default_value=PathJoinSubstitution([config, 'serial_link.yaml']),
                              description='controller params file (the link-tuned gains)'),
        DeclareLaunchArgument('profile', default_value='hold',
                              description='the trajectory profile to start with'),
        LifecycleNode(package='uwmanip', executable='serial_driver', name='serial_driver',
                      namespace=LaunchConfiguration('namespace', default=''), output='screen',
                      parameters=[LaunchConfiguration('driver_params'),
                                  {'port': LaunchConfiguration('port'),
                                   'autostart': LaunchConfiguration('autostart')}]),
        IncludeLaunchDescription(PythonLaunchDescriptionSource(
            PathJoinSubstitution([share, 'launch', 'control.launch.py']))),
    ])
