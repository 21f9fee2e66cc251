"""The simulated robot: sim_world and the robot's nodes with config/sim.yaml (robot_state_publisher
where it is installed), then the lifecycle manager brings the drivers to active.

    ros2 launch atrv_bringup sim.launch.py [params_file:=FILE] [autostart:=false]

For trials in simulation use `door_trials demo`: it also makes sim_world's spawn pose agree
with door_opener's door pose.
"""

from pathlib import Path

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, IncludeLaunchDescription
from launch.launch_description_sources import PythonLaunchDescriptionSource
from launch.substitutions import LaunchConfiguration

VARIANT = 'sim'


def generate_launch_description() -> LaunchDescription:
    return LaunchDescription([
        DeclareLaunchArgument('params_file', default_value='',
                              description="params for every node ('' = the installed file)"),
        DeclareLaunchArgument('autostart', default_value='true',
                              description='the lifecycle manager brings the drivers up at once'),
        IncludeLaunchDescription(
            PythonLaunchDescriptionSource(str(Path(__file__).with_name('bringup.launch.py'))),
            launch_arguments={'variant': VARIANT,
                              'params_file': LaunchConfiguration('params_file'),
                              'autostart': LaunchConfiguration('autostart')}.items()),
    ])
