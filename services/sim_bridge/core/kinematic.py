"""Kinematic base: the unicycle of the paper's Example 1, eq. (3), integrated per tick."""

from __future__ import annotations

import math

__all__ = ["Unicycle", "parse_cmd_schedule", "schedule_at"]


def parse_cmd_schedule(text: str) -> tuple[tuple[float, float, float], ...]:
    """``"t:v:w,t:v:w"`` -> ((t [s], v [m/s], omega [rad/s]), ...), times increasing.

    The same format as srb_mpc's ``--cmd-schedule``. Raises ValueError naming the entry.
    """
    out = []
    if not text.strip():
        return ()
    for i, item in enumerate(text.split(",")):
        parts = item.strip().split(":")
        if len(parts) != 3:
            raise ValueError(f"kinematic.cmd_schedule entry {i} {item!r}: expected t:v:w")
        try:
            t, v, w = (float(x) for x in parts)
        except ValueError:
            raise ValueError(f"kinematic.cmd_schedule entry {i} {item!r}: not numbers") from None
        if not all(math.isfinite(x) for x in (t, v, w)):
            raise ValueError(f"kinematic.cmd_schedule entry {i} {item!r}: not finite")
        if out and t <= out[-1][0]:
            raise ValueError(f"kinematic.cmd_schedule entry {i} {item!r}: times must increase")
        out.append((t, v, w))
    return tuple(out)


def schedule_at(schedule, t: float) -> tuple[float, float]:
    """(v, omega) of a parsed schedule at stack time ``t`` [s]: the last step at or before t, else 0."""
    v = w = 0.0
    for ti, vi, wi in schedule:
        if ti <= t + 1e-12:
            v, w = vi, wi
        else:
            break
    return v, w


class Unicycle:
    """State (p_x, p_y, alpha); input u = (v, omega), saturated to (v_max, omega_max).

    Exact integration over one tick of constant u (arcs), which equals the Euler form of
    eq. (3) to first order and keeps straight lines straight.
    """

    def __init__(self, x: float, y: float, yaw: float, v_max: float, omega_max: float):
        self.x, self.y, self.yaw = float(x), float(y), float(yaw)
        self.v_max = v_max
        self.omega_max = omega_max
        self.v = 0.0
        self.omega = 0.0

    def step(self, v: float, omega: float, dt: float) -> None:
        v = max(-self.v_max, min(self.v_max, float(v)))
        w = max(-self.omega_max, min(self.omega_max, float(omega)))
        if abs(w) < 1e-9:
            self.x += v * math.cos(self.yaw) * dt
            self.y += v * math.sin(self.yaw) * dt
        else:
            y1 = self.yaw + w * dt
            self.x += v / w * (math.sin(y1) - math.sin(self.yaw))
            self.y -= v / w * (math.cos(y1) - math.cos(self.yaw))
        self.yaw = math.atan2(math.sin(self.yaw + w * dt), math.cos(self.yaw + w * dt))
        self.v, self.omega = v, w


def parse_push_schedule(text: str) -> tuple[tuple[float, float, float, float], ...]:
    """``"t:fx:fy:duration,..."`` -> ((t [s], fx [N], fy [N], duration [s]), ...), for pushes on the base."""
    from .config import SimBridgeError

    out = []
    for i, item in enumerate(x for x in text.replace(" ", "").split(",") if x):
        parts = item.split(":")
        try:
            t, fx, fy, dur = (float(v) for v in parts)
        except ValueError:
            raise SimBridgeError(f"push[{i}]: {item!r} is not t:fx:fy:duration") from None
        if not all(math.isfinite(v) for v in (t, fx, fy, dur)) or t < 0 or dur <= 0:
            raise SimBridgeError(f"push[{i}]: {item!r} needs t >= 0, a positive duration and finite forces")
        out.append((t, fx, fy, dur))
    return tuple(out)
