"""The teleoperator-aware ANMPC (Sec. III): inner NMPC (13), outer PGD (19), blend (20).

``SharedAutonomyPlanner.step`` is passive: state in, command out (no clocks, no I/O).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from .adaptation import is_commanding, pgd_update
from .blending import blend, guard_command
from .config import PlannerConfig, blend_weight, resolve_profile
from .detour import detour_path, path_reference
from .models import FloatArray, Vector, predicted_human_action, unicycle_step
from .nmpc import NlpBounds, NlpLayout, build_nmpc, pack_obstacles, reference_trajectory
from .rti_native import NativeRtiSolver
from .solvers import IpoptSolver, RtiSolver, SolveResult

__all__ = [
    "NlpSolve",
    "PlanStep",
    "SharedAutonomyPlanner",
    "Solver",
    "initial_guess",
    "shift_multipliers",
    "shift_solution",
]

Solver = NativeRtiSolver | RtiSolver | IpoptSolver


@dataclass(frozen=True)
class NlpSolve:
    """One solve of (13) at a tick: the solver's answer and the problem it answered."""

    result: SolveResult
    p: FloatArray  # parameters of (13) (NmpcProblem.pack_params)
    bounds: NlpBounds


@dataclass
class PlanStep:
    """What the planner decided at one tick."""

    u: FloatArray  # blended, saturated (and guarded) command (20) [m/s, rad/s]
    u_r: FloatArray  # robot action pi^R = u^R_{t|t} [m/s, rad/s]
    u_h_pred: FloatArray  # predicted human action u^H_{t|t} [m/s, rad/s]
    u_h_meas: FloatArray  # measured human action u^H(t) [m/s, rad/s]
    theta_hat: FloatArray  # theta-hat(t+1) after the PGD step
    lam: float
    mode: str
    ok: bool  # this tick's solve succeeded
    stop: bool  # no usable plan: command is a stop
    status: str
    iterations: int  # solver iterations actually run this tick
    solve_ms: float  # [ms]
    violation: float
    max_slack: float
    min_barrier: float  # min_l h_l(x(t)) [m] (distance minus d_th)
    predicted_path: FloatArray  # (N+1, 3) [m, m, rad]
    adapting: bool
    guarded: bool  # the command guard changed v
    failed_solves: int
    pgd_cost: float = float("nan")
    idle: bool = False  # the operator issued no command this tick (deadman released or stick at rest)
    takeover: bool = False  # shared mode driven as autonomy after the guard fired (takeover_s)
    detour: bool = False  # the planner follows a detour this tick (stalemate breaker, lambda = 1)


def shift_multipliers(layout: NlpLayout, lam: FloatArray) -> FloatArray:
    """Shift stage-wise constraint multipliers one stage ahead, repeating the last stage (dual warm start)."""
    blocks = np.asarray(lam, float).reshape(layout.N, -1)
    return np.vstack([blocks[1:], blocks[-1:]]).ravel()


def shift_solution(layout: NlpLayout, w: FloatArray) -> FloatArray:
    """Shift a stage-wise solution one stage ahead, repeating the last stage (warm start)."""
    xs, us = layout.states(w), layout.inputs(w)
    xs = np.vstack([xs[1:], xs[-1:]])
    us = np.vstack([us[1:], us[-1:]])
    return layout.stack(xs, us)


def initial_guess(
    cfg: PlannerConfig,
    layout: NlpLayout,
    x0: ArrayLike,
    theta: Vector,
    goal: Vector,
    obstacles: ArrayLike,
    lam: float,
) -> FloatArray:
    """Roll out the predicted human (phi = 0 by Newton) with u^R = 0 and delta = 0."""
    o = np.asarray(obstacles, float).reshape(-1, 3)
    xs, us = [np.asarray(x0, float)], []
    uh = np.zeros(2)
    for _ in range(layout.N):
        uh = predicted_human_action(xs[-1], theta, goal, o[:, :2], cfg.ts, u0=uh)
        if not np.all(np.isfinite(uh)):
            uh = np.zeros(2)
        us.append(np.r_[0.0, 0.0, uh, 0.0])
        xs.append(unicycle_step(xs[-1], (1.0 - lam) * uh, cfg.ts))
    return layout.stack(np.array(xs), np.array(us))


