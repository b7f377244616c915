"""The stalemate breaker's detour: a grid path to the goal that keeps the inner barrier's clearance.

A CBF-filtered blend can stall where the nominal pull (the operator and x_ref toward the goal)
points into a barrier: the goal behind a cylinder, the goal's yaw into a wall. Tuning gains does
not remove such an equilibrium; changing the problem does. When progress stalls the planner
takes over along :func:`detour_path` (a path around the obstacles that a straight-line x_ref
cannot express) with x_ref from :func:`path_reference`, and re-initialises the NLP on it.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from services.common.geometry import wrap_angle
from services.common.gridpath import grid_path

from .config import PlannerConfig
from .models import FloatArray
from .nmpc import approach_yaw

__all__ = ["detour_path", "path_reference"]


def detour_path(x: ArrayLike, goal: ArrayLike, obstacles: ArrayLike, cfg: PlannerConfig) -> FloatArray | None:
    """(k, 2) path from x to the goal keeping r + robot_radius + hard_margin + plan_margin from every
    obstacle (cylinders and wall circles), on the box around x, goal and the cylinders; None: none.

    From a pose inside that clearance but outside the inner barrier r + robot_radius + hard_margin
    (the command guard holds a robot there) the path first climbs out, never nearer to the surface
    than x (``grid_path``'s ``escape``). From deeper inside (a legged base that tracked its command
    loosely) there is no path, unless ``cfg.detour_escape``."""
    x, goal = np.asarray(x, float), np.asarray(goal, float)
    o = np.asarray(obstacles, float).reshape(-1, 3)
    # a start between the command guard's inner barrier and the clearance (where the guard holds a
    # robot that pushed into the barrier) climbs out, never nearer than it is: the path then never
    # enters the inner barrier. Deeper starts only with cfg.detour_escape.
    surface = float(np.min(np.hypot(o[:, 0] - x[0], o[:, 1] - x[1]) - o[:, 2])) if len(o) else np.inf
    escape = cfg.detour_escape or surface >= cfg.robot_radius + cfg.hard_margin
    cyl = o[o[:, 2] < 5.0] if len(o) else o  # the wall circles (radius 50 m) would stretch the box
    pts = np.vstack([cyl[:, :2], x[None, :2], goal[None, :2]])
    clearance = cfg.robot_radius + cfg.hard_margin + cfg.plan_margin
    margin = 2.0 * clearance + (float(cyl[:, 2].max()) if len(cyl) else 0.0) + 0.2  # room to pass an outer one
    lo = pts.min(axis=0) - margin
    hi = pts.max(axis=0) + margin
    shifted = o.copy()
    shifted[:, :2] -= lo
    room = (float(hi[0] - lo[0]), float(hi[1] - lo[1]))
    path = grid_path(
        x[:2] - lo,
        goal[:2] - lo,
        shifted,
        room,
        clearance,
        resolution=cfg.detour_resolution,
        walls=False,
        escape=escape,
    )
    return None if path is None else path + lo


def path_reference(x0: ArrayLike, path: ArrayLike, goal: ArrayLike, cfg: PlannerConfig) -> FloatArray:
    """x_ref (N+1, 3) walked along ``path`` at v_ref from x0's projection on it, heading along it
    (the goal's yaw near the goal, :func:`~.nmpc.approach_yaw`), yaws unwrapped next to x0's.

    Point 0 is x0 itself (the NLP's fixed initial state). The walk starts at the nearest point of
    the polyline, not at its nearest vertex: a vertex behind the robot (the path was planned from
    where the detour started) would make the first points of x_ref face backward, and the plan
    then dithers at u = 0 between turning back and following the path (random lab 81: 5 s at a
    standstill, every tick)."""
    x0 = np.asarray(x0, float)
    goal = np.asarray(goal, float)
    p = np.asarray(path, float).reshape(-1, 2)
    keep = np.r_[True, np.hypot(*np.diff(p, axis=0).T) > 1e-9]
    p = p[keep]
    N = cfg.horizon
    ref = np.empty((N + 1, 3))
    if len(p) < 2:  # a path of one point: the goal's cell
        ref[:, :2] = p[0] if len(p) else goal[:2]
        ref[:, 2] = goal[2]
    else:
        d = np.diff(p, axis=0)
        seg = np.hypot(d[:, 0], d[:, 1])
        cum = np.r_[0.0, np.cumsum(seg)]
        total = float(cum[-1])
        t = np.clip(np.einsum("ij,ij->i", x0[None, :2] - p[:-1], d) / seg**2, 0.0, 1.0)
        near = p[:-1] + t[:, None] * d
        m = int(np.argmin(np.hypot(near[:, 0] - x0[0], near[:, 1] - x0[1])))
        s = np.minimum(cum[m] + t[m] * seg[m] + np.arange(N + 1) * cfg.ts * cfg.v_ref, total)
        ref[:, 0] = np.interp(s, cum, p[:, 0])
        ref[:, 1] = np.interp(s, cum, p[:, 1])
        j = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(seg) - 1)
        heading = np.arctan2(d[j, 1], d[j, 0])
        remaining = np.where(s >= total - 1e-9, 0.0, total - s)  # the path ends at the goal's cell
        ref[:, 2] = approach_yaw(heading, remaining, float(goal[2]), cfg)
    ref[0, :2] = x0[:2]
    ref[:, 2] = x0[2] + np.array([wrap_angle(float(a - x0[2])) for a in ref[:, 2]])
    return ref
