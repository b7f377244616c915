"""High-level planner outputs (the paper's CBF-based ANMPC)."""

from __future__ import annotations

from .codec import Header, array, f64, flag, i64, message, text

__all__ = ["CmdVel", "PlannerStatus"]


@message("CmdVel")
class CmdVel:
    """Blended velocity command u of eq. (20), saturated (planner -> srb_mpc), 10 Hz."""

    header: Header
    v: float = f64(0.0, "m/s")
    omega: float = f64(0.0, "rad/s")
    stop: bool = flag(False, "True: come to a stand (e-stop, stale inputs, failed solves)")
    mode: str = text("shared", "shared | baseline | autonomy | fallback")
    reason: str = text("", "why it stops or falls back: '' or stale_odometry, no_goal, failed_solves, ...")


@message("PlannerStatus")
class PlannerStatus:
    """What the planner did this release (planner -> recorder), 10 Hz."""

    header: Header
    theta_hat: object = array("<f8", (4,), "", "estimate (theta1_xy, theta1_yaw, theta2, theta3)")
    u_h_pred: object = array("<f8", (2,), "m/s, rad/s", "predicted human action u^H_{t|t}")
    u_h_meas: object = array("<f8", (2,), "m/s, rad/s", "measured human action u^H(t)")
    u_r: object = array("<f8", (2,), "m/s, rad/s", "robot action pi^R")
    u: object = array("<f8", (2,), "m/s, rad/s", "blended, saturated command")
    solve_ms: float = f64(0.0, "ms")
    iterations: int = i64(0)
    solver_status: str = text("", "solver's status word")
    max_slack: float = f64(0.0, "", "max CBF slack delta over the horizon")
    min_barrier: float = f64(0.0, "m", "min h_l over obstacles at the current state")
    predicted_path: object = array("<f8", (-1, 3), "m, m, rad", "predicted x over the horizon")
    failed_solves: int = i64(0)
    adapting: bool = flag(False, "PGD update applied this step")
    mode: str = text("shared")
    lam: float = f64(0.35, "", "blend weight lambda of (20) applied this release")
    idle: bool = flag(False, "the operator issued no command (lambda = 1, adaptation paused: Sec. V-B)")
    guarded: bool = flag(False, "the command guard cut v at an obstacle's inner barrier this release")
    takeover: bool = flag(False, "guard takeover: shared mode driven as autonomy (lambda = 1) for takeover_s")
    reason: str = text("", "the supervisor's reason: '' or teleop_fallback, failed_solves, ...")
