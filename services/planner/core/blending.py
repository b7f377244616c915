"""Blending (20) with saturation, and the command guard of the inner barrier."""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from .models import FloatArray, Vector

__all__ = ["blend", "saturate", "guard_command"]


def saturate(u: Vector, v_max: float, omega_max: float) -> FloatArray:
    """Clip (v, omega) to [-v_max, v_max] x [-omega_max, omega_max] (Sec. V-A)."""
    return np.array([min(max(u[0], -v_max), v_max), min(max(u[1], -omega_max), omega_max)])


def blend(u_r: ArrayLike, u_h: ArrayLike, lam: float, v_max: float, omega_max: float) -> FloatArray:
    """u(t) = lambda pi^R(x, theta-hat) + (1 - lambda) u^H(t), eq. (20), saturated."""
    u = lam * np.asarray(u_r, float) + (1.0 - lam) * np.asarray(u_h, float)
    return saturate(u, v_max, omega_max)


def guard_command(
    x: Vector,
    u: Vector,
    obstacles: ArrayLike,
    ts: float,
    inner_radius: ArrayLike,
    gamma: float,
    v_max: float,
    inside: Literal["hold", "recover"] = "recover",
) -> tuple[FloatArray, bool]:
    """Smallest change of v keeping h_in(f(x, u)) >= (1 - gamma) h_in(x) for every obstacle.

    h_in(x) = ||p - o_l|| - inner_radius_l. Only v moves the next position of the unicycle
    (3), so the admissible v form a union of intervals; the closest admissible v to the
    blended one is returned. Inside a barrier (h_in(x) < 0) ``inside = "hold"`` asks for never
    nearer, h_in(f) >= h_in(x), so v = 0 is always admissible; ``"recover"`` keeps (1 - gamma) h_in
    (gamma |h_in| back per step, or the largest reverse speed when no v gives it). Returns (u, changed).
    """
    o = np.asarray(obstacles, float).reshape(-1, 3) if np.size(obstacles) else np.zeros((0, 3))
    if len(o) == 0:
        return np.asarray(u, float), False
    rin = np.broadcast_to(np.asarray(inner_radius, float), (len(o),))
    c, s = math.cos(x[2]), math.sin(x[2])

    def ok(v: float) -> bool:
        px, py = x[0] + ts * v * c, x[1] + ts * v * s
        dn = np.hypot(px - o[:, 0], py - o[:, 1]) - rin
        d0 = np.hypot(x[0] - o[:, 0], x[1] - o[:, 1]) - rin
        floor = d0 - gamma * np.maximum(d0, 0.0) if inside == "hold" else (1.0 - gamma) * d0
        return bool(np.all(dn >= floor - 1e-12))

    v = float(u[0])
    if ok(v):
        return np.asarray(u, float), False
    cand = np.linspace(-v_max, v_max, 801)
    good = [cv for cv in cand if ok(cv)]
    if not good:
        return np.array([0.0 if ok(0.0) else -math.copysign(v_max, v), u[1]]), True
    best = min(good, key=lambda cv: abs(cv - v))
    return np.array([best, u[1]]), True
