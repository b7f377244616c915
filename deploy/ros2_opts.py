"""``tandem up --ros2 [--ros-domain-id N]``: the ROS 2 bridge's flags, checks and placeholders.

``--ros2`` turns on the stack's services marked ``only_with = "ros2"`` (the ``ros2_bridge``);
``--operator ros2`` makes ROS 2's ``/cmd_vel`` and ``/joy`` the operator: the bridge then
publishes ``teleop/command`` and the stack's teleop service (``not_with = "ros2_operator"``)
is not started. The domain id defaults to ``$ROS_DOMAIN_ID``, else 0, as in ROS 2.
"""

from __future__ import annotations

import argparse
import os

__all__ = ["add_ros2_args", "ros2_error", "ros2_options", "ros2_placeholders", "ros_domain_id"]


def add_ros2_args(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("ROS 2 (docs/ros2.md)")
    g.add_argument(
        "--ros2",
        action="store_true",
        help="start the ros2_bridge: ROS 2 topics over DDS (/odom, /tf, /scan, /planner/path, /planner/status, "
        "/obstacles, /clock; in /goal_pose, and /cmd_vel and /joy with --operator ros2)",
    )
    g.add_argument(
        "--ros-domain-id",
        type=int,
        default=None,
        metavar="N",
        help="ROS_DOMAIN_ID of the ROS 2 machines, 0-232 (default: $ROS_DOMAIN_ID, else 0)",
    )


def ros_domain_id(a: argparse.Namespace) -> int:
    if a.ros_domain_id is not None:
        return int(a.ros_domain_id)
    env = os.environ.get("ROS_DOMAIN_ID", "").strip()
    return int(env) if env.isdigit() else 0


def ros2_error(a: argparse.Namespace) -> str:
    """What is wrong with the ROS 2 flags ("" when nothing)."""
    if not a.ros2:
        if a.operator == "ros2":
            return "--operator ros2 needs --ros2 (the ROS 2 bridge is the operator's input)"
        return "--ros-domain-id needs --ros2" if a.ros_domain_id is not None else ""
    env = os.environ.get("ROS_DOMAIN_ID", "").strip()
    if a.ros_domain_id is None and env and not env.isdigit():
        return f"ROS_DOMAIN_ID={env!r} is not a number: set it to 0-232 or pass --ros-domain-id N"
    if not 0 <= ros_domain_id(a) <= 232:
        return f"--ros-domain-id {ros_domain_id(a)}: a ROS domain id is 0-232 (ROS 2 recommends 0-101)"
    return ""


def ros2_options(a: argparse.Namespace) -> frozenset[str]:
    """The stack options (deploy.stack.OPTIONS) these flags turn on."""
    out = set()
    if a.ros2:
        out.add("ros2")
        if a.operator == "ros2":
            out.add("ros2_operator")
    return frozenset(out)


def ros2_placeholders(a: argparse.Namespace) -> dict[str, str]:
    """The stack file's {ros_domain_id} and {ros2_operator}."""
    return {
        "ros_domain_id": str(ros_domain_id(a)),
        "ros2_operator": "true" if a.operator == "ros2" else "false",
    }
