"""The human-aware CBF-based NMPC (13) as an inspectable NLP (build), plus its reference x_ref.

Decision variables, stage-wise ``w = [x_0, u_0, x_1, u_1, ..., x_N]`` with
``u_k = (u^R_k (2), u^H_k (2), delta_k (1))``: 3 (N+1) + 5 N = 803 for N = 100, the paper's
count; x_0 is a variable fixed to the measured state x(t) by its bounds.

Constraints, stage-wise ``[gap_0, lincon_0, gap_1, lincon_1, ...]`` (the order HPIPM wants):
  gap_k      f(x_k, lambda u^R_k + (1 - lambda) u^H_k) - x_{k+1} = 0           (1), (2)
  lincon_k   phi(x_k, u^H_k, theta-hat) = 0                                     (6) Human Action
             psi_l = h_l(f(x_k, u_k)) - (1 - gamma) h_l(x_k) - delta_k >= 0     (10), (11) CBF
             [hard]  h^in_l(f(x_k, u_k)) - h^in_l(x_k) + gamma_in max(h^in_l(x_k), 0) >= 0   inner barrier
with h_l(x) = ||C_xy x - o_l|| - d_th (9), h^in_l(x) = ||C_xy x - o_l|| - (r_l + r_robot + margin).
u^R_k in U^R is a variable bound. psi is written with f(x_k, u_k) rather than the variable
x_{k+1}: it is (11) literally, equal to h(x_{k+1}) at every dynamically consistent point,
and keeps every constraint stage-local (C_k x_k + D_k u_k), which the structured QP needs.

Cost (13): sum_k ||x_k - x^ref_k||^2_{Q^R} + ||u^R_k||^2_{R^R} + ||u^H_k||^2_{R^H} + w delta_k^2
+ ||x_N - x^ref_N||^2_{P^R}; yaw errors wrapped (atan2(sin e, cos e)).

Parameters p = [x(t) (3), theta-hat (4), g (3), lambda (1), obstacles (n_max x (x, y, r)),
active (n_max), x_ref (3 (N+1))]. Unused obstacle slots have active = 0: their terms drop out
of phi and their CBF rows get a lower bound of -inf.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from services.common.geometry import wrap_angle

from .config import PlannerConfig
from .errors import PlannerInputError

__all__ = [
    "approach_yaw",
    "NX",
    "NU",
    "NlpBounds",
    "NlpLayout",
    "NmpcProblem",
    "build_nmpc",
    "stage_expressions",
    "reference_trajectory",
    "pack_obstacles",
]

NX = 3
NU = 5  # u^R (2), u^H (2), delta (1)

FloatArray = NDArray[np.float64]


class NlpBounds(NamedTuple):
    """Bounds of (13) in the layout of :class:`NlpLayout`: lbw <= w <= ubw, lbg <= g <= ubg."""

    lbw: FloatArray
    ubw: FloatArray
    lbg: FloatArray
    ubg: FloatArray


@dataclass(frozen=True)
class NlpLayout:
    """Index bookkeeping of w, g and p for horizon N and n_max obstacle slots."""

    N: int
    n_obs: int
    hard: bool

    @property
    def n_w(self) -> int:
        return NX * (self.N + 1) + NU * self.N

    @property
    def n_lincon(self) -> int:
        return 2 + self.n_obs * (2 if self.hard else 1)

    @property
    def n_g(self) -> int:
        return self.N * (NX + self.n_lincon)

    @property
    def n_p(self) -> int:
        return 3 + 4 + 3 + 1 + 4 * self.n_obs + NX * (self.N + 1)

    def x_index(self, k: int) -> slice:
        s = k * (NX + NU)
        return slice(s, s + NX)

    def u_index(self, k: int) -> slice:
        s = k * (NX + NU) + NX
        return slice(s, s + NU)

    def states(self, w: FloatArray) -> FloatArray:
        """(N+1, 3) predicted states from w."""
        x = np.empty((self.N + 1, NX))
        for k in range(self.N + 1):
            x[k] = w[self.x_index(k)]
        return x

    def inputs(self, w: FloatArray) -> FloatArray:
        """(N, 5) stage inputs (u^R, u^H, delta) from w."""
        return np.stack([w[self.u_index(k)] for k in range(self.N)])

    def stack(self, xs: ArrayLike, us: ArrayLike) -> FloatArray:
        """w from (N+1, 3) states and (N, 5) stage inputs."""
        xs, us = np.asarray(xs, float), np.asarray(us, float)
        w = np.empty(self.n_w)
        for k in range(self.N):
            w[self.x_index(k)] = xs[k]
            w[self.u_index(k)] = us[k]
        w[self.x_index(self.N)] = xs[self.N]
        return w

    def g_rows(self, k: int) -> dict[str, slice]:
        """Rows of stage k in g: gap, phi, cbf, hard."""
        s = k * (NX + self.n_lincon)
        rows = {
            "gap": slice(s, s + NX),
            "phi": slice(s + NX, s + NX + 2),
            "cbf": slice(s + NX + 2, s + NX + 2 + self.n_obs),
        }
        if self.hard:
            rows["hard"] = slice(s + NX + 2 + self.n_obs, s + NX + 2 + 2 * self.n_obs)
        return rows


@dataclass
class NmpcProblem:
    """The NLP (13) as CasADi SX expressions, with its layout and bound builders."""

    cfg: PlannerConfig
    layout: NlpLayout
    w: ca.SX
    p: ca.SX
    f: ca.SX  # cost
    g: ca.SX  # constraints
    residual: ca.SX  # least-squares residual r(w): f = ||r||^2 (weights folded in)

    def pack_params(
        self, x0: ArrayLike, theta: ArrayLike, goal: ArrayLike, lam: float, obstacles: ArrayLike, xref: ArrayLike
    ) -> FloatArray:
        """p of (13): x(t), theta-hat, goal, lambda, obstacle slots, active mask, x_ref."""
        obs, active = pack_obstacles(obstacles, self.layout.n_obs)
        return np.concatenate(
            [
                np.asarray(x0, float),
                np.asarray(theta, float),
                np.asarray(goal, float),
                [float(lam)],
                obs.ravel(),
                active,
                np.asarray(xref, float).ravel(),
            ]
        )

    def bounds(self, x0: ArrayLike, active: ArrayLike, lam: float = 1.0) -> NlpBounds:
        """(lbw, ubw, lbg, ubg): x_0 = x(t), u^R in U^R, equalities, CBF rows of live obstacles.

        With lambda = 0 (baseline: the robot has no authority) the inner-barrier rows are off."""
        L, cfg = self.layout, self.cfg
        lbw = np.full(L.n_w, -np.inf)
        ubw = np.full(L.n_w, np.inf)
        lbw[L.x_index(0)] = x0
        ubw[L.x_index(0)] = x0
        lo = np.array([-cfg.v_max, -cfg.omega_max])
        for k in range(L.N):
            s = L.u_index(k).start
            lbw[s : s + 2] = lo
            ubw[s : s + 2] = -lo
        lbg = np.zeros(L.n_g)
        ubg = np.zeros(L.n_g)
        ineq_lb = np.where(np.asarray(active) > 0.5, 0.0, -np.inf)
        for k in range(L.N):
            r = L.g_rows(k)
            lbg[r["cbf"]] = ineq_lb
            ubg[r["cbf"]] = np.inf
            if L.hard:
                lbg[r["hard"]] = ineq_lb if lam > 0 else -np.inf
                ubg[r["hard"]] = np.inf
        return NlpBounds(lbw, ubw, lbg, ubg)


def pack_obstacles(obstacles: ArrayLike, n_max: int) -> tuple[FloatArray, FloatArray]:
    """(n_max, 3) obstacle slots (x, y, r) and the active mask; raises if too many."""
    o = np.asarray(obstacles, dtype=float).reshape(-1, 3) if np.size(obstacles) else np.zeros((0, 3))
    if len(o) > n_max:
        raise PlannerInputError.out_of_range("number of obstacles", len(o), 0, n_max, "(max_obstacles)")
    bad = [i for i in range(len(o)) if not np.all(np.isfinite(o[i])) or o[i, 2] < 0]
    if bad:
        raise PlannerInputError(
            f"obstacles[{bad[0]}]: {o[bad[0]].tolist()!r} needs a finite centre (x, y) [m] and a radius >= 0 [m]"
        )
    slots = np.zeros((n_max, 3))
    slots[:, :2] = 1.0e3 + 10.0 * np.arange(n_max)[:, None]  # far away (and masked off)
    slots[: len(o)] = o
    active = np.zeros(n_max)
    active[: len(o)] = 1.0
    return slots, active


def _wrap_sx(e: ca.SX) -> ca.SX:
    return ca.atan2(ca.sin(e), ca.cos(e))


def stage_expressions(
    cfg: PlannerConfig, xk: ca.SX, uk: ca.SX, pc: ca.SX, xref_k: ca.SX
) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX]:
    """Stage k of (13): (f(x_k, u_k), phi (6), inequality rows [CBF (10)/(11), inner], wrapped e_k).

    ``pc`` = [theta-hat (4), g (3), lambda (1), obstacles (3 n_max), active (n_max)];
    CBF rows are psi_l - delta_k (>= 0), inner rows h^in_l(f) - (1 - gamma_in) h^in_l(x) (>= 0).
    """
    n_obs = cfg.max_obstacles
    theta, goal, lam = pc[0:4], pc[4:7], pc[7]
    o = ca.reshape(pc[8 : 8 + 3 * n_obs], 3, n_obs).T
    active = pc[8 + 3 * n_obs : 8 + 4 * n_obs]
    t1xy, t1a, t2, t3 = theta[0], theta[1], theta[2], theta[3]
    ts = cfg.ts
    ur, uh, dk = uk[0:2], uk[2:4], uk[4]
    u = lam * ur + (1 - lam) * uh  # (2)
    c, s = ca.cos(xk[2]), ca.sin(xk[2])
    fx = ca.vertcat(xk[0] + ts * c * u[0], xk[1] + ts * s * u[0], xk[2] + ts * u[1])  # (1), (3) Euler
    # (6): B^T C^T M(theta1)(C(a + B u^H) - g) + M(theta2) u^H - theta3 sum_l B^T C_xy^T (..)/||..||^2
    xh = ca.vertcat(xk[0] + ts * c * uh[0], xk[1] + ts * s * uh[0], xk[2] + ts * uh[1])
    dxh = xh[0] - o[:, 0]
    dyh = xh[1] - o[:, 1]
    bar = ca.sum1(active * ts * (c * dxh + s * dyh) / (dxh**2 + dyh**2))
    phi_v = t1xy * ts * (c * (xh[0] - goal[0]) + s * (xh[1] - goal[1])) + t2 * uh[0] - t3 * bar
    phi_w = t1a * ts * _wrap_sx(xh[2] - goal[2]) + t2 * uh[1]
    dist_now = ca.sqrt((xk[0] - o[:, 0]) ** 2 + (xk[1] - o[:, 1]) ** 2)
    dist_next = ca.sqrt((fx[0] - o[:, 0]) ** 2 + (fx[1] - o[:, 1]) ** 2)
    rows = [(dist_next - cfg.d_th) - (1 - cfg.gamma) * (dist_now - cfg.d_th) - dk]  # (10)/(11) with slack
    if cfg.hard_barrier:
        r_in = o[:, 2] + cfg.robot_radius + cfg.hard_margin + cfg.plan_margin  # the guard's radius + plan_margin
        h_now = dist_now - r_in
        if cfg.hard_inside == "hold":  # inside the barrier: never nearer (v = 0 always meets it)
            rows.append((dist_next - r_in) - h_now + cfg.gamma_hard * ca.fmax(h_now, 0))
        else:  # "recover": (1 - gamma) h also inside, gamma |h| back per step (infeasible when v cannot)
            rows.append((dist_next - r_in) - (1 - cfg.gamma_hard) * h_now)
    e = ca.vertcat(xk[0] - xref_k[0], xk[1] - xref_k[1], _wrap_sx(xk[2] - xref_k[2]))
    return fx, ca.vertcat(phi_v, phi_w), ca.vertcat(*rows), e


def build_nmpc(cfg: PlannerConfig) -> NmpcProblem:
    """Build the NLP (13) for ``cfg`` (horizon, weights, gamma, d_th, obstacle slots)."""
    N, n_obs = cfg.horizon, cfg.max_obstacles
    L = NlpLayout(N, n_obs, cfg.hard_barrier)
    w = ca.SX.sym("w", L.n_w)
    p = ca.SX.sym("p", L.n_p)
    pc = p[3 : 11 + 4 * n_obs]
    xref = ca.reshape(p[11 + 4 * n_obs :], NX, N + 1)

    def sq(v: tuple[float, ...]) -> list[float]:
        return [math.sqrt(q) for q in v]

    sq_q, sq_p, sq_r, sq_h = sq(cfg.q_r), sq(cfg.p_r), sq(cfg.r_r), sq(cfg.r_h)
    res: list[ca.SX] = []
    g: list[ca.SX] = []
    for k in range(N):
        xk, uk = w[L.x_index(k)], w[L.u_index(k)]
        fx, phi, ineq, e = stage_expressions(cfg, xk, uk, pc, xref[:, k])
        g += [fx - w[L.x_index(k + 1)], phi, ineq]
        res += [sq_q[i] * e[i] for i in range(3)]
        res += [sq_r[i] * uk[i] for i in range(2)] + [sq_h[i] * uk[2 + i] for i in range(2)]
        res.append(math.sqrt(cfg.w) * uk[4])
    xN = w[L.x_index(N)]
    eN = ca.vertcat(xN[0] - xref[0, N], xN[1] - xref[1, N], _wrap_sx(xN[2] - xref[2, N]))
    res += [sq_p[i] * eN[i] for i in range(3)]
    residual = ca.vertcat(*res)
    return NmpcProblem(cfg, L, w, p, ca.sumsqr(residual), ca.vertcat(*g), residual)


def reference_trajectory(x0: ArrayLike, goal: ArrayLike, cfg: PlannerConfig) -> FloatArray:
    """x_ref over the horizon, (N+1, 3): the straight segment from p(t) to the goal walked
    at the nominal speed ``cfg.v_ref`` (reaching it and staying there), heading along the
    segment while travelling and the goal yaw once at the goal (or within 0.3 m of it).

    The paper leaves x_ref open; a constant goal reference makes the tracking cost
    (sum ||x_k - g||^2_{Q^R}, thousands) dwarf the slack cost w delta^2 and drags the robot
    through the d_th barrier. A reference that advances at v_ref keeps the tracking error
    of a feasible detour small, so the slack stays near zero (docs/planner.md).
    """
    x0 = np.asarray(x0, float)
    goal = np.asarray(goal, float)
    N = cfg.horizon
    if cfg.reference == "goal":  # the literal reading: x_ref = g at every stage
        ref = np.tile(goal, (N + 1, 1))
        ref[:, 2] = x0[2] + wrap_angle(goal[2] - x0[2])
        return ref
    d = goal[:2] - x0[:2]
    dist = float(np.hypot(*d))
    s = np.minimum(np.arange(N + 1) * cfg.ts * cfg.v_ref, dist)
    ref = np.empty((N + 1, 3))
    if dist > 1e-9:
        ref[:, :2] = x0[:2] + s[:, None] * (d / dist)
    else:
        ref[:, :2] = goal[:2]
    bearing = math.atan2(d[1], d[0]) if dist > 1e-9 else goal[2]
    ref[:, 2] = approach_yaw(np.full(N + 1, bearing), dist - s, goal[2], cfg)
    # unwrap the reference yaw next to the current yaw so the stored numbers stay continuous
    ref[:, 2] = x0[2] + wrap_angle(ref[:, 2] - x0[2])
    return ref


def approach_yaw(heading: ArrayLike, remaining: ArrayLike, goal_yaw: float, cfg: PlannerConfig) -> FloatArray:
    """Yaw of x_ref's points: the heading of travel, the goal yaw within ``cfg.goal_yaw_zone`` of the goal.

    ``heading`` is each point's direction of travel and ``remaining`` its distance left to the goal
    [m]. A point whose heading is more than ``cfg.goal_yaw_max_turn`` off the goal yaw keeps its
    heading until it has arrived (remaining 0), so the reference turns in place at the goal: a
    unicycle reference that moves one way while facing another (a goal yaw opposite the approach,
    the goal beside a wall) has a standstill for an optimum, which the shared loop cannot leave.
    """
    hd = np.asarray(heading, float)
    rem = np.asarray(remaining, float)
    off = np.abs(wrap_angle(goal_yaw - hd))
    turn = (rem < cfg.goal_yaw_zone) & ((off <= cfg.goal_yaw_max_turn) | (rem <= 1e-9))
    return np.asarray(np.where(turn, goal_yaw, hd), float)
