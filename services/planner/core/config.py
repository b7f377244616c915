"""Typed planner configuration with the paper's values (Sec. V-A) as defaults."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from .errors import PlannerConfigError

__all__ = ["PlannerConfig", "PlannerConfigError", "MODES", "blend_weight"]

MODES = ("shared", "baseline", "autonomy")


@dataclass(frozen=True)
class PlannerConfig:
    """Parameters of the CBF-based ANMPC (13), the adaptation (19) and the blend (20).

    Defaults are Sec. V-A of the paper; the fields after ``solver`` are this
    implementation's design choices (see docs/planner.md).
    """

    ts: float = 0.1  # sampling time T_s of the Euler-discretised unicycle (3) [s]
    horizon: int = 100  # prediction horizon N
    mode: Literal["shared", "baseline", "autonomy"] = "shared"
    lambda_: float = 0.35  # blend weight lambda of (2)/(20) in mode "shared"
    q_r: tuple[float, float, float] = (4.0, 4.0, 4.0)  # Q^R diagonal (x, y, yaw)
    p_r: tuple[float, float, float] = (40.0, 40.0, 40.0)  # P^R diagonal (terminal)
    r_r: tuple[float, float] = (0.4, 0.2)  # R^R diagonal (v, omega)
    r_h: tuple[float, float] = (0.02, 0.02)  # R^H diagonal (Q^H of Sec. V-A)
    w: float = 1.0e3  # slack weight of (13)
    gamma: float = 0.1  # discrete-time CBF gain of (10): gamma(s) = gamma * s
    d_th: float = 0.5  # CBF keep-out distance d_th of (7) and (5) [m]
    theta0: tuple[float, float, float, float] = (0.4, 5.0, 2.0, 2.0)  # (theta1_xy, theta1_yaw, theta2, theta3)
    theta_min: tuple[float, float, float, float] = (0.01, 0.01, 0.01, 0.001)  # box Theta, lower (> 0)
    theta_max: tuple[float, float, float, float] = (50.0, 50.0, 50.0, 50.0)  # box Theta, upper
    adapt_gain: tuple[float, float] = (0.01, 0.01)  # Gamma of (14), diagonal (v, omega)
    mu: float = 1.0  # PGD step size mu of (19)
    v_max: float = 0.4  # action box U^R and saturation of (20): |v| <= v_max [m/s]
    omega_max: float = 0.8  # |omega| <= omega_max [rad/s]
    solver: Literal["rti", "rti_hpipm", "ipopt"] = "rti"  # native C RTI | CasADi-HPIPM RTI | IPOPT
    sqp_iters: int = 1  # SQP (Gauss-Newton) iterations per tick for solver "rti"
    qp_tol: float = 1e-8  # interior-point tolerance of the stage QP (complementarity, residuals)
    prox: float = 10.0  # proximal (Levenberg-Marquardt) weight on the state steps of GN-SQP; fixed points unchanged
    prox_u: float = 0.0  # the same on the input steps
    max_violation: float = 0.05  # an RTI iterate violating (13) by more is not applied (fallback)
    ipopt_max_iter: int = 10  # as the paper runs IPOPT
    max_obstacles: int = 12  # obstacle slots in the NLP: cylinders + wall circles (unused slots are switched off)
    wall_slots: int = 2  # walls within wall_range enter as circles tangent to them (core/walls.py); 0: off
    wall_radius: float = 50.0  # radius of a wall's tangent circle [m]
    wall_range: float = 2.5  # walls nearer than this to the robot are barriers [m]
    # --- design choices beyond the paper ----------------------------------------------
    reference: Literal["path", "goal"] = "path"  # x_ref: path walked at v_ref | the goal itself (constant)
    v_ref: float = 0.3  # nominal speed of the reference path x_ref toward the goal [m/s]
    hard_barrier: bool = True  # un-slackened inner DT-CBF at r_l + robot_radius + margin
    robot_radius: float = 0.3  # robot footprint radius of the inner barrier [m]: the Go2 touched a cylinder at 0.368 m centre distance with 0.2
    hard_margin: float = 0.05  # extra margin of the inner barrier [m]
    plan_margin: float = 0.03  # the NLP's inner barrier lies this much outside the command guard's [m], so that
    # RTI's small constraint violations and the command's transport delay stay clear of the guard (without it the
    # guard and the plan can deadlock at the barrier: the plan brushes it, the guard stops v, the plan repeats)
    gamma_hard: float = 0.3  # DT-CBF gain of the inner barrier
    command_guard: bool = True  # keep the applied command inside the inner barrier
    takeover_s: float = 1.0  # after the guard fired: lambda = 1 (autonomy) for this long [s] (0: off)
    adapt_threshold: float = 0.02  # |u^H| (v [m/s] + omega [rad/s]) above which PGD adapts
    codegen: bool = True  # compile the RTI functions with gcc (casadi codegen)

    def __post_init__(self) -> None:
        _check(self.ts > 0, "ts", "must be positive", self.ts)
        _check(
            isinstance(self.horizon, int) and self.horizon >= 1, "horizon", "must be a positive integer", self.horizon
        )
        _check(self.mode in MODES, "mode", f"must be one of {', '.join(MODES)}", self.mode)
        _check(0.0 <= self.lambda_ <= 1.0, "lambda_", "must lie in [0, 1]", self.lambda_)
        for name in ("q_r", "p_r", "r_r", "r_h", "adapt_gain"):
            vals = getattr(self, name)
            _check(all(v > 0 for v in vals), name, "entries must be positive (positive definite)", vals)
        _check(self.w > 0, "w", "must be positive", self.w)
        _check(0.0 < self.gamma <= 1.0, "gamma", "must lie in (0, 1]", self.gamma)
        _check(0.0 < self.gamma_hard <= 1.0, "gamma_hard", "must lie in (0, 1]", self.gamma_hard)
        _check(self.d_th > 0, "d_th", "must be positive", self.d_th)
        _check(len(self.theta0) == 4, "theta0", "needs 4 entries", self.theta0)
        _check(all(lo > 0 for lo in self.theta_min), "theta_min", "lower bounds must be positive", self.theta_min)
        _check(
            all(lo < hi for lo, hi in zip(self.theta_min, self.theta_max)),
            "theta_max",
            "must exceed theta_min",
            self.theta_max,
        )
        _check(
            all(lo <= t <= hi for t, lo, hi in zip(self.theta0, self.theta_min, self.theta_max)),
            "theta0",
            "must lie inside [theta_min, theta_max]",
            self.theta0,
        )
        _check(self.mu > 0, "mu", "must be positive", self.mu)
        _check(
            self.v_max > 0 and self.omega_max > 0, "v_max/omega_max", "must be positive", (self.v_max, self.omega_max)
        )
        _check(self.solver in ("rti", "rti_hpipm", "ipopt"), "solver", "must be rti, rti_hpipm or ipopt", self.solver)
        _check(self.sqp_iters >= 1, "sqp_iters", "must be >= 1", self.sqp_iters)
        _check(self.max_obstacles >= 1, "max_obstacles", "must be >= 1", self.max_obstacles)
        _check(self.v_ref > 0, "v_ref", "must be positive", self.v_ref)
        _check(self.reference in ("path", "goal"), "reference", "must be path or goal", self.reference)
        _check(
            self.robot_radius >= 0 and self.hard_margin >= 0 and self.plan_margin >= 0,
            "robot_radius/hard_margin/plan_margin",
            "must be >= 0",
            (self.robot_radius, self.hard_margin, self.plan_margin),
        )

    @property
    def blend(self) -> float:
        """The lambda actually used in this config's mode."""
        return blend_weight(self.mode, self.lambda_)


def blend_weight(mode: str, lambda_: float) -> float:
    """lambda of (20) for a mode: shared -> lambda_, baseline -> 0 (human alone), autonomy -> 1."""
    if mode == "shared":
        return float(lambda_)
    if mode == "baseline":
        return 0.0
    if mode == "autonomy":
        return 1.0
    raise PlannerConfigError(f"mode: {mode!r} is not one of {', '.join(MODES)}")


def _check(ok: bool, name: str, what: str, value) -> None:
    if not ok:
        raise PlannerConfigError(f"{name}: {what}, got {value!r}")
