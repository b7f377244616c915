"""`tandem bench planner [--json]`: our RTI solver vs CasADi + IPOPT (10 iterations, warm start).

Both solve the same NLP (13) (N = 100, 10 obstacles, 803 variables) on the same sequence of
closed-loop states (the shared-mode kinematic run of a lab scenario: state, theta-hat and
lambda of every tick), each warm-started from its own shifted previous solution, in one
process pinned to one core. Headline times are wall clock around the solver call from
Python; the cpu_* keys are the thread CPU time of the same calls (robust to other load).
Accuracy: the constraint violation of every solution, and the distance of the robot action
u^R_{t|t} and of the applied blended action from a fully converged IPOPT solution (tol 1e-8)
at the same state.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from typing import Any

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):  # one core for both solvers
    os.environ.setdefault(_v, "1")

import numpy as np  # noqa: E402

from bench.eval_planner import config_from_scenario  # noqa: E402
from services.common.scenario import load_scenario  # noqa: E402
from services.planner.core.blending import blend  # noqa: E402
from services.planner.core.models import (  # noqa: E402
    BoltzmannOperator,
    FloatArray,  # noqa: E402
    unicycle_step,
)
from services.planner.core.nmpc import NlpBounds, pack_obstacles, reference_trajectory  # noqa: E402
from services.planner.core.planner import SharedAutonomyPlanner, initial_guess, shift_solution  # noqa: E402
from services.planner.core.rti_native import NativeRtiSolver  # noqa: E402
from services.planner.core.solvers import IpoptSolver  # noqa: E402

__all__ = ["main", "record_states"]


def _log(*a) -> None:
    print(*a, file=sys.stderr, flush=True)


def record_states(sc, cfg, n_max: int) -> list[dict]:
    """Closed-loop states of a shared-mode run (our planner) with the operator's commands."""
    pl = SharedAutonomyPlanner(cfg)
    op = BoltzmannOperator(theta=tuple(sc.operator.theta), beta=sc.operator.beta, seed=sc.operator.seed)
    obs, goal = sc.obstacles_array(), np.array(sc.goal.pose)
    x = np.array(sc.robot.start, float)
    out = []
    for _ in range(n_max):
        if np.hypot(*(x[:2] - goal[:2])) <= sc.goal.tolerance:
            break
        u_h = np.array(op.act(x, goal, obs))
        theta = pl.theta.copy()
        st = pl.step(x, goal, obs, u_h)
        out.append({"x": x.copy(), "theta": theta, "lam": st.lam, "u_h": u_h})
        x = unicycle_step(x, st.u, cfg.ts)
    return out


def _params(
    pl: SharedAutonomyPlanner, s: dict[str, Any], goal: FloatArray, obs: FloatArray
) -> tuple[FloatArray, NlpBounds]:
    cfg = pl.cfg
    xref = reference_trajectory(s["x"], goal, cfg)
    p = pl.prob.pack_params(s["x"], s["theta"], goal, s["lam"], obs, xref)
    _, active = pack_obstacles(obs, pl.L.n_obs)
    return p, pl.prob.bounds(s["x"], active, s["lam"])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="tandem bench planner", description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="lab_gA")
    ap.add_argument("--steps", type=int, default=150, help="closed-loop ticks to replay")
    ap.add_argument("--sqp-iters", type=int, default=None, help="SQP iterations per tick (default: config)")
    ap.add_argument("--repeat", type=int, default=1, help="timing repetitions per state of both solvers (min taken)")
    ap.add_argument("--no-converged", action="store_true", help="skip the converged-IPOPT accuracy check")
    ap.add_argument("--cpu", type=int, default=None, help="pin to this core (default: the first allowed)")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    cpus = sorted(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {a.cpu if a.cpu is not None else cpus[0]})
    try:
        return _run(a)
    finally:
        os.sched_setaffinity(0, cpus)


