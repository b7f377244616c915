"""The zero-horizon discrete-time CBF filter on the unicycle (pure: no clocks, no I/O).

The paper's barrier (10) for obstacle l is h_l(x) = ||p - o_l||^2 - d_th^2 with the DT-CBF
condition h(x_{k+1}) >= (1 - gamma) h(x_k). Here it is applied to each circle of a cover of
the robot's footprint (circles of radius r_c centred on the body axis at offsets a_i ahead of
the base origin, so the turn rate moves them), for every cylinder l (d_th = r_l + r_c +
margin) and every wall segment s (h = dist(c_i, s)^2 - (r_c + margin)^2), over one period T
of the stage, with the command held constant (v, omega) over T (an arc, as the kinematic
base integrates it).

Guarantee. Both barriers are convex in the circle centre c (squared distance to a convex
set), so h(c + dc) >= h(c) + g . dc with g = 2 (c - q), q the nearest point of the obstacle.
Over the arc, dc = T R(theta) (v, a omega) + e with |e| <= |omega| s T^2 / 2, s the speed of
the circle (<= s_max in the action box). So every (v, omega) with

    T g . (v e_theta + a omega e_theta_perp) - |g| s_max T^2 / 2 |omega| >= -gamma max(h, 0)

keeps h(x_{k+1}) >= (1 - gamma) h(x_k): the safe set {h >= 0} is never left, and inside a
barrier (h < 0, an obstacle reported too late) the circle never gets closer. The |omega| term
is two linear constraints (one per sign), so the feasible set is a convex polygon that
always holds (0, 0). The command closest to the request in the metric
(dv)^2 + w_omega (domega)^2 over that polygon (and the action box) is found exactly by
enumerating the request, its projections on each active line and the pairwise vertices
(a 2-D QP; a few dozen candidate points).

That polygon is a sufficient condition, and a conservative one: its |omega| term charges every
circle the box's largest speed, so a circle already inside a barrier forbids every turn, even a
turn in place that does not move it. Beside a cylinder the base then cannot turn away, and a
planner that asks it to stands still (a stalemate seen on the legged base, which drifts nearer
than the kinematic one). ``refine`` adds the exact test: the arc's end pose is
computed (:func:`arc_step`) and every barrier checked there, h(x_{k+1}) - h(x_k) >=
-gamma max(h(x_k), 0), the DT-CBF condition itself. The request passes if it meets that
test; if not, the command is the last point that meets it on the segment from the polygon's
answer toward the request (bisection, ``refine_steps``). Every command the stage puts out
still meets the DT-CBF condition at the end of its period, exactly, not by linearisation.
``refine = False`` (the default) gives the polygon alone. The refinement was off because the
planner upstream leaned on the polygon's caution: on lab gA (kinematic, lockstep) the freer
stage let the base reach the planner's inner barrier, where no detour could start, and the run
stalled 2 m short of the goal. The planner now starts detours there and the same run reaches
the goal with it; it stays off until the studies have been run with it (docs/design.md,
"Safety stage").
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import SafetyInputError

__all__ = ["Circles", "FilterParams", "FilterResult", "cover_circles", "filter_command", "barriers", "arc_step"]

FloatArray = NDArray[np.float64]

_TOL = 1e-10  # feasibility tolerance of the enumeration (constraint units: m^2)


@dataclass(frozen=True)
class Circles:
    """Footprint cover: circles of radius ``radius`` at x = ``offsets`` on the body axis [m]."""

    offsets: tuple[float, ...]
    radius: float


def cover_circles(rear: float, front: float, half_width: float, n: int) -> Circles:
    """``n`` equal circles on the axis covering the rectangle x in [rear, front], |y| <= half_width."""
    if n < 1:
        raise SafetyInputError(f"footprint circles: need n >= 1, got {n!r}")
    half = (front - rear) / (2.0 * n)
    offsets = tuple(rear + (2 * i + 1) * half for i in range(n))
    return Circles(offsets, math.hypot(half, half_width))


@dataclass(frozen=True)
class FilterParams:
    """One step of the filter: period, gain, margin, action box, metric."""

    period: float  # T: the command holds this long [s]
    gamma: float  # DT-CBF gain over T, (0, 1]
    margin: float  # clearance kept beyond the footprint circles [m]
    v_max: float  # |v| <= v_max [m/s]
    omega_max: float  # |omega| <= omega_max [rad/s]
    w_omega: float = 1.0  # weight of (domega)^2 against (dv)^2 in the distance to the request
    v_min: float | None = None  # lower bound on v (default -v_max) [m/s]
    refine: bool = False  # the exact end-of-period test beyond the polygon (module docstring)
    refine_steps: int = 12  # bisection steps toward the request


@dataclass
class FilterResult:
    v: float
    omega: float
    modified: bool  # differs from the request (beyond 1e-9)
    reason: str  # "" | "box" (only the action box) | "cbf" (a barrier) | "infeasible" (numerics: stop)
    active: int  # barrier constraints within reach of the action box this step
    min_h: float  # smallest barrier value at the current pose [m^2] (inf: none)
    inside: bool  # some barrier already < 0 (entered before this step)
    nearest: str = ""  # which obstacle gives min_h: "obstacle <i>" | "wall <i>"
    extra: dict[str, float] = field(default_factory=dict)


def _validate(name: str, a: ArrayLike, cols: int) -> FloatArray:
    arr = np.asarray(a, float)
    if arr.size == 0:
        return np.zeros((0, cols))
    if arr.ndim != 2 or arr.shape[1] != cols:
        raise SafetyInputError(f"{name}: expected shape (n, {cols}), got {arr.shape}")
    bad = np.flatnonzero(~np.all(np.isfinite(arr), axis=1))
    if len(bad):
        raise SafetyInputError(f"{name}[{bad[0]}]: {arr[bad[0]].tolist()!r} is not finite")
    return arr


def _nearest_on_segments(c: FloatArray, seg: FloatArray) -> FloatArray:
    """(n, m, 2) nearest point of each of m segments to each of n points."""
    a, b = seg[:, :2], seg[:, 2:4]
    ab = b - a
    L2 = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-18)
    t = np.clip(np.einsum("nmk,mk->nm", c[:, None, :] - a[None], ab) / L2, 0.0, 1.0)
    q: FloatArray = a[None] + t[..., None] * ab[None]
    return q


def barriers(
    pose: ArrayLike, obstacles: ArrayLike, walls: ArrayLike, circles: Circles, margin: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Barrier values at ``pose`` for every (circle, obstacle or wall).

    Returns (h, g, off): h (k,) [m^2], g (k, 2) the gradient 2 (c - q) in the world frame, off
    (k,) the circle's offset a on the body axis; k = n_circles * (n_obstacles + n_walls).
    """
    x, y, th = (float(v) for v in np.asarray(pose, float)[:3])
    obs = _validate("obstacles", obstacles, 3)
    seg = _validate("walls", walls, 4)
    if len(obs) and np.any(obs[:, 2] < 0):
        i = int(np.flatnonzero(obs[:, 2] < 0)[0])
        raise SafetyInputError(f"obstacles[{i}]: radius {obs[i, 2]!r} < 0")
    e = np.array([math.cos(th), math.sin(th)])
    off = np.asarray(circles.offsets, float)
    c = np.array([x, y])[None] + off[:, None] * e[None]  # (n, 2) circle centres
    hs, gs, offs = [], [], []
    if len(obs):
        d = c[:, None, :] - obs[None, :, :2]  # (n, m, 2)
        dth = obs[None, :, 2] + circles.radius + margin
        hs.append((np.einsum("nmk,nmk->nm", d, d) - dth**2).ravel())
        gs.append((2.0 * d).reshape(-1, 2))
        offs.append(np.repeat(off, len(obs)))
    if len(seg):
        d = c[:, None, :] - _nearest_on_segments(c, seg)
        hs.append((np.einsum("nmk,nmk->nm", d, d) - (circles.radius + margin) ** 2).ravel())
        gs.append((2.0 * d).reshape(-1, 2))
        offs.append(np.repeat(off, len(seg)))
    if not hs:
        return np.zeros(0), np.zeros((0, 2)), np.zeros(0)
    return np.concatenate(hs), np.vstack(gs), np.concatenate(offs)


