"""Base reference over the MPC horizon from the tracked command (v, omega) (paper eq. (20) output)."""

from __future__ import annotations

import numpy as np

from .srb_model import NX

__all__ = ["base_reference"]


def base_reference(
    x0: np.ndarray, v: float, omega: float, n: int, dt: float, height: float, v_lat: float = 0.0
) -> np.ndarray:
    """Reference states (n, 12) at knots 1..n: the unicycle (v, omega) integrated from the measured pose.

    Position xy and yaw start at the measured state ``x0`` (so position error does not wind
    up), z at ``height`` [m], roll = pitch = 0, world velocity R(yaw_k) [v, v_lat, 0],
    angular velocity [0, 0, omega].
    """
    x0 = np.asarray(x0, dtype=float)
    ref = np.zeros((n, NX))
    px, py, yaw = x0[0], x0[1], x0[5]
    for k in range(n):
        # exact unicycle integration over one knot (midpoint heading)
        ym = yaw + 0.5 * omega * dt
        px += dt * (v * np.cos(ym) - v_lat * np.sin(ym))
        py += dt * (v * np.sin(ym) + v_lat * np.cos(ym))
        yaw += omega * dt
        ref[k, 0:3] = (px, py, height)
        ref[k, 3:6] = (0.0, 0.0, yaw)
        ref[k, 6:9] = (v * np.cos(yaw) - v_lat * np.sin(yaw), v * np.sin(yaw) + v_lat * np.cos(yaw), 0.0)
        ref[k, 9:12] = (0.0, 0.0, omega)
    return ref
