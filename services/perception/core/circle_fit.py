"""Circle fit of one cluster: centre and radius of a vertical cylinder from its planar points."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

__all__ = ["CircleFit", "fit_circle", "kasa_fit"]


class CircleFit(NamedTuple):
    centre: NDArray[np.float64]  # (2,) [m]
    radius: float  # [m]
    rms: float  # RMS of |p - c| - r [m]
    iterations: int
    ok: bool  # converged to a finite circle


def kasa_fit(p: NDArray[np.float64]) -> tuple[NDArray[np.float64], float] | None:
    """Algebraic (Kasa) fit: least squares of x^2 + y^2 + D x + E y + F = 0; None if degenerate."""
    A = np.column_stack([p[:, 0], p[:, 1], np.ones(len(p))])
    b = -(p[:, 0] ** 2 + p[:, 1] ** 2)
    sol, _, rank, _ = np.linalg.lstsq(A, b, rcond=None)
    if rank < 3:
        return None
    D, E, F = sol
    c = np.array([-D / 2, -E / 2])
    r2 = c @ c - F
    if not np.isfinite(r2) or r2 <= 0:
        return None
    return c, float(np.sqrt(r2))


def fit_circle(
    points: NDArray[np.float64],
    viewpoint: NDArray[np.float64] | None = None,
    radius_prior: float = 0.15,
    prior_weight: float = 1.0,
    iterations: int = 20,
    init: tuple[NDArray[np.float64], float] | None = None,
) -> CircleFit:
    """Geometric circle fit with a weak radius prior (Gauss-Newton on (cx, cy, r)).

    Minimises sum_i (|p_i - c| - r)^2 + w (r - r0)^2. The prior (w in units of "points")
    only matters when the points cover a short arc, where centre and radius trade off; with
    many points from several viewpoints the data decide. The start is the algebraic fit if it
    is plausible, else the mean pushed away from ``viewpoint`` by r0 (a LiDAR sees the near
    side of a cylinder); ``init`` (centre, radius) warm-starts a refit.
    """
    p = np.asarray(points, dtype=float)[:, :2]
    m = p.mean(axis=0)
    c0 = None
    if init is not None:
        c0, r = np.asarray(init[0], dtype=float), float(init[1])
    k = kasa_fit(p) if c0 is None and len(p) >= 3 else None
    if k is not None and 0.3 * radius_prior < k[1] < 3.0 * radius_prior:
        c0, r = k
    if c0 is None:
        if viewpoint is not None and np.linalg.norm(m - viewpoint[:2]) > 1e-6:
            u = (m - viewpoint[:2]) / np.linalg.norm(m - viewpoint[:2])
        else:
            u = np.array([1.0, 0.0])
        c0, r = m + 0.8 * radius_prior * u, radius_prior
    cx, cy, r = float(c0[0]), float(c0[1]), float(r)
    px, py = p[:, 0], p[:, 1]
    n = float(len(p))
    w = float(prior_weight)
    it = 0
    while it < iterations:
        it += 1
        dx, dy = px - cx, py - cy
        rho = np.sqrt(np.maximum(dx * dx + dy * dy, 1e-18))
        a, b = -dx / rho, -dy / rho  # d rho / d (cx, cy)
        e = rho - r
        saa, sab, sbb = a @ a, a @ b, b @ b
        sa, sb = a.sum(), b.sum()
        H = np.array([[saa + 1e-9, sab, -sa], [sab, sbb + 1e-9, -sb], [-sa, -sb, n + w]])
        g = np.array([a @ e, b @ e, -e.sum() + w * (r - radius_prior)])
        step = -np.linalg.solve(H, g)
        cx, cy, r = cx + step[0], cy + step[1], r + step[2]
        if step @ step < 1e-10:  # 1e-5 m
            break
    x = np.array([cx, cy, r])
    d = p - x[:2]
    rho = np.sqrt(d[:, 0] ** 2 + d[:, 1] ** 2)
    rms = float(np.sqrt(np.mean((rho - x[2]) ** 2)))
    ok = bool(np.isfinite(x).all() and x[2] > 0)
    return CircleFit(x[:2].copy(), float(x[2]), rms, it, ok)
