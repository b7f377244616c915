"""Kinematic base: the unicycle of the paper's Example 1, eq. (3), integrated per tick."""

from __future__ import annotations

import math

__all__ = ["Unicycle"]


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
