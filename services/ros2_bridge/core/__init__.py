"""Pure ROS 2 bridge logic: the ROS 2 message types, conversions, the operator rules (no DDS, no Zenoh)."""

from .convert import (
    Frames,
    cloud_payload,
    cloud_points,
    goal_from_pose,
    joy_to_state,
    lidar_static_tf,
    lidar_to_cloud,
    obstacles_to_markers,
    odometry_tf,
    odometry_to_ros,
    path_to_ros,
    quaternion_yaw,
    ros_time,
    status_to_ros,
    twist_to_command,
    yaw_quaternion,
)
from .errors import RosInputError
from .operator import ROS_JOY_MAPPING, OperatorCommand, RosOperator

__all__ = [
    "Frames",
    "RosInputError",
    "RosOperator",
    "ROS_JOY_MAPPING",
    "OperatorCommand",
    "cloud_payload",
    "cloud_points",
    "goal_from_pose",
    "joy_to_state",
    "lidar_static_tf",
    "lidar_to_cloud",
    "obstacles_to_markers",
    "odometry_tf",
    "odometry_to_ros",
    "path_to_ros",
    "quaternion_yaw",
    "ros_time",
    "status_to_ros",
    "twist_to_command",
    "yaw_quaternion",
]
