"""Launch the cropweed_ros segmenter with config/segmenter.yaml and the Fast DDS SHM profile.

    ros2 launch cropweed_ros segmenter.launch.py [params_file:=FILE] [use_fastdds_profile:=true]
        [NAME:=VALUE ...]

Every node parameter (config/segmenter.yaml, docs/node.md) is a launch argument of the same name,
e.g. ``camera_height:=0.85 policy:=lockstep model_path:=/path/model.pt``. An argument left unset
(empty) keeps the params file's value; a set one is typed like the parameter's default and checked
before the node starts (``ros2 launch ... --show-args`` lists them all).
"""
from __future__ import annotations

import dataclasses
import os

from ament_index_python.packages import get_package_share_directory
from launch.actions import DeclareLaunchArgument, OpaqueFunction, SetEnvironmentVariable
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from cropweed_ros.ros.params import PARAM_SPECS, SegmenterParams, parse_override
from launch import LaunchDescription

PARAMETERS = [f.name for f in dataclasses.fields(SegmenterParams)]


def _segmenter(context, *args, **kwargs):  # type: ignore[no-untyped-def]
    """The node, with the params file and only the parameters given on the command line."""
    overrides = {}
    for name in PARAMETERS:
        text = LaunchConfiguration(name).perform(context)
        if text != "":
            overrides[name] = parse_override(name, text)  # ConfigError names a bad value
    params_file = LaunchConfiguration("params_file").perform(context)
    return [Node(package="cropweed_ros", executable="segmenter", name="segmenter", output="screen",
                 parameters=[params_file, overrides])]


def generate_launch_description() -> LaunchDescription:
    share = get_package_share_directory("cropweed_ros")
    defaults = SegmenterParams()
    return LaunchDescription([
        DeclareLaunchArgument("params_file", default_value=os.path.join(share, "config", "segmenter.yaml"),
                              description="ROS parameters file of the segmenter node"),
        DeclareLaunchArgument("use_fastdds_profile", default_value="true",
                              description="use config/fastdds_shm.xml (large SHM segment, readers that "
                                          "free each sample once taken)"),
        *[DeclareLaunchArgument(name, default_value="",
                                description=f"{PARAM_SPECS[name].description} (empty: the params file's "
                                            f"value; default {getattr(defaults, name)!r})")
          for name in PARAMETERS],
        SetEnvironmentVariable("FASTRTPS_DEFAULT_PROFILES_FILE",
                               os.path.join(share, "config", "fastdds_shm.xml"),
                               condition=IfCondition(LaunchConfiguration("use_fastdds_profile"))),
        # without it rmw_fastrtps ignores the profile's reader memory policy
        SetEnvironmentVariable("RMW_FASTRTPS_USE_QOS_FROM_XML", "1",
                               condition=IfCondition(LaunchConfiguration("use_fastdds_profile"))),
        OpaqueFunction(function=_segmenter),
    ])
