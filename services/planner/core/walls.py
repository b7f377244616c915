"""Walls as barrier obstacles: one large circle tangent to each nearby wall.

The paper's NLP (13) knows circular obstacles only. A wall segment is brought into the same
barriers (the inner DT-CBF of the NLP and the command guard) as a circle of radius ``R``
tangent to the wall at its point nearest the robot, lying behind the wall. Within the
robot's reach the circle and the wall differ by y^2 / (2 R) at a lateral offset y (1 cm at
1 m for R = 50 m), on the safe side near the tangent point. The circle's centre is ``R``
away, so its terms in the human model (6) (centre distance) are negligible, and the paper's
d_th barrier (10) (centre distance minus d_th) is never active for it: only the radius-aware
inner barrier and the guard see the wall. Recomputed at every release from the current pose.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from .config import PlannerConfig
from .errors import PlannerInputError
from .models import FloatArray

__all__ = ["room_walls", "wall_circles", "with_walls"]


def room_walls(size_x: float, size_y: float) -> FloatArray:
    """(4, 4) segments (x1, y1, x2, y2) of the rectangular room [0, size_x] x [0, size_y]."""
    sx, sy = float(size_x), float(size_y)
    return np.array([[0, 0, sx, 0], [sx, 0, sx, sy], [sx, sy, 0, sy], [0, sy, 0, 0]], float)


def wall_circles(
    p: ArrayLike, segments: ArrayLike, radius: float = 50.0, max_range: float = 2.5, max_n: int = 2
) -> FloatArray:
    """(k, 3) circles (x, y, R) tangent to the ``max_n`` nearest segments within ``max_range`` of p.

    ``segments``: (m, 4) wall segments (x1, y1, x2, y2) [m]. The circle lies on the far side of
    the wall from p; for p exactly on a segment, on the side of its normal (y2 - y1, x1 - x2).
    """
    seg = np.asarray(segments, float).reshape(-1, 4) if np.size(segments) else np.zeros((0, 4))
    if len(seg) == 0 or max_n <= 0:
        return np.zeros((0, 3))
    bad = np.flatnonzero(~np.all(np.isfinite(seg), axis=1))
    if len(bad):
        raise PlannerInputError(f"walls[{bad[0]}]: {seg[bad[0]].tolist()!r} needs finite ends (x1, y1, x2, y2) [m]")
    p = np.asarray(p, float)[:2]
    a, b = seg[:, :2], seg[:, 2:4]
    ab = b - a
    L2 = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-18)
    t = np.clip(np.einsum("ij,ij->i", p - a, ab) / L2, 0.0, 1.0)
    q = a + t[:, None] * ab  # nearest point of each segment
    dq = q - p
    dist = np.hypot(dq[:, 0], dq[:, 1])
    n = np.where(
        dist[:, None] > 1e-9,
        dq / np.maximum(dist, 1e-9)[:, None],
        np.column_stack([ab[:, 1], -ab[:, 0]]) / np.sqrt(L2)[:, None],
    )
    order = [i for i in np.argsort(dist) if dist[i] <= max_range][:max_n]
    return np.array([[*(q[i] + radius * n[i]), radius] for i in order]).reshape(-1, 3)


def with_walls(obstacles: ArrayLike, p: ArrayLike, segments: ArrayLike | None, cfg: PlannerConfig) -> FloatArray:
    """``obstacles`` (n, 3) plus the wall circles of ``cfg`` (a PlannerConfig) at pose p."""
    obs = np.asarray(obstacles, float).reshape(-1, 3) if np.size(obstacles) else np.zeros((0, 3))
    if segments is None or not np.size(segments) or cfg.wall_slots <= 0:
        return obs
    wc = wall_circles(p, segments, cfg.wall_radius, cfg.wall_range, cfg.wall_slots)
    return np.vstack([obs, wc]) if len(wc) else obs
