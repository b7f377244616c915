"""Models of Sec. II: the unicycle (3), the human value function (5), its stationarity
residual (6), the Boltzmann density (4) and a seeded sampler for it.

Conventions. State x = (p_x, p_y, alpha) [m, m, rad]; action u = (v, omega) [m/s, rad/s];
goal g = (g_x, g_y, g_alpha); obstacles as an (n, 2) or (n, 3) array of centres o_l (a third
column, the radius, is ignored by (5)). theta = (theta1_xy, theta1_yaw, theta2, theta3):
M(theta1) = diag(theta1_xy, theta1_xy, theta1_yaw), M(theta2) = theta2 I_2 (Sec. V-A).
Every yaw error is wrapped to [-pi, pi) by :func:`wrap_angle` before it is squared.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from services.common.geometry import wrap_angle

from .errors import PlannerConfigError, PlannerInputError

__all__ = [
    "FloatArray",
    "Vector",
    "unicycle_step",
    "unicycle_a",
    "unicycle_B",
    "human_value",
    "human_action_residual",
    "human_residual_jacobians",
    "predicted_human_action",
    "boltzmann_log_density",
    "BoltzmannOperator",
]

FloatArray = NDArray[np.float64]
Vector = NDArray[np.float64] | Sequence[float]  # a short vector (state, action, goal, theta)


def unicycle_a(x: Vector) -> FloatArray:
    """Drift a(x) of the Euler-discretised unicycle (3): a(x) = x."""
    return np.array(x, dtype=float)


def unicycle_B(x: Vector, ts: float) -> FloatArray:
    """Input matrix B(x) of (1) for the Euler-discretised unicycle (3), (3, 2)."""
    x = np.asarray(x, dtype=float)
    c, s = math.cos(x[2]), math.sin(x[2])
    return np.array([[ts * c, 0.0], [ts * s, 0.0], [0.0, ts]])


def unicycle_step(x: Vector, u: Vector, ts: float) -> FloatArray:
    """x(t+1) = f(x, u) = a(x) + B(x) u, eq. (1) with Example 1 (3), Euler step ``ts`` [s]."""
    x = np.asarray(x, dtype=float)
    return np.array([x[0] + ts * u[0] * math.cos(x[2]), x[1] + ts * u[0] * math.sin(x[2]), x[2] + ts * u[1]])


def _centres(obstacles: ArrayLike) -> FloatArray:
    o = np.asarray(obstacles, dtype=float)
    if o.size == 0:
        return np.zeros((0, 2))
    if o.ndim != 2 or o.shape[1] not in (2, 3):
        raise PlannerInputError.choice("obstacles (shape)", o.shape, ("(n, 2)", "(n, 3)"))
    return o[:, :2]


def human_value(
    x: Vector, u: Vector, theta: Vector, goal: Vector, obstacles: ArrayLike, ts: float, d_th: float
) -> float:
    """Human state-action value Q(x, u^H, theta) of eq. (5) (lower is better)."""
    t1xy, t1a, t2, t3 = theta
    xn = unicycle_step(x, u, ts)
    ex, ey, ea = xn[0] - goal[0], xn[1] - goal[1], float(wrap_angle(xn[2] - goal[2]))
    o = _centres(obstacles)
    d2 = np.sum((xn[:2] - o) ** 2, axis=1)
    return float(
        t1xy * (ex * ex + ey * ey) + t1a * ea * ea + t2 * (u[0] ** 2 + u[1] ** 2) - t3 * np.sum(np.log(d2 / d_th**2))
    )


def human_action_residual(
    x: Vector, u: Vector, theta: Vector, goal: Vector, obstacles: ArrayLike, ts: float
) -> FloatArray:
    """phi(x, u^H, theta) of eq. (6), exactly as written: phi = (1/2) grad_{u^H} Q.

    (6) drops the common factor 2 of the gradient of (5); its zeros (the stationary human
    actions) and the ratio (dphi/du)^-1 dphi/dtheta used by (17)-(19) are unchanged.
    """
    t1xy, t1a, t2, t3 = theta
    c, s = math.cos(x[2]), math.sin(x[2])
    xn = unicycle_step(x, u, ts)
    dxy = xn[:2] - _centres(obstacles)
    d2 = np.sum(dxy**2, axis=1)
    proj = ts * (c * dxy[:, 0] + s * dxy[:, 1])
    phi_v = t1xy * ts * (c * (xn[0] - goal[0]) + s * (xn[1] - goal[1])) + t2 * u[0] - t3 * np.sum(proj / d2)
    phi_w = t1a * ts * float(wrap_angle(xn[2] - goal[2])) + t2 * u[1]
    return np.array([phi_v, phi_w])


def human_residual_jacobians(
    x: Vector, u: Vector, theta: Vector, goal: Vector, obstacles: ArrayLike, ts: float
) -> tuple[FloatArray, FloatArray]:
    """(dphi/du^H (2, 2), dphi/dtheta (2, 4)) of (6), as used by (17)-(18)."""
    t1xy, t1a, t2, t3 = theta
    c, s = math.cos(x[2]), math.sin(x[2])
    xn = unicycle_step(x, u, ts)
    dxy = xn[:2] - _centres(obstacles)
    d2 = np.sum(dxy**2, axis=1)
    ed = c * dxy[:, 0] + s * dxy[:, 1]
    dv = t1xy * ts**2 + t2 - t3 * ts**2 * np.sum(1.0 / d2 - 2.0 * ed**2 / d2**2)
    dw = t1a * ts**2 + t2
    j_u = np.array([[dv, 0.0], [0.0, dw]])
    j_th = np.array(
        [
            [ts * (c * (xn[0] - goal[0]) + s * (xn[1] - goal[1])), 0.0, u[0], -np.sum(ts * ed / d2)],
            [0.0, ts * float(wrap_angle(xn[2] - goal[2])), u[1], 0.0],
        ]
    )
    return j_u, j_th


def predicted_human_action(
    x: Vector,
    theta: Vector,
    goal: Vector,
    obstacles: ArrayLike,
    ts: float,
    u0: ArrayLike | None = None,
    iters: int = 30,
) -> FloatArray:
    """Solve phi(x, u^H, theta) = 0 (6) by Newton's method from ``u0`` (the NMPC does this
    implicitly; this standalone version serves tests and diagnostics)."""
    u = np.zeros(2) if u0 is None else np.array(u0, dtype=float)
    for _ in range(iters):
        r = human_action_residual(x, u, theta, goal, obstacles, ts)
        j, _ = human_residual_jacobians(x, u, theta, goal, obstacles, ts)
        step = np.array([r[0] / j[0, 0], r[1] / j[1, 1]])
        u = u - step
        if np.max(np.abs(step)) < 1e-12:
            break
    return u


def boltzmann_log_density(
    u: Vector,
    x: Vector,
    theta: Vector,
    goal: Vector,
    obstacles: ArrayLike,
    beta: float,
    ts: float,
    d_th: float,
    v_max: float = 0.4,
    omega_max: float = 0.8,
    n_grid: int = 2001,
) -> float:
    """log P(u^H | x, theta) of eq. (4) on the action box [-v_max, v_max] x [-omega_max, omega_max].

    Z(x, theta) is the integral over the box; (5) is separable in (v, omega) for the
    unicycle, so Z = Z_v Z_omega with two 1-D trapezoid quadratures of ``n_grid`` points.
    """
    qv, qw, vg, wg = _separable_values(x, theta, goal, obstacles, ts, d_th, v_max, omega_max, n_grid)
    log_zv = _log_trapz(-beta * qv, vg)
    log_zw = _log_trapz(-beta * qw, wg)
    return -beta * human_value(x, u, theta, goal, obstacles, ts, d_th) - log_zv - log_zw


def _separable_values(
    x: Vector,
    theta: Vector,
    goal: Vector,
    obstacles: ArrayLike,
    ts: float,
    d_th: float,
    v_max: float,
    omega_max: float,
    n_grid: int,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Q(x, (v, omega), theta) = Q_v(v) + Q_omega(omega) on grids of the box (Q_v holds the constants)."""
    t1xy, t1a, t2, t3 = theta
    c, s = math.cos(x[2]), math.sin(x[2])
    vg = np.linspace(-v_max, v_max, n_grid)
    wg = np.linspace(-omega_max, omega_max, n_grid)
    px = x[0] + ts * vg * c
    py = x[1] + ts * vg * s
    o = _centres(obstacles)
    qv = t1xy * ((px - goal[0]) ** 2 + (py - goal[1]) ** 2) + t2 * vg**2
    if len(o):
        d2 = (px[:, None] - o[None, :, 0]) ** 2 + (py[:, None] - o[None, :, 1]) ** 2
        qv = qv - t3 * np.sum(np.log(d2 / d_th**2), axis=1)
    qw = t1a * wrap_angle(x[2] + ts * wg - goal[2]) ** 2 + t2 * wg**2
    return qv, qw, vg, wg


