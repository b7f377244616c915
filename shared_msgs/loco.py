"""Mid-level locomotion plan (SRB NMPC -> WBC)."""

from __future__ import annotations

from .codec import Header, array, f64, flag, i64, message, text

__all__ = ["LocoPlan"]


@message("LocoPlan")
class LocoPlan:
    """Time-stamped SRB trajectory over the horizon (srb_mpc -> wbc), 60 Hz.

    Knot k is at stack time ``t0_ns + k * dt``. Feet in FR FL RR RL order.
    """

    header: Header
    t0_ns: int = i64(0, "ns", "stack time of knot 0")
    dt: float = f64(0.02, "s", "knot spacing")
    base_pos: object = array("<f8", (-1, 3), "m", "base position in world")
    base_rpy: object = array("<f8", (-1, 3), "rad", "base roll pitch yaw")
    base_vel: object = array("<f8", (-1, 3), "m/s", "base linear velocity in world")
    base_omega: object = array("<f8", (-1, 3), "rad/s", "base angular velocity in world")
    grf: object = array("<f8", (-1, 12), "N", "ground reaction forces per foot in world")
    contact: object = array("|u1", (-1, 4), "", "1 = stance")
    footholds: object = array("<f8", (4, 3), "m", "next touchdown positions in world")
    gait_phase: float = f64(0.0, "", "gait phase in [0, 1) at t0")
    gait_period: float = f64(0.4, "s")
    cmd_v: float = f64(0.0, "m/s", "velocity command being tracked")
    cmd_omega: float = f64(0.0, "rad/s")
    # gait state at t0 (set by srb_mpc): the WBC evaluates the same schedule from it
    gait_mode: str = text("stand", "walk | stopping | stand")
    gait_duty: float = f64(0.5, "", "stance fraction of the cycle")
    gait_offsets: object = array("<f8", (4,), "", "per-leg phase offsets FR FL RR RL")
    gait_locked: object = array("|u1", (4,), "", "1 = leg held in stance while coming to a stand")
    swing_height: float = f64(0.08, "m", "swing apex clearance")
    height_ref: float = f64(0.28, "m", "base height reference")
    solve_ms: float = f64(0.0, "ms", "SRB NMPC compute time of this plan")
    found: bool = flag(True, "False: the solve failed and this plan is the fallback stand")
    failures: int = i64(0, "", "failed SRB solves so far")
