"""Typed planner configuration with the paper's values (Sec. V-A) as defaults."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Literal

from .errors import PlannerConfigError

__all__ = [
    "PlannerConfig",
    "PlannerConfigError",
    "MODES",
    "SOLVERS",
    "REFERENCES",
    "PROFILES",
    "PAPER_PROFILE",
    "blend_weight",
    "resolve_profile",
]

MODES = ("shared", "baseline", "autonomy")
SOLVERS = ("rti", "rti_hpipm", "ipopt")  # native C RTI | CasADi-HPIPM RTI | IPOPT
REFERENCES = ("path", "goal")
PROFILES = ("tandem", "paper")  # this implementation's additions on | the paper's formulation alone
# profile "paper": the NLP (13) as the paper states it, solved as the paper did (Sec. V-A): x_ref = the
# goal, the slackened d_th CBF only (no inner barrier, no command guard, no guard takeover, no walls as
# barriers), IPOPT with 10 iterations warm-started from the shifted previous primal and dual solution,
# and its last iterate applied whether or not IPOPT converged
PAPER_PROFILE: dict[str, object] = {
    "reference": "goal",
    "hard_barrier": False,
    "command_guard": False,
    "takeover_s": 0.0,
    "wall_slots": 0,
    "solver": "ipopt",
    "ipopt_max_iter": 10,
    "accept_iterate": True,
    "detour": False,
}


@dataclass(frozen=True)
class PlannerConfig:
    """Parameters of the CBF-based ANMPC (13), the adaptation (19) and the blend (20).

    Defaults are Sec. V-A of the paper; the fields after ``solver`` are this
    implementation's design choices (see docs/planner.md).
    """

    ts: float = 0.1  # sampling time T_s of the Euler-discretised unicycle (3) [s]
    horizon: int = 100  # prediction horizon N
    mode: Literal["shared", "baseline", "autonomy"] = "shared"
    # "paper": the fields of PAPER_PROFILE take the paper's values (resolve_profile), whatever they say here
    profile: Literal["tandem", "paper"] = "tandem"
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
    # apply the solver's last iterate even when it did not converge (IPOPT stopped at ipopt_max_iter),
    # as the paper applies IPOPT's 10th iterate; only a non-finite iterate or one violating (13) by more
    # than accept_max_violation (a gross infeasibility: 0.1 m of dynamics gap or 0.1 m^2 of barrier) is
    # rejected (the fallback then applies)
    accept_iterate: bool = False
    accept_max_violation: float = 0.1
    max_obstacles: int = 12  # obstacle slots in the NLP: cylinders + wall circles (unused slots are switched off)
    wall_slots: int = 2  # walls within wall_range enter as circles tangent to them (core/walls.py); 0: off
    wall_radius: float = 50.0  # radius of a wall's tangent circle [m]
    wall_range: float = 2.5  # walls nearer than this to the robot are barriers [m]
    # --- design choices beyond the paper ----------------------------------------------
    reference: Literal["path", "goal"] = "path"  # x_ref: path walked at v_ref | the goal itself (constant)
    v_ref: float = 0.3  # nominal speed of the reference path x_ref toward the goal [m/s]
    # x_ref turns to the goal yaw within goal_yaw_zone of the goal; where that yaw is more than
    # goal_yaw_max_turn off the heading of travel (a goal to be faced backward), it keeps the heading of
    # travel until the reference has arrived and turns there, in place: a unicycle reference that faces
    # away from where it moves has a standstill for an optimum (pi: the zone alone, as before)
    goal_yaw_zone: float = 0.3  # [m]
    goal_yaw_max_turn: float = math.pi / 2  # [rad]
    hard_barrier: bool = True  # un-slackened inner DT-CBF at r_l + robot_radius + margin
    robot_radius: float = 0.39  # robot radius of the inner barrier [m]: the circle around the Go2's
    # 0.70 x 0.31 m footprint (services/go2_model/footprint.py: half-diagonal 0.383 m), so a turn on the spot
    # next to a cylinder cannot swing a corner into it (with 0.3 the footprint overlapped by up to 2.4 cm)
    hard_margin: float = 0.03  # extra margin of the inner barrier [m]
    plan_margin: float = 0.03  # the NLP's inner barrier lies this much outside the command guard's [m], so that
    # RTI's small constraint violations and the command's transport delay stay clear of the guard (without it the
    # guard and the plan can deadlock at the barrier: the plan brushes it, the guard stops v, the plan repeats)
    gamma_hard: float = 0.3  # DT-CBF gain of the inner barrier
    # inside the NLP's inner barrier: "hold" = never nearer, h(x_k+1) >= h(x_k) (v = 0 always meets it, so
    # the NLP keeps the barrier and stays feasible); "recover" = (1 - gamma_hard) h there too, gamma_hard |h|
    # back per step, which no v gives when the heading is along the barrier: the NLP was then solved
    # without the barrier and planned into it while the guard held v at 0 (a standstill)
    hard_inside: Literal["hold", "recover"] = "hold"
    # inside the command guard's barrier (a legged base that drifted in): "recover" = the closest v that
    # gives gamma_hard |h| back, else full reverse (pushes the base out); "hold" = never nearer (v = 0 passes)
    guard_inside: Literal["hold", "recover"] = "recover"
    command_guard: bool = True  # keep the applied command inside the inner barrier
    takeover_s: float = 1.0  # after the guard fired: lambda = 1 (autonomy) for this long [s] (0: off)
    # --- the operator idle (Sec. V-B): "the process pauses whenever no command is issued, with lambda set to 1"
    idle_threshold: float = 0.02  # |v| + |omega| of u^H [m/s + rad/s] at or below which (or deadman released)
    # the operator issues no command: PGD (19) pauses and, with idle_autonomy, lambda = 1
    idle_autonomy: bool = True  # Sec. V-B; False: lambda stays at lambda_ while idle (adaptation still pauses)
    idle_ramp_s: float = 0.3  # hand-over back from lambda = 1 to lambda_ once commands resume, linear [s] (0: a step)
    codegen: bool = True  # compile the RTI functions with gcc (casadi codegen)
    # --- stalemate breaker (docs/planner.md, "Detours"): when the distance to the goal has not shrunk by
    # stall_progress_m in stall_s while the operator commands in mode "shared", the planner takes over
    # (lambda = 1) for detour_s along a grid path that keeps the inner barrier's clearance, with x_ref on
    # that path and the NLP re-initialised from it
    detour: bool = True
    stall_s: float = 4.0  # [s]
    stall_progress_m: float = 0.15  # [m]; within 2 stall_progress_m of the goal: half the distance left
    # within this distance of the goal progress is not watched (the final metres are: an operator can
    # hold the robot just outside the goal's tolerance as well as in front of a cylinder)
    stall_goal_m: float = 0.1  # [m]
    detour_s: float = 6.0  # [s]
    detour_resolution: float = 0.05  # grid of the detour's path [m]
    # a detour may start from inside the clearance, climbing out first (grid_path's escape). Off by
    # default: in the legged study it broke one stalemate (lab gA, S04: reached) and in another trial
    # (lab gB, S04) its manoeuvres next to a cylinder ended in a 1.3 cm footprint contact, because the
    # legged base does not track the planner's reversing bang-bang commands as the unicycle the
    # robot-side safety stage assumes (docs/planner.md, "Detours")
    detour_escape: bool = False

    def __post_init__(self) -> None:
        _positive("ts", self.ts, "s")
        if isinstance(self.horizon, bool) or not isinstance(self.horizon, int) or self.horizon < 1:
            raise PlannerConfigError.out_of_range("horizon", self.horizon, 1, "inf", "stages (an integer)")
        _one_of("mode", self.mode, MODES)
        _one_of("profile", self.profile, PROFILES)
        _within("lambda_", self.lambda_, 0.0, 1.0)
        for name in ("q_r", "p_r", "r_r", "r_h", "adapt_gain"):
            for i, v in enumerate(getattr(self, name)):
                _positive(f"{name}[{i}]", v)
        _positive("w", self.w)
        _require(0.0 < self.gamma <= 1.0, "gamma", self.gamma, "(0, 1]")
        _require(0.0 < self.gamma_hard <= 1.0, "gamma_hard", self.gamma_hard, "(0, 1]")
        _positive("d_th", self.d_th, "m")
        if len(self.theta0) != 4:
            raise PlannerConfigError(
                f"theta0: {self.theta0!r} has {len(self.theta0)} entries, "
                "needs 4 (theta1_xy, theta1_yaw, theta2, theta3)"
            )
        for i, lo in enumerate(self.theta_min):
            _positive(f"theta_min[{i}]", lo)
        for i, (lo, hi) in enumerate(zip(self.theta_min, self.theta_max, strict=False)):
            _require(lo < hi, f"theta_max[{i}]", hi, f"({lo}, inf) (above theta_min[{i}])")
        for i, (t, lo, hi) in enumerate(zip(self.theta0, self.theta_min, self.theta_max, strict=False)):
            _within(f"theta0[{i}]", t, lo, hi)
        _positive("mu", self.mu)
        _positive("v_max", self.v_max, "m/s")
        _positive("omega_max", self.omega_max, "rad/s")
        _one_of("solver", self.solver, SOLVERS)
        _within("sqp_iters", self.sqp_iters, 1, "inf")
        _within("max_obstacles", self.max_obstacles, 1, "inf")
        _positive("v_ref", self.v_ref, "m/s")
        _within("goal_yaw_zone", self.goal_yaw_zone, 0.0, 10.0, "m")
        _within("goal_yaw_max_turn", self.goal_yaw_max_turn, 0.0, math.pi, "rad")
        _one_of("reference", self.reference, REFERENCES)
        _one_of("hard_inside", self.hard_inside, ("hold", "recover"))
        _one_of("guard_inside", self.guard_inside, ("hold", "recover"))
        _positive("accept_max_violation", self.accept_max_violation)
        _within("idle_threshold", self.idle_threshold, 0.0, "inf", "m/s + rad/s")
        _within("idle_ramp_s", self.idle_ramp_s, 0.0, 60.0, "s")
        for name, lo, hi in (("stall_s", 0.5, 60.0), ("detour_s", 0.1, 60.0), ("detour_resolution", 0.01, 0.5)):
            _within(name, getattr(self, name), lo, hi, "s" if name.endswith("_s") else "m")
        _within("stall_progress_m", self.stall_progress_m, 0.0, 10.0, "m")
        _within("stall_goal_m", self.stall_goal_m, 0.0, 10.0, "m")
        for name in ("robot_radius", "hard_margin", "plan_margin"):
            _within(name, getattr(self, name), 0.0, "inf", "m")

    @property
    def blend(self) -> float:
        """The lambda actually used in this config's mode."""
        return blend_weight(self.mode, self.lambda_)


