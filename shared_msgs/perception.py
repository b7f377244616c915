"""Perception outputs: LiDAR odometry and the obstacle list."""

from __future__ import annotations

from .codec import Header, array, f64, flag, i64, message, text

__all__ = ["Odometry", "Obstacles"]


@message("Odometry")
class Odometry:
    """Planar pose in the odometry frame (aligned at start with the scenario start), 10 Hz."""

    header: Header
    x: float = f64(0.0, "m")
    y: float = f64(0.0, "m")
    yaw: float = f64(0.0, "rad")
    covariance: object = array("<f8", (3, 3), "m^2, rad^2", "covariance of (x, y, yaw)")
    degraded: bool = flag(
        False, "True: not trustworthy (registration failed or poor, or drifting from the map's walls); see quality"
    )
    frame: str = text("odom")
    # odometry quality (the consumers slow and stop on degraded frames)
    valid_ns: int = i64(0, "ns", "stack time the pose refers to (the LiDAR frame end); 0: the header stamp", lo=0)
    fitness: float = f64(
        -1.0,
        "",
        "share of the registered points with a map point within the ICP threshold; -1: no ICP",
        lo=-1.0,
        hi=1.0,
    )
    correspondences: int = i64(0, "", "registered points with a map point within the ICP threshold", lo=0)
    wall_drift: float = f64(
        -1.0, "m", "RMS distance of the detected walls from the map's walls; -1: not measured", lo=-1.0
    )
    quality: str = text(
        "", "why the frame is degraded: '' | a registration reason | low_fitness | few_correspondences | wall_drift"
    )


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