def _run(a) -> int:
    sc = load_scenario(a.scenario)
    cfg = config_from_scenario(sc, sqp_iters=a.sqp_iters)
    _log(f"bench planner: recording {a.steps} closed-loop states of {sc.name} ...")
    states = record_states(sc, cfg, a.steps)
    pl = SharedAutonomyPlanner(cfg)
    ours = pl.solver
    if not isinstance(ours, NativeRtiSolver):
        raise SystemExit(f"tandem bench planner: measures the native RTI solver, the config has solver {cfg.solver!r}")
    ref = IpoptSolver(pl.prob, max_iter=10)
    conv = None if a.no_converged else IpoptSolver(pl.prob, max_iter=1000, tol=1e-8)
    obs, goal = sc.obstacles_array(), np.array(sc.goal.pose)
    L = pl.L
    t_ours, t_ref, v_ours, v_ref, e_ur, e_u, e_ur_ref, it_ref, c_ours, c_ref = [], [], [], [], [], [], [], [], [], []
    w_o = w_r = lam_r = None
    for i, s in enumerate(states):
        p, bd = _params(pl, s, goal, obs)
        if w_o is None:
            w0 = initial_guess(cfg, L, s["x"], s["theta"], goal, obs, s["lam"])
            r = ours.iterate(w0, p, *bd, iters=30, tol=1e-6)
            w_o = r.w
            rr = ref.solve(w0, p, *bd)
            w_r, lam_r = rr.w, rr.lam
            continue
        ws_o = pl.rewrap(shift_solution(L, w_o), s["x"])
        best, best_cpu = np.inf, np.inf
        for _ in range(a.repeat):
            c0 = time.thread_time()
            r = ours.iterate(ws_o, p, *bd, iters=cfg.sqp_iters)
            best_cpu = min(best_cpu, (time.thread_time() - c0) * 1e3)
            best = min(best, r.solve_ms)
        t_ours.append(best)
        c_ours.append(best_cpu)
        w_o = r.w if r.found else ws_o
        v_ours.append(r.violation)
        assert w_r is not None  # the first state set it
        ws_r = pl.rewrap(shift_solution(L, w_r), s["x"])
        best_r, best_rc = np.inf, np.inf
        for _ in range(a.repeat):
            c0 = time.thread_time()
            rr = ref.solve(ws_r, p, *bd, lam_g0=lam_r)
            best_rc = min(best_rc, (time.thread_time() - c0) * 1e3)
            best_r = min(best_r, rr.solve_ms)
        t_ref.append(best_r)
        c_ref.append(best_rc)
        v_ref.append(rr.violation)
        it_ref.append(rr.iterations)
        w_r, lam_r = rr.w, rr.lam
        if conv is not None:
            rc = conv.solve(w_o, p, *bd)
            if rc.found:
                ur_c = rc.w[L.u_index(0)][:2]
                ur_o = w_o[L.u_index(0)][:2]
                e_ur.append(float(np.max(np.abs(ur_o - ur_c))))
                e_ur_ref.append(float(np.max(np.abs(rr.w[L.u_index(0)][:2] - ur_c))))
                uo = blend(ur_o, s["u_h"], s["lam"], cfg.v_max, cfg.omega_max)
                uc = blend(ur_c, s["u_h"], s["lam"], cfg.v_max, cfg.omega_max)
                e_u.append(float(np.max(np.abs(uo - uc))))
        if i % 25 == 0:
            _log(f"  {i:4d}/{len(states)}  ours {t_ours[-1]:.2f} ms  ipopt-10 {t_ref[-1]:.1f} ms")
    to, tr = np.array(t_ours), np.array(t_ref)
    res = {
        "scenario": sc.name,
        "n_states": len(to),
        "n_obstacles": len(obs),
        "horizon": cfg.horizon,
        "n_decision_variables": L.n_w,
        "solver": f"native GN-RTI ({cfg.sqp_iters} SQP iteration/tick, C Riccati interior point)",
        "median_ms": float(np.median(to)),
        "p99_ms": float(np.percentile(to, 99)),
        "max_ms": float(np.max(to)),
        "reference": "CasADi 3.8 + IPOPT (MUMPS), max_iter 10, warm start",
        "reference_median_ms": float(np.median(tr)),
        "reference_p99_ms": float(np.percentile(tr, 99)),
        "baseline_median_ms": float(np.median(tr)),
        "ratio": float(np.median(tr) / np.median(to)),
        "cpu_median_ms": float(np.median(c_ours)),
        "cpu_p99_ms": float(np.percentile(c_ours, 99)),
        "reference_cpu_median_ms": float(np.median(c_ref)),
        "cpu_ratio": float(np.median(c_ref) / np.median(c_ours)),
        "load_average_1min": os.getloadavg()[0],
        "max_constraint_violation": float(np.max(v_ours)),
        "median_constraint_violation": float(np.median(v_ours)),
        "reference_max_constraint_violation": float(np.max(v_ref)),
        "reference_median_iterations": float(np.median(it_ref)),
    }
    if e_ur:
        res.update(
            {
                "robot_action_error_vs_converged": {
                    "median": float(np.median(e_ur)),
                    "p95": float(np.percentile(e_ur, 95)),
                    "max": float(np.max(e_ur)),
                },
                "applied_action_error_vs_converged": {
                    "median": float(np.median(e_u)),
                    "p95": float(np.percentile(e_u, 95)),
                    "max": float(np.max(e_u)),
                },
                "reference_robot_action_error_vs_converged": {
                    "median": float(np.median(e_ur_ref)),
                    "p95": float(np.percentile(e_ur_ref, 95)),
                    "max": float(np.max(e_ur_ref)),
                },
            }
        )
    if a.json:
        print(json.dumps(res))
    else:
        for k, v in res.items():
            print(f"{k:44s} {v}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