def resolve_profile(cfg: PlannerConfig) -> PlannerConfig:
    """The config the planner runs: ``cfg`` itself, or with PAPER_PROFILE's values for profile "paper"."""
    if cfg.profile == "paper":
        return replace(cfg, **PAPER_PROFILE)  # type: ignore[arg-type]
    return cfg


def blend_weight(mode: str, lambda_: float) -> float:
    """lambda of (20) for a mode: shared -> lambda_, baseline -> 0 (human alone), autonomy -> 1."""
    if mode == "shared":
        return float(lambda_)
    if mode == "baseline":
        return 0.0
    if mode == "autonomy":
        return 1.0
    raise PlannerConfigError.choice("mode", mode, MODES)


def _require(ok: bool, key: str, value: object, valid: str) -> None:
    """``key: value is outside valid`` unless ok (``valid`` names the range, e.g. ``(0, 1]``)."""
    if not ok:
        raise PlannerConfigError(f"{key}: {value!r} is outside {valid}")


def _positive(key: str, value: float, unit: str = "") -> None:
    _require(value > 0, key, value, "(0, inf)" + (f" {unit}" if unit else ""))


def _within(key: str, value: float, lo: float, hi: float | str, unit: str = "") -> None:
    if not lo <= value <= (float(hi) if isinstance(hi, str) else hi):
        raise PlannerConfigError.out_of_range(key, value, lo, hi, unit)


def _one_of(key: str, value: str, choices: tuple[str, ...]) -> None:
    if value not in choices:
        raise PlannerConfigError.choice(key, value, choices)
