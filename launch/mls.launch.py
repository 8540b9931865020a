"""ROS 2 launch file for a full ROS 2 Jazzy install: `ros2 launch mls mls.launch.py [sim:=false]`.

Starts the same nodes with the same parameters as `mls launch` (mls/graph.py is the one list):
the drivers, fusion, georef and the recorder, each with config/nodes.yaml and the system YAML.
Arguments: system_config (default: share/mls/config/system.yaml), params_file (default
share/mls/config/nodes.yaml), record (true/false), output (bag directory for the recorder).
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from mls.graph import DRIVERS, PROCESSING, RECORD_TOPICS, RECORDER


def generate_launch_description():
    share = get_package_share_directory("mls")
    system = LaunchConfiguration("system_config")
    params = LaunchConfiguration("params_file")
    actions = [
        DeclareLaunchArgument("system_config", default_value=os.path.join(share, "config", "system.yaml")),
        DeclareLaunchArgument("params_file", default_value=os.path.join(share, "config", "nodes.yaml")),
        DeclareLaunchArgument("record", default_value="true"),
        DeclareLaunchArgument("output", default_value=""),
    ]
    for spec in DRIVERS + PROCESSING:
        actions.append(Node(package="mls", executable=spec.executable, name=spec.name, output="screen",
                            parameters=[params, {"system_config": system}]))
    actions.append(Node(package="mls", executable=RECORDER.executable, name=RECORDER.name, output="screen",
                        parameters=[{"system_config": system, "output": LaunchConfiguration("output"),
                                     "topics": list(RECORD_TOPICS)}],
                        condition=IfCondition(LaunchConfiguration("record"))))
    return LaunchDescription(actions)
