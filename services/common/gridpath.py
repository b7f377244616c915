"""A grid path planner for the lab's floor: cylinders and the room's walls, inflated by a clearance.

Pure (numpy and heapq). Two users: the human-like simulated operator picks its route (the gaps
it drives through) with it, and ``tandem experiment planner`` calls a random lab feasible when it
finds a path whose centre line keeps ``clearance`` [m] from every cylinder's surface and wall.

The floor is rasterised at ``resolution`` [m]; a cell is free when its centre keeps the
clearance; an 8-connected A* (Euclidean steps and heuristic) searches from the start's cell
to the goal's. ``extra_cost`` adds, per cell, a cost proportional to ``proximity_weight /
distance to the nearest obstacle surface`` so routes prefer wide gaps (0: the shortest path).
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["clearance_map", "grid_path", "path_length"]


def clearance_map(
    obstacles: ArrayLike, room: tuple[float, float], resolution: float, walls: bool = True
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """(xs, ys, d): cell centres along x and y, and each cell's distance to the nearest surface [m]."""
    sx, sy = room
    xs = np.arange(resolution / 2, sx, resolution)
    ys = np.arange(resolution / 2, sy, resolution)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    d = np.full(gx.shape, np.inf)
    if walls:
        d = np.minimum.reduce([gx, gy, sx - gx, sy - gy])
    for ox, oy, r in np.asarray(obstacles, float).reshape(-1, 3):
        d = np.minimum(d, np.hypot(gx - ox, gy - oy) - r)
    return xs, ys, d


def grid_path(
    start: Sequence[float] | NDArray[np.float64],
    goal: Sequence[float] | NDArray[np.float64],
    obstacles: ArrayLike,
    room: tuple[float, float],
    clearance: float,
    resolution: float = 0.05,
    walls: bool = True,
    proximity_weight: float = 0.0,
    escape: bool = False,
) -> NDArray[np.float64] | None:
    """A collision-free polyline (k, 2) from start to goal keeping ``clearance`` [m], or None.

    Start and goal cells are allowed even when inside the inflated obstacles (the robot may
    start close to one); every other cell of the path keeps the clearance.

    ``escape``: a start deep inside the inflated obstacles (its neighbours blocked too) may leave
    them: a step between two cells inside is allowed when it does not get closer to the nearest
    surface, so the path first climbs out (never nearer than the start) and then keeps the
    clearance. Without it such a start has no path.
    """
    xs, ys, d = clearance_map(obstacles, room, resolution, walls)
    nx, ny = d.shape

    def cell(p: Sequence[float] | NDArray[np.float64]) -> tuple[int, int]:
        return (
            int(min(max(round((p[0] - xs[0]) / resolution), 0), nx - 1)),
            int(min(max(round((p[1] - ys[0]) / resolution), 0), ny - 1)),
        )

    s, g = cell(start), cell(goal)
    free = d >= clearance
    free_inside = free.copy()  # the cells outside the inflated obstacles (escape: where climbing out ends)
    free_inside[s] = free[s] or not escape
    free[s] = free[g] = True
    penalty = proximity_weight / np.maximum(d, 1e-3) if proximity_weight > 0 else np.zeros_like(d)
    steps = [(1, 0, 1.0), (-1, 0, 1.0), (0, 1, 1.0), (0, -1, 1.0)]
    steps += [(1, 1, math.sqrt(2)), (1, -1, math.sqrt(2)), (-1, 1, math.sqrt(2)), (-1, -1, math.sqrt(2))]
    cost = np.full(d.shape, np.inf)
    parent = np.full(d.shape + (2,), -1, dtype=np.int64)
    cost[s] = 0.0
    heap: list[tuple[float, float, int, int]] = [(0.0, 0.0, *s)]
    while heap:
        _, c, i, j = heapq.heappop(heap)
        if (i, j) == g:
            break
        if c > cost[i, j]:
            continue
        for di, dj, step in steps:
            a, b = i + di, j + dj
            if not (0 <= a < nx and 0 <= b < ny):
                continue
            if not free[a, b]:
                if not (escape and not free_inside[i, j] and d[a, b] >= d[i, j]):
                    continue
            elif di and dj and not (free[i + di, j] and free[i, j + dj]) and free_inside[i, j]:
                continue  # no corner cutting between two blocked cells
            nc = c + step * resolution * (1.0 + penalty[a, b])
            if nc < cost[a, b]:
                cost[a, b] = nc
                parent[a, b] = (i, j)
                h = math.hypot((a - g[0]) * resolution, (b - g[1]) * resolution)
                heapq.heappush(heap, (nc + h, nc, a, b))
    if not np.isfinite(cost[g]):
        return None
    cells = [g]
    while cells[-1] != s:
        pi, pj = parent[cells[-1]]
        cells.append((int(pi), int(pj)))
    cells.reverse()
    pts = np.array([[xs[i], ys[j]] for i, j in cells])
    pts[0], pts[-1] = start[:2], goal[:2]
    return pts


def path_length(path: ArrayLike) -> float:
    """Length of a polyline (k, 2) [m]."""
    p = np.asarray(path, float).reshape(-1, 2)
    return float(np.sum(np.hypot(*np.diff(p, axis=0).T))) if len(p) > 1 else 0.0
