"""The robot: base_bridge, arm_driver, trial_recorder, door_opener and robot_state_publisher
with config/hardware.yaml, then the lifecycle manager brings arm_driver, then base_bridge, to
active (config/bringup.yaml says so).

    ros2 launch atrv_bringup robot.launch.py [params_file:=my_hardware.yaml] [autostart:=false]
"""

from pathlib import Path

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, IncludeLaunchDescription
from launch.launch_description_sources import PythonLaunchDescriptionSource
from launch.substitutions import LaunchConfiguration

VARIANT = 'robot'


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
