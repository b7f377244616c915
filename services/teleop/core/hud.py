"""The operator's one-line HUD (pure): what the operator commands, what the planner does, and why.

``hud_line(HudState) -> str`` is rendered at 10 Hz on the terminal the keyboard is read from:

    t 12.3 s | you v +0.20 w -0.40 DEADMAN | shared lam 0.35 | robot v +0.18 w -0.30 | clear 0.42 m | ...

followed by the planner's intervention in words, most important first (e-stop, the planner
stopped or silent, guard takeover, guard fired, the operator not heard, autonomy, idle,
barrier active, plain shared control).
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["HudState", "hud_line", "intervention", "STOP_REASONS"]

# the planner supervisor's stop / fallback reasons (services/planner/core/supervisor.py) in words
STOP_REASONS = {
    "stale_odometry": "no fresh odometry",
    "no_goal": "no goal",
    "degraded_odometry": "odometry degraded for too long",
    "odometry_jump": "odometry jumped",
    "no_obstacles": "no obstacle list yet",
    "estop": "e-stop",
    "failed_solves": "the solver failed repeatedly",
    "teleop_fallback": "your commands are not arriving",
}

BARRIER_NEAR_M = 0.15  # the CBF (13c) bends the plan when h = distance - d_th is this small [m]


@dataclass(frozen=True)
class HudState:
    """What the teleop node knows at one refresh. Ages are [s]; None: never received."""

    stick_v: float = 0.0  # the operator's command [m/s]
    stick_omega: float = 0.0  # [rad/s]
    deadman: bool = False
    estop: bool = False
    device: str = "keyboard"
    stack_time_s: float | None = None
    time_limit_s: float = 0.0  # 0: none
    # planner/status (10 Hz)
    status_age_s: float | None = None
    mode: str = ""  # shared | baseline | autonomy | fallback
    lam: float = float("nan")
    u: tuple[float, float] | None = None  # blended, saturated command [m/s, rad/s]
    min_barrier_m: float | None = None  # min_l h_l = centre distance - d_th [m]
    idle: bool = False
    guarded: bool = False
    takeover: bool = False
    reason: str = ""  # the supervisor's reason ("" = none)
    max_slack: float = 0.0
    # planner/cmd_vel (what is sent on, also when the planner stops without a plan)
    cmd_age_s: float | None = None
    cmd_stop: bool = False
    cmd_mode: str = ""
    cmd_reason: str = ""  # planner/cmd_vel's reason for a stop or fallback
    clearance_m: float | None = None  # footprint clearance to the nearest obstacle (sim truth) [m]
    stale_after_s: float = 0.5
    device_lost: bool = False  # the joystick disconnected (the node latched an e-stop)


def _fresh(age: float | None, limit: float) -> bool:
    return age is not None and 0.0 <= age <= limit


def intervention(s: HudState) -> str:
    """Why the planner intervenes or took over, in words ("" never: plain shared control is said too)."""
    if s.device_lost:
        return f"{s.device.upper()} LOST: it disconnected; e-stop latched, the robot stands (restart teleop)"
    if s.estop:
        return "E-STOP latched: the robot stands; release it (r on the keyboard, Options on the DualShock)"
    status_ok = _fresh(s.status_age_s, s.stale_after_s)
    cmd_ok = _fresh(s.cmd_age_s, s.stale_after_s)
    if cmd_ok and s.cmd_stop:
        r = s.cmd_reason or (s.reason if status_ok else "")
        return f"PLANNER STOPPED the robot: {STOP_REASONS.get(r, r) if r else 'no usable plan'}"
    if not status_ok and not cmd_ok:
        if s.status_age_s is None and s.cmd_age_s is None:
            return "waiting for the planner (no planner/status yet)"
        age = min(a for a in (s.status_age_s, s.cmd_age_s) if a is not None)
        return f"PLANNER SILENT for {age:.1f} s: the robot's own staleness stop holds it"
    if not status_ok:
        return f"planner sends commands but no status ({s.cmd_mode or 'mode unknown'})"
    if s.reason == "teleop_fallback":
        return "STALE OPERATOR: the planner does not hear your commands, it drives alone (lambda = 1)"
    if s.takeover:
        return "TAKEOVER: you drove into an obstacle's inner barrier; the planner drives alone for a moment"
    if s.guarded:
        return "GUARD FIRED: forward speed cut at an obstacle's inner barrier"
    if s.mode == "autonomy":
        return "autonomy mode: the planner drives, your stick is ignored"
    if s.mode == "baseline":
        return "baseline mode: your command goes to the robot (no CBF blending)"
    if s.idle:
        why = "deadman released" if not s.deadman else "stick at rest"
        return f"idle ({why}): lambda = 1, the planner drives; adaptation paused"
    if s.min_barrier_m is not None and s.min_barrier_m < BARRIER_NEAR_M:
        return f"BARRIER ACTIVE: {s.min_barrier_m:+.2f} m to d_th, the CBF bends the command away from the obstacle"
    if s.max_slack > 1e-6:
        return "barrier softened: the plan uses CBF slack"
    return f"shared control: you steer, the planner weighs in with lambda = {s.lam:.2f}"


def _vw(v: float, w: float) -> str:
    return f"v {v:+.2f} w {w:+.2f}"


def hud_line(s: HudState, width: int = 0) -> str:
    """The one HUD line (no newline); cut to ``width`` characters when width > 0."""
    parts = []
    if s.stack_time_s is not None:
        parts.append(f"t {s.stack_time_s:5.1f}" + (f"/{s.time_limit_s:g}" if s.time_limit_s > 0 else "") + " s")
    parts.append(f"you {_vw(s.stick_v, s.stick_omega)} " + ("DEADMAN" if s.deadman else "deadman off"))
    status_ok = _fresh(s.status_age_s, s.stale_after_s)
    if _fresh(s.cmd_age_s, s.stale_after_s) and s.cmd_stop:
        parts.append("STOP robot v +0.00 w +0.00")  # the plan's numbers would be stale: the robot stands
    elif status_ok:
        parts.append(f"{s.mode or '?'} lam {s.lam:.2f}")
        if s.u is not None:
            parts.append(f"robot {_vw(*s.u)}")
    else:
        parts.append("planner --")
    if s.clearance_m is not None:
        parts.append(f"clear {s.clearance_m:.2f} m")
    elif status_ok and s.min_barrier_m is not None and s.min_barrier_m < 1e8:
        parts.append(f"to d_th {s.min_barrier_m:+.2f} m")
    parts.append(intervention(s))
    # the strings come from the bus: a forged mode or reason must not drive the operator's terminal
    line = "".join(c if c.isprintable() else "?" for c in " | ".join(parts))
    if width > 0 and len(line) > width:
        line = line[: max(0, width - 1)] + "~"
    return line
