"""One variant of config/bringup.yaml: its nodes with the variant's params file, then the
lifecycle manager, which configures and then activates the lifecycle nodes in order.

    ros2 launch atrv_bringup bringup.launch.py variant:=robot [params_file:=FILE] [autostart:=false]

robot.launch.py and sim.launch.py include this file with their variant. An optional node
(robot_state_publisher in sim) whose package is not installed is left out, and said so.
"""

from ament_index_python.packages import (
    PackageNotFoundError,
    get_package_prefix,
    get_package_share_directory,
)
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, LogInfo, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from atrv_bringup.description import launch_entries, load_bringup, robot_description_xml
from atrv_common.config_files import config_file


def _installed(node) -> bool:
    try:
        get_package_prefix(node.package)
        urdf = node.robot_description_file(get_package_share_directory)
    except PackageNotFoundError:
        return False
    return urdf is None or urdf.is_file()


def _nodes(context):
    bringup = load_bringup(LaunchConfiguration('variant').perform(context)).installed(_installed)
    params_file = (LaunchConfiguration('params_file').perform(context)
                   or str(config_file(bringup.params_file)))
    autostart = LaunchConfiguration('autostart').perform(context).lower() in ('true', '1')
    actions = [LogInfo(msg=f'{name}: not installed, left out') for name in bringup.skipped]
    for entry in launch_entries(bringup, params_file, autostart, get_package_share_directory):
        parameters = [*entry.params_files, dict(entry.parameters)]
        if entry.robot_description is not None:
            parameters.append({'robot_description':
                               robot_description_xml(entry.robot_description, params_file)})
        actions.append(Node(package=entry.package, executable=entry.executable,
                            name=entry.name, parameters=parameters, output='screen'))
    return actions


def generate_launch_description() -> LaunchDescription:
    return LaunchDescription([
        DeclareLaunchArgument('variant', description='a variant of bringup.yaml: robot, sim'),
        DeclareLaunchArgument('params_file', default_value='',
                              description="params for every node ('' = the variant's "
                                          'installed file)'),
        DeclareLaunchArgument('autostart', default_value='true',
                              description='the lifecycle manager brings the drivers up at once'),
        OpaqueFunction(function=_nodes),
    ])
