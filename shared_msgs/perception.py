"""Perception outputs: LiDAR odometry and the obstacle list."""

from __future__ import annotations

from .codec import Header, array, f64, flag, message, text

__all__ = ["Odometry", "Obstacles"]


@message("Odometry")
class Odometry:
    """Planar pose in the odometry frame (aligned at start with the scenario start), 10 Hz."""

    header: Header
    x: float = f64(0.0, "m")
    y: float = f64(0.0, "m")
    yaw: float = f64(0.0, "rad")
    covariance: object = array("<f8", (3, 3), "m^2, rad^2", "covariance of (x, y, yaw)")
    degraded: bool = flag(False, "True: LiDAR registration failed; pose predicted from base_state")
    frame: str = text("odom")


@message("Obstacles")
class Obstacles:
    """Cylindrical obstacles in the odometry frame, 10 Hz."""

    header: Header
    centres: object = array("<f8", (-1, 2), "m", "obstacle centres o_l (x, y)")
    radii: object = array("<f8", (-1,), "m")
    ids: object = array("<i8", (-1,), "", "persistent track ids")
    confidence: object = array("<f8", (-1,), "", "in [0, 1]")
    walls: object = array("<f8", (-1, 4), "m", "large planar structures as segments x0 y0 x1 y1 (not cylinders)")
    frame: str = text("odom")