class SharedAutonomyPlanner:
    """Inner loop (13) + outer loop (19) + blend (20), one call per 10 Hz tick."""

    def __init__(self, cfg: PlannerConfig | None = None, solver: Solver | None = None) -> None:
        self.cfg = resolve_profile(cfg or PlannerConfig())
        self.prob = build_nmpc(self.cfg)
        self.L = self.prob.layout
        self.solver: Solver
        if solver is not None:
            self.solver = solver
        elif self.cfg.solver == "rti":
            self.solver = NativeRtiSolver(self.prob, prox=self.cfg.prox, prox_u=self.cfg.prox_u, qp_tol=self.cfg.qp_tol)
        elif self.cfg.solver == "rti_hpipm":
            self.solver = RtiSolver(self.prob, codegen=self.cfg.codegen)
        else:
            self.solver = IpoptSolver(self.prob, max_iter=self.cfg.ipopt_max_iter)
        self.reset()

    def reset(self, theta0: ArrayLike | None = None) -> None:
        """Forget the plans and failures; theta-hat back to ``theta0`` (default: the config's)."""
        self.theta: FloatArray = np.array(theta0 if theta0 is not None else self.cfg.theta0, float)
        self.w_prev: FloatArray | None = None  # last good solution
        self.w_iter: FloatArray | None = None  # last RTI iterate (warm start while not applied)
        self.lam_prev: FloatArray | None = None  # constraint multipliers of w_prev (IPOPT's dual warm start)
        self.fails_in_row = 0
        self.failed_solves = 0
        self.takeover_left = 0
        self.lam_last: float | None = None
        self.commanding_ticks = 0  # consecutive ticks with an operator command (0: idle)
        self.hard_dropped = False
        self.hard_dropped_count = 0
        self.goal_dist: deque[float] = deque(maxlen=max(2, round(self.cfg.stall_s / self.cfg.ts) + 1))
        self.detour_path: FloatArray | None = None  # (k, 2) the detour being followed, or None
        self.detour_left = 0  # ticks of the detour left
        self.detours = 0  # detours started since reset

    @property
    def n_decision_variables(self) -> int:
        return self.L.n_w

    def _warm_start(self, x0: FloatArray, goal: Vector, obstacles: FloatArray, lam: float) -> tuple[FloatArray, int]:
        if self.w_iter is not None and self.fails_in_row > 0:
            w = shift_solution(self.L, self.w_iter)
            return self.rewrap(w, x0), self.cfg.sqp_iters
        if self.w_prev is None:
            return initial_guess(self.cfg, self.L, x0, self.theta, goal, obstacles, lam), 30
        w = shift_solution(self.L, self.w_prev)
        return self.rewrap(w, x0), self.cfg.sqp_iters

    def rewrap(self, w: FloatArray, x0: ArrayLike) -> FloatArray:
        """``w`` with its predicted yaws on the branch of the measured yaw x0[2] (in place)."""
        x0 = np.asarray(x0, float)
        # keep the predicted yaw on the branch of the measured yaw (odometry wraps at +-pi)
        yaw_shift = x0[2] - self.L.states(w)[0, 2]
        turns = np.round(yaw_shift / (2 * np.pi)) * 2 * np.pi
        if turns != 0.0:
            for k in range(self.L.N + 1):
                w[self.L.x_index(k).start + 2] += turns
        return w

    def solve(
        self,
        x0: ArrayLike,
        goal: Vector,
        obstacles: ArrayLike,
        lam: float,
        w0: FloatArray | None = None,
        iters: int | None = None,
        hard: bool = True,
    ) -> NlpSolve:
        """One solve of (13) at x(t) with the current theta-hat, from ``w0`` (default: the warm start)."""
        x0 = np.asarray(x0, float)
        obs = np.asarray(obstacles, float).reshape(-1, 3) if np.size(obstacles) else np.zeros((0, 3))
        if self.detour_path is not None and self.detour_left > 0:
            xref = path_reference(x0, self.detour_path, goal, self.cfg)
        else:
            xref = reference_trajectory(x0, goal, self.cfg)
        p = self.prob.pack_params(x0, self.theta, goal, lam, obs, xref)
        _, active = pack_obstacles(obs, self.L.n_obs)
        bounds = self.prob.bounds(x0, active, lam if hard else 0.0)
        warm = w0 is None and self.w_prev is not None and self.fails_in_row == 0  # shifted from the last solution
        if w0 is None:
            w0, n_it = self._warm_start(x0, goal, obs, lam)
        else:
            n_it = iters or self.cfg.sqp_iters
        if iters is not None:
            n_it = iters
        if isinstance(self.solver, NativeRtiSolver):
            res = self.solver.iterate(w0, p, *bounds, iters=n_it, tol=1e-6 if n_it > 1 else 0.0, hard=hard)
        elif isinstance(self.solver, RtiSolver):
            res = self.solver.iterate(w0, p, *bounds, iters=n_it, tol=1e-6 if n_it > 1 else 0.0)
        else:
            lam_g0 = shift_multipliers(self.L, self.lam_prev) if warm and self.lam_prev is not None else None
            res = self.solver.solve(w0, p, *bounds, lam_g0=lam_g0)
        return NlpSolve(res, p, bounds)

    def _update_detour(self, x: FloatArray, goal: FloatArray, obs: FloatArray, commanding: bool) -> bool:
        """Track progress to the goal; start a detour when it stalls. True: one started this tick."""
        cfg = self.cfg
        dist = float(np.hypot(*(x[:2] - goal[:2])))
        if not cfg.detour or not commanding or self.detour_left > 0:
            self.goal_dist.clear()
            return False
        self.goal_dist.append(dist)
        full = len(self.goal_dist) == self.goal_dist.maxlen
        need = min(cfg.stall_progress_m, 0.5 * self.goal_dist[0])  # near the goal: half of what was left
        if not full or self.goal_dist[0] - dist >= need or dist < cfg.stall_goal_m:
            return False
        self.goal_dist.clear()
        path = detour_path(x, goal, obs, cfg)
        if path is None:
            return False
        self.detour_path, self.detour_left = path, int(round(cfg.detour_s / cfg.ts))
        self.detours += 1
        self.w_prev = self.w_iter = self.lam_prev = None
        return True

    def blend_lambda(self, mode: str, commanding: bool) -> float:
        """lambda of (20) this tick; call once per tick (it counts the ticks since commands resumed).

        Mode "shared" with ``idle_autonomy``: 1 while the operator issues no command (Sec. V-B),
        then a linear ramp back to ``lambda_`` over ``idle_ramp_s`` once commands resume, so the
        blended command does not jump. Other modes: their fixed weight.
        """
        cfg = self.cfg
        self.commanding_ticks = self.commanding_ticks + 1 if commanding else 0
        base = blend_weight(mode, cfg.lambda_)
        if mode != "shared" or not cfg.idle_autonomy:
            return base
        if not commanding:
            return 1.0
        ramp = max(1, round(cfg.idle_ramp_s / cfg.ts))
        if self.commanding_ticks >= ramp:
            return base
        return 1.0 - (1.0 - base) * self.commanding_ticks / ramp

    def step(
        self,
        x: ArrayLike,
        goal: ArrayLike,
        obstacles: ArrayLike,
        u_h_meas: ArrayLike = (0.0, 0.0),
        deadman: bool = True,
        mode: str | None = None,
    ) -> PlanStep:
        """One 10 Hz tick: solve (13), adapt theta-hat (19), blend (20) and guard the command."""
        cfg = self.cfg
        mode = requested = mode or cfg.mode
        x = np.asarray(x, float)
        goal = np.asarray(goal, float)
        obs = np.asarray(obstacles, float).reshape(-1, 3) if np.size(obstacles) else np.zeros((0, 3))
        u_h_meas = np.asarray(u_h_meas, float)
        commanding = is_commanding(u_h_meas, deadman, cfg.idle_threshold)
        detour_started = mode == "shared" and self._update_detour(x, goal, obs, commanding)
        if self.detour_left > 0 and mode == "shared":
            self.detour_left -= 1
            mode = "autonomy"  # along the detour
        elif self.takeover_left > 0 and mode == "shared":
            self.takeover_left -= 1
            mode = "autonomy"  # guard takeover: the operator was driving into the inner barrier
        lam = self.blend_lambda(mode, commanding)
        # a change of lambda (takeover, mode switch) changes the NLP: iterate more on that tick
        iters = None if self.lam_last in (None, lam) else max(self.cfg.sqp_iters, 5)
        self.lam_last = lam
        if iters is not None and self.w_prev is None:
            iters = None
        if detour_started and self.detour_path is not None:  # re-initialise the NLP on the detour
            xs = path_reference(x, self.detour_path, goal, cfg)
            w0 = self.L.stack(xs, np.zeros((self.L.N, 5)))
            res = self.solve(x, goal, obs, lam, w0=w0, iters=10).result
        elif self.fails_in_row >= 3:  # stuck: restart the iteration from a fresh rollout
            w0 = initial_guess(cfg, self.L, x, self.theta, goal, obs, lam)
            res = self.solve(x, goal, obs, lam, w0=w0, iters=10).result
        else:
            res = self.solve(x, goal, obs, lam, iters=iters).result
        self.hard_dropped = False
        if not res.found and cfg.hard_barrier and lam > 0:
            # the inner barrier made the predicted problem infeasible (the predicted human cannot be
            # kept out with lambda authority): solve this tick with the paper's constraints only; the
            # command guard still keeps the *applied* command outside the inner radius
            w_soft = None if self.w_iter is None else self.rewrap(shift_solution(self.L, self.w_iter), x)
            res = self.solve(
                x, goal, obs, lam, w0=w_soft, iters=max(cfg.sqp_iters, 2) if w_soft is not None else None, hard=False
            ).result
            self.hard_dropped = res.found
            self.hard_dropped_count += int(res.found)
        finite = bool(np.isfinite(res.w).all() and np.isfinite(res.violation))
        if cfg.accept_iterate and not res.found:  # the paper's use of IPOPT: its last iterate, unless gross
            ok = finite and res.violation <= cfg.accept_max_violation
        else:
            ok = bool(res.found and finite and res.violation <= cfg.max_violation)
        if res.found and np.isfinite(res.w).all():
            self.w_iter = res.w  # the RTI iterate carries on even when not applied
        stop = False
        w: FloatArray | None
        if ok:
            self.w_prev, self.fails_in_row = res.w, 0
            self.lam_prev = res.lam if res.lam.size == self.L.n_g else None
            w = res.w
        else:
            self.failed_solves += 1
            self.fails_in_row += 1
            if self.w_prev is not None and self.fails_in_row < min(self.L.N, 10):
                w = shift_solution(self.L, self.w_prev)  # shifted last good plan
                self.w_prev = w
            else:
                w, stop = None, True
        if w is not None:
            u0 = w[self.L.u_index(0)]
            u_r, u_h_pred, path = u0[0:2].copy(), u0[2:4].copy(), self.L.states(w)
            max_slack = float(np.max(np.abs(self.L.inputs(w)[:, 4])))
        else:
            u_r, u_h_pred, path, max_slack = np.zeros(2), np.zeros(2), np.tile(x, (self.L.N + 1, 1)), 0.0
        adapting = False
        cost = float("nan")
        if ok and commanding:  # Sec. V-B: the adaptation pauses while no command is issued
            st = pgd_update(
                x,
                u_h_pred,
                u_h_meas,
                self.theta,
                goal,
                obs[:, :2],
                cfg.ts,
                cfg.adapt_gain,
                cfg.mu,
                cfg.theta_min,
                cfg.theta_max,
            )
            if np.all(np.isfinite(st.theta)):
                self.theta, adapting, cost = st.theta, True, st.cost
        u_h_used = u_h_meas if deadman else np.zeros(2)
        if stop:
            u = np.zeros(2)
        else:
            u = blend(u_r, u_h_used, lam, cfg.v_max, cfg.omega_max)
        guarded = False
        if cfg.command_guard and mode != "baseline" and len(obs) and not stop:
            rin = obs[:, 2] + cfg.robot_radius + cfg.hard_margin
            u, guarded = guard_command(x, u, obs, cfg.ts, rin, cfg.gamma_hard, cfg.v_max, cfg.guard_inside)
            if guarded and requested == "shared" and cfg.takeover_s > 0:
                self.takeover_left = int(round(cfg.takeover_s / cfg.ts))
        dist = np.hypot(x[0] - obs[:, 0], x[1] - obs[:, 1]) if len(obs) else np.array([np.inf])
        return PlanStep(
            u=u,
            u_r=u_r,
            u_h_pred=u_h_pred,
            u_h_meas=u_h_meas,
            theta_hat=self.theta.copy(),
            lam=lam,
            mode=mode,
            ok=ok,
            stop=stop,
            status=res.status,
            iterations=res.iterations,
            solve_ms=res.solve_ms,
            violation=res.violation,
            max_slack=max_slack,
            min_barrier=float(np.min(dist) - cfg.d_th) if len(obs) else float("inf"),
            predicted_path=path,
            adapting=adapting,
            guarded=guarded,
            failed_solves=self.failed_solves,
            pgd_cost=cost,
            idle=not commanding,
            takeover=mode != requested,
            detour=self.detour_left > 0 or detour_started,
        )