def _log_trapz(logf: FloatArray, grid: FloatArray) -> float:
    m = float(np.max(logf))
    return m + math.log(np.trapezoid(np.exp(logf - m), grid))


def _sample_1d(logf: FloatArray, grid: FloatArray, rng: np.random.Generator) -> float:
    """Inverse-CDF sample of the density exp(logf) (piecewise linear on ``grid``)."""
    f = np.exp(logf - np.max(logf))
    cells = 0.5 * (f[1:] + f[:-1]) * np.diff(grid)
    cdf = np.concatenate(([0.0], np.cumsum(cells)))
    r = rng.random() * cdf[-1]
    i = int(np.clip(np.searchsorted(cdf, r, side="right") - 1, 0, len(cells) - 1))
    # inside cell i the density is linear from f[i] to f[i+1]: solve the quadratic for the offset
    h = grid[i + 1] - grid[i]
    a, b = f[i], f[i + 1]
    rem = r - cdf[i]
    if abs(b - a) < 1e-12 * max(a, b, 1e-300):
        t = rem / max(a * h, 1e-300)
    else:
        slope = (b - a) / h
        t = (-a + math.sqrt(max(a * a + 2.0 * slope * rem, 0.0))) / slope / h
    return float(grid[i] + np.clip(t, 0.0, 1.0) * h)