def _nearest_label(k: int, n_circles: int, n_obs: int, n_walls: int) -> str:
    if k < n_circles * n_obs:
        return f"obstacle {k % n_obs}"
    return f"wall {(k - n_circles * n_obs) % max(n_walls, 1)}"


def _solve_2d(G: FloatArray, b: FloatArray, z0: FloatArray) -> FloatArray | None:
    """argmin ||z - z0|| subject to G z >= b (a nonempty polygon), by enumeration; None if none found."""
    cands = [z0[None]]
    nrm2 = np.einsum("ij,ij->i", G, G)
    ok = nrm2 > 1e-24
    Gk, bk, nk = G[ok], b[ok], nrm2[ok]
    viol = bk - Gk @ z0
    cands.append(z0[None] + (viol / nk)[:, None] * Gk)  # projections on each line
    m = len(Gk)
    if m >= 2:
        i, j = np.triu_indices(m, 1)
        det = Gk[i, 0] * Gk[j, 1] - Gk[i, 1] * Gk[j, 0]
        good = np.abs(det) > 1e-14 * np.sqrt(nk[i] * nk[j])
        i, j, det = i[good], j[good], det[good]
        zx = (bk[i] * Gk[j, 1] - bk[j] * Gk[i, 1]) / det
        zy = (Gk[i, 0] * bk[j] - Gk[j, 0] * bk[i]) / det
        cands.append(np.column_stack([zx, zy]))
    Z = np.vstack(cands)
    feas = np.all(Z @ G.T >= b[None] - _TOL, axis=1)
    if not feas.any():
        return None
    Zf = Z[feas]
    k = int(np.argmin(np.einsum("ij,ij->i", Zf - z0, Zf - z0)))
    return np.asarray(Zf[k], float)


