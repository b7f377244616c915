"""Simulation ground truth (evaluation only)."""

from __future__ import annotations

from .codec import Header, array, f64, flag, i64, message

__all__ = ["SimTruth"]


@message("SimTruth")
class SimTruth:
    """Ground truth from MuJoCo (sim bridge -> recorder, tests), 500 Hz."""

    header: Header
    position: object = array("<f8", (3,), "m")
    quat: object = array("<f8", (4,), "", "(w, x, y, z)")
    lin_vel: object = array("<f8", (3,), "m/s", "world frame")
    ang_vel: object = array("<f8", (3,), "rad/s", "base frame")
    yaw: float = f64(0.0, "rad")
    min_obstacle_distance: float = f64(0.0, "m", "centre of base to nearest obstacle centre, planar")
    obstacle_contacts: int = i64(0, "", "MuJoCo contacts between robot and obstacles this tick")
    obstacle_contacts_total: int = i64(0, "", "cumulative ticks with an obstacle contact")
    fell: bool = flag(False, "base height < 0.15 m or |roll| or |pitch| > 1 rad")
    tick: int = i64(0)
    min_obstacle_clearance: float = f64(
        0.0, "m", "planar distance from the base centre to the nearest obstacle surface (1e6: no obstacles)"
    )
    wall_contacts: int = i64(0, "", "MuJoCo contacts between robot and the room's walls this tick")
    fell_latched: bool = flag(False, "the robot has fallen at some tick of this run")
    kinematic: bool = flag(False, "the base is the kinematic unicycle (--kinematic), not physics")
    footprint_clearance: float = f64(
        1e6, "m", "signed distance from the Go2's footprint (0.70 x 0.31 m) to the nearest obstacle, < 0: overlap"
    )
    footprint_wall_clearance: float = f64(
        1e6, "m", "signed distance from the footprint to the nearest wall, < 0: overlap (1e6: no walls)"
    )