@dataclass
class BoltzmannOperator:
    """Simulated noisily rational operator: draws u^H ~ P(u^H | x, theta) of eq. (4).

    The density is restricted to the joystick box [-v_max, v_max] x [-omega_max, omega_max].
    For the unicycle, Q (5) is separable, Q = Q_v(v) + Q_omega(omega), so (4) factorises and
    the sampler draws v and omega independently and exactly (inverse CDF of each 1-D
    density on an ``n_grid``-point grid of the box, linear within a cell). Its mode is
    arg min Q over the box; beta = 100 with theta = (4, 1, 0.5, 0.05) gives a standard
    deviation of about 0.1 m/s and 0.07 rad/s around it. Seeded: the same seed and inputs
    give the same actions.

    ``act(x, goal, obstacles) -> (v, omega)``; ``mode_action`` returns arg min Q on the grid.
    """

    theta: tuple[float, float, float, float] = (4.0, 1.0, 0.5, 0.05)
    beta: float = 100.0
    seed: int = 0
    ts: float = 0.1  # [s]
    d_th: float = 0.5  # [m]
    v_max: float = 0.4  # [m/s]
    omega_max: float = 0.8  # [rad/s]
    n_grid: int = 2001

    def __post_init__(self) -> None:
        if len(self.theta) != 4 or min(self.theta) <= 0:
            raise PlannerConfigError(f"theta: {self.theta!r} needs 4 entries, each in (0, inf)")
        if not self.beta > 0:
            raise PlannerConfigError(f"beta: {self.beta!r} is outside (0, inf)")
        self.rng = np.random.default_rng(self.seed)

    def act(self, x: Vector, goal: Vector, obstacles: ArrayLike) -> tuple[float, float]:
        """One sample (v [m/s], omega [rad/s]) of eq. (4) at state x."""
        qv, qw, vg, wg = _separable_values(
            x, self.theta, goal, obstacles, self.ts, self.d_th, self.v_max, self.omega_max, self.n_grid
        )
        return _sample_1d(-self.beta * qv, vg, self.rng), _sample_1d(-self.beta * qw, wg, self.rng)

    def mode_action(self, x: Vector, goal: Vector, obstacles: ArrayLike) -> tuple[float, float]:
        """arg max of (4) over the box grid, i.e. arg min Q (the noiseless operator)."""
        qv, qw, vg, wg = _separable_values(
            x, self.theta, goal, obstacles, self.ts, self.d_th, self.v_max, self.omega_max, self.n_grid
        )
        return float(vg[np.argmin(qv)]), float(wg[np.argmin(qw)])
