"""`tandem bench srb`: SRB NMPC compute time per call, ours (RTI-SQP, CasADi + proxsuite) beside IPOPT.

Inputs are real: the MPC problems (measured state, reference, contact schedule, lever arms) met
by the planner in an in-process MuJoCo closed loop (stand-up, trot with (v, omega) step changes).
Both solvers then replay the same sequence in order, each warm-started from its own previous
solution, on one core. The baseline solves the same NLP (multiple shooting) with IPOPT to
convergence; ``cost_gap`` says how far our one SQP iteration per call is from its optimum.
``median_ms``/``p99_ms`` are wall time; ``cpu_*`` thread CPU time (not inflated by preemption).
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from typing import TYPE_CHECKING, Any

import numpy as np

from bench.harness import Timer, emit, headline
from services.runtime.threads import pin_to_core, single_thread_blas

if TYPE_CHECKING:  # the solvers are imported once BLAS is set to one thread
    from services.srb_mpc.core.planner import SRBPlanner

__all__ = ["main"]

Problem = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]


def _record(duration: float) -> tuple[list[Problem], SRBPlanner]:
    """The NMPC problems (x0, x_ref, contact, feet) of an in-process closed loop, and its planner."""
    from bench.loco_loop import ClosedLoop, LoopConfig

    loop = ClosedLoop()
    problems: list[Problem] = []
    mpc = loop.planner.mpc
    orig = mpc.solve

    def rec(x0: Any, x_ref: Any, contact: Any, feet: Any) -> Any:
        problems.append((np.array(x0), np.array(x_ref), np.array(contact), np.array(feet)))
        return orig(x0, x_ref, contact, feet)

    mpc.solve = rec  # type: ignore[method-assign]
    loop.run(
        LoopConfig(
            duration=duration,
            v=0.3,
            omega=0.0,
            cmd_start=1.0,
            schedule=[(duration * 0.4, 0.4, 0.6), (duration * 0.7, -0.3, -0.5)],
        )
    )
    return problems, loop.planner


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="tandem bench srb", description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=6.0, help="closed-loop time recorded [s]")
    ap.add_argument("--baseline-calls", type=int, default=120, help="IPOPT calls (it is slow) [count]")
    ap.add_argument(
        "--linearize",
        default="shifted",
        choices=["shifted", "rollout"],
        help="RTI linearisation points (see SRBMPCConfig.linearize)",
    )
    ap.add_argument("--sqp-iters", type=int, default=1, help="SQP iterations per call")
    ap.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    args = ap.parse_args(argv)

    single_thread_blas()
    core = pin_to_core()
    from services.srb_mpc.core.mpc import SRBNMPC, IpoptSRB

    print(f"recording {args.duration:.1f} s of closed-loop SRB problems ...", file=sys.stderr)
    problems, planner = _record(args.duration)
    cfg = replace(planner.cfg.mpc, linearize=args.linearize, sqp_iters=args.sqp_iters)
    params = planner.params
    ours = SRBNMPC(cfg, params)
    base = IpoptSRB(cfg, params)
    t_ours, t_base = Timer("ours (RTI-SQP+proxsuite)"), Timer("IPOPT (baseline)")
    costs_o, costs_b, du = [], [], []
    fails_o = fails_b = 0
    nb = min(args.baseline_calls, len(problems))
    sols_o = []
    for p in problems:
        with t_ours:
            s = ours.solve(*p)
        fails_o += not s.found
        sols_o.append(s)
    for i, p in enumerate(problems[:nb]):
        with t_base:
            s = base.solve(*p)
        fails_b += not s.found
        costs_b.append(s.cost)
        costs_o.append(sols_o[i].cost)
        du.append(float(np.max(np.abs(sols_o[i].u[0] - s.u[0]))))
    gap = (np.array(costs_o) - np.array(costs_b)) / np.maximum(np.abs(np.array(costs_b)), 1e-9)
    head = headline(t_ours, t_base)
    out = {
        "median_ms": head["median_ms"],
        "p99_ms": head["p99_ms"],
        "max_ms": head["max_ms"],
        "baseline_median_ms": head["baseline_median_ms"],
        "baseline_p99_ms": head["baseline_p99_ms"],
        "ratio": head["ratio"],
        "cpu_median_ms": head["cpu_median_ms"],
        "cpu_p99_ms": head["cpu_p99_ms"],
        "baseline_cpu_median_ms": head["baseline_cpu_median_ms"],
        "calls": int(len(problems)),
        "baseline_calls": int(nb),
        "failures": int(fails_o),
        "baseline_failures": int(fails_b),
        "cost_gap_median": float(np.median(gap)),
        "cost_gap_p90": float(np.percentile(gap, 90)),
        "first_force_diff_median_N": float(np.median(du)),
        "horizon": int(cfg.horizon),
        "dt": float(cfg.dt),
        "sqp_iters": int(cfg.sqp_iters),
        "linearize": cfg.linearize,
        "solver": "RTI-SQP: CasADi rollout+Jacobians, condensed dense QP in the stance forces, proxsuite",
        "baseline": "IPOPT (CasADi nlpsol), same NLP, multiple shooting, warm-started",
        "core": core,
    }

    def table() -> None:
        print(f"SRB NMPC, N={cfg.horizon} x {cfg.dt} s, {len(problems)} closed-loop problems, core {core}")
        print(f"{'':24}{'median ms':>10}{'p99 ms':>10}{'fails':>7}")
        print(f"{'ours (RTI-SQP+proxsuite)':24}{out['median_ms']:10.3f}{out['p99_ms']:10.3f}{fails_o:7d}")
        print(f"{'IPOPT (baseline)':24}{out['baseline_median_ms']:10.3f}{out['baseline_p99_ms']:10.3f}{fails_b:7d}")
        print(
            f"thread CPU time (excludes preemption): ours median {out['cpu_median_ms']:.3f} / "
            f"p99 {out['cpu_p99_ms']:.3f} ms, "
            f"IPOPT median {out['baseline_cpu_median_ms']:.1f} ms"
        )
        print(
            f"ratio baseline/ours: {out['ratio']:.1f}x; "
            f"cost gap to IPOPT: median {100 * out['cost_gap_median']:.2f} %, "
            f"p90 {100 * out['cost_gap_p90']:.2f} %"
        )

    emit(out, as_json=args.json, table=table)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
