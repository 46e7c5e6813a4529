"""Launch the cropweed_ros segmenter with config/segmenter.yaml and the Fast DDS SHM profile.

    ros2 launch cropweed_ros segmenter.launch.py [params_file:=FILE] [model_path:=FILE]
        [policy:=latest|lockstep] [input_mode:=rgbn|separate] [use_fastdds_profile:=true]
"""
from __future__ import annotations

import os

from ament_index_python.packages import get_package_share_directory
from launch.actions import DeclareLaunchArgument, SetEnvironmentVariable
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from launch import LaunchDescription


def generate_launch_description() -> LaunchDescription:
    share = get_package_share_directory("cropweed_ros")
    params_file = LaunchConfiguration("params_file")
    overrides = {name: LaunchConfiguration(name) for name in ("policy", "input_mode")}
    model_path = LaunchConfiguration("model_path")
    return LaunchDescription([
        DeclareLaunchArgument("params_file", default_value=os.path.join(share, "config", "segmenter.yaml"),
                              description="ROS parameters file of the segmenter node"),
        DeclareLaunchArgument("model_path", default_value="",
                              description="model artifact; empty = the shipped model"),
        DeclareLaunchArgument("policy", default_value="latest", description="latest | lockstep"),
        DeclareLaunchArgument("input_mode", default_value="rgbn", description="rgbn | separate"),
        DeclareLaunchArgument("use_fastdds_profile", default_value="true",
                              description="use config/fastdds_shm.xml (large SHM segment)"),
        SetEnvironmentVariable("FASTRTPS_DEFAULT_PROFILES_FILE",
                               os.path.join(share, "config", "fastdds_shm.xml"),
                               condition=IfCondition(LaunchConfiguration("use_fastdds_profile"))),
        Node(package="cropweed_ros", executable="segmenter", name="segmenter", output="screen",
             parameters=[params_file, {"model_path": model_path, **overrides}]),
    ])