def filter_command(
    pose: ArrayLike,
    command: tuple[float, float],
    obstacles: ArrayLike,
    walls: ArrayLike,
    circles: Circles,
    p: FilterParams,
) -> FilterResult:
    """The (v, omega) closest to ``command`` that keeps every barrier's DT-CBF condition over
    one period (module docstring). ``obstacles`` (n, 3) x, y, r; ``walls`` (m, 4) x1 y1 x2 y2;
    both in the frame of ``pose`` (x, y, yaw) [m, rad]. Raises SafetyInputError for a bad input."""
    pz = np.asarray(pose, float)
    if pz.shape[0] < 3 or not np.all(np.isfinite(pz[:3])):
        raise SafetyInputError(f"pose: expected finite (x, y, yaw), got {pz.tolist()!r}")
    v_c, w_c = float(command[0]), float(command[1])
    if not (math.isfinite(v_c) and math.isfinite(w_c)):
        raise SafetyInputError(f"command: (v, omega) = ({v_c!r}, {w_c!r}) is not finite")
    obs = _validate("obstacles", obstacles, 3)
    seg = _validate("walls", walls, 4)
    h, g, off = barriers(pz, obs, seg, circles, p.margin)
    T, th = p.period, float(pz[2])
    e = np.array([math.cos(th), math.sin(th)])
    en = np.array([-math.sin(th), math.cos(th)])
    v_lo = -p.v_max if p.v_min is None else p.v_min
    # linear part: T g.e v + T a g.en omega; robust part: |g| s_max T^2 / 2 |omega|
    av = T * (g @ e)
    aw = T * off * (g @ en)
    s_max = np.hypot(max(p.v_max, abs(v_lo)), np.abs(off) * p.omega_max)
    rob = np.linalg.norm(g, axis=1) * s_max * T * T / 2.0
    rhs = -p.gamma * np.maximum(h, 0.0)
    # drop constraints the action box cannot violate
    worst = -np.abs(av) * max(p.v_max, abs(v_lo)) - (np.abs(aw) + rob) * p.omega_max
    act = worst < rhs
    av, aw, rob, rhs = av[act], aw[act], rob[act], rhs[act]
    sw = math.sqrt(p.w_omega)  # z = (v, sw * omega): Euclidean metric
    G = np.vstack(
        [
            np.column_stack([av, (aw - rob) / sw]),
            np.column_stack([av, (aw + rob) / sw]),
            np.array([[-1.0, 0.0], [1.0, 0.0], [0.0, -1.0 / sw], [0.0, 1.0 / sw]]),
        ]
    )
    b = np.concatenate([rhs, rhs, [-p.v_max, v_lo, -p.omega_max, -p.omega_max]])
    z0 = np.array([v_c, sw * w_c])
    min_h = float(h.min()) if len(h) else math.inf
    nearest = _nearest_label(int(np.argmin(h)), len(circles.offsets), len(obs), len(seg)) if len(h) else ""
    inside = bool(len(h) and min_h < 0.0)
    if np.all(G @ z0 >= b):  # the request is admissible: pass it through bit for bit
        return FilterResult(v_c, w_c, False, "", int(act.sum()), min_h, inside, nearest)
    z = _solve_2d(G, b, z0)
    if z is None:
        return FilterResult(0.0, 0.0, True, "infeasible", int(act.sum()), min_h, inside, nearest)
    v, w = float(z[0]), float(z[1] / sw)
    v = min(p.v_max, max(v_lo, v))
    w = min(p.omega_max, max(-p.omega_max, w))
    boxed = (min(p.v_max, max(v_lo, v_c)), min(p.omega_max, max(-p.omega_max, w_c)))
    if p.refine and len(h):
        v, w = _refine(pz, (v, w), boxed, h, obs, seg, circles, p)
    modified = abs(v - v_c) > 1e-9 or abs(w - w_c) > 1e-9
    reason = ""
    if modified:
        reason = "box" if abs(v - boxed[0]) <= 1e-9 and abs(w - boxed[1]) <= 1e-9 else "cbf"
    return FilterResult(v, w, modified, reason, int(act.sum()), min_h, inside, nearest)


def _meets_dt_cbf(
    pose: FloatArray,
    cmd: tuple[float, float],
    h0: FloatArray,
    obs: FloatArray,
    seg: FloatArray,
    circles: Circles,
    p: FilterParams,
) -> bool:
    """The DT-CBF condition of every barrier at the end of the period under ``cmd`` (the arc), exactly."""
    h1, _, _ = barriers(arc_step(pose, cmd[0], cmd[1], p.period), obs, seg, circles, p.margin)
    return bool(np.all(h1 - h0 >= -p.gamma * np.maximum(h0, 0.0)))


def _refine(
    pose: FloatArray,
    safe: tuple[float, float],
    request: tuple[float, float],
    h0: FloatArray,
    obs: FloatArray,
    seg: FloatArray,
    circles: Circles,
    p: FilterParams,
) -> tuple[float, float]:
    """The request if it meets the exact test, else the last point meeting it on the segment from
    ``safe`` (the polygon's answer, which meets it by the linear bound) toward the request."""
    if _meets_dt_cbf(pose, request, h0, obs, seg, circles, p):
        return request
    lo, hi = 0.0, 1.0
    dv, dw = request[0] - safe[0], request[1] - safe[1]
    for _ in range(p.refine_steps):
        mid = 0.5 * (lo + hi)
        if _meets_dt_cbf(pose, (safe[0] + mid * dv, safe[1] + mid * dw), h0, obs, seg, circles, p):
            lo = mid
        else:
            hi = mid
    return (safe[0] + lo * dv, safe[1] + lo * dw) if lo > 0.0 else safe


def arc_step(pose: ArrayLike, v: float, omega: float, dt: float) -> FloatArray:
    """The unicycle's exact step over ``dt`` under constant (v, omega) (arcs)."""
    x, y, th = (float(s) for s in np.asarray(pose, float)[:3])
    if abs(omega) < 1e-9:
        return np.array([x + v * math.cos(th) * dt, y + v * math.sin(th) * dt, th])
    t1 = th + omega * dt
    return np.array(
        [
            x + v / omega * (math.sin(t1) - math.sin(th)),
            y - v / omega * (math.cos(t1) - math.cos(th)),
            math.atan2(math.sin(t1), math.cos(t1)),
        ]
    )
