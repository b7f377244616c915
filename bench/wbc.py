"""`tandem bench wbc`: whole-body controller compute time per 500 Hz tick, proxsuite (ours) beside OSQP.

Inputs are real: the (state, plan) pairs the WBC met in an in-process MuJoCo closed loop
(stand-up, trot with (v, omega) step changes). Two fresh controllers replay the same
sequence in order on one core; they differ only in the QP solver (ours: proxsuite dense,
warm-started per contact pattern; baseline: OSQP on the same QP, warm-started by nothing but
its own defaults, polished, same tolerance). ``median_ms`` is the whole tick (Pinocchio terms,
tasks, QP build and solve, PD targets) in wall time; ``cpu_*`` the same in thread CPU time
(what a shared, preempting machine does not inflate); ``qp_*`` keys are the solver call alone.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np


def _record(duration: float) -> list:
    from services.wbc.closed_loop import ClosedLoop, LoopConfig

    loop = ClosedLoop()
    calls = []
    orig = loop.wbc.compute

    def rec(t, q, v, plan):
        calls.append((t, np.array(q), np.array(v), plan))
        return orig(t, q, v, plan)

    loop.wbc.compute = rec
    loop.run(
        LoopConfig(
            duration=duration,
            v=0.3,
            omega=0.0,
            cmd_start=1.0,
            schedule=[(duration * 0.4, 0.4, 0.6), (duration * 0.7, -0.3, -0.5)],
        )
    )
    return calls


def _replay(calls, solver) -> tuple[np.ndarray, np.ndarray, int, list]:
    from services.wbc.closed_loop import make_wbc

    wbc = make_wbc()
    wbc.solver = solver
    qp_ms = []
    orig = solver.solve

    def timed(p):
        r = orig(p)
        qp_ms.append(r.solve_ms)
        return r

    wbc.solver.solve = timed
    tick_ms, cpu_ms, taus = [], [], []
    for t, q, v, plan in calls:
        c0 = time.thread_time()
        t0 = time.perf_counter()
        cmd = wbc.compute(t, q, v, plan)
        tick_ms.append(1e3 * (time.perf_counter() - t0))
        cpu_ms.append(1e3 * (time.thread_time() - c0))
        taus.append(cmd.tau)
    return np.array(tick_ms), np.array(qp_ms), wbc.failures, taus, np.array(cpu_ms)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="tandem bench wbc", description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=4.0, help="closed-loop time recorded [s]")
    ap.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    args = ap.parse_args(argv)

    from services.wbc.threads import pin_to_core, single_thread_blas

    single_thread_blas()
    core = pin_to_core()
    from services.wbc.core.qp import OsqpWBCSolver, ProxsuiteWBCSolver

    print(f"recording {args.duration:.1f} s of closed-loop WBC ticks ...", file=sys.stderr)
    calls = _record(args.duration)
    tick_o, qp_o, fail_o, tau_o, cpu_o = _replay(calls, ProxsuiteWBCSolver())
    tick_b, qp_b, fail_b, tau_b, cpu_b = _replay(calls, OsqpWBCSolver())
    dtau = np.max(np.abs(np.array(tau_o) - np.array(tau_b)), axis=1)
    out = {
        "median_ms": float(np.median(tick_o)),
        "p99_ms": float(np.percentile(tick_o, 99)),
        "max_ms": float(np.max(tick_o)),
        "baseline_median_ms": float(np.median(tick_b)),
        "baseline_p99_ms": float(np.percentile(tick_b, 99)),
        "ratio": float(np.median(tick_b) / np.median(tick_o)),
        "qp_median_ms": float(np.median(qp_o)),
        "qp_p99_ms": float(np.percentile(qp_o, 99)),
        "baseline_qp_median_ms": float(np.median(qp_b)),
        "baseline_qp_p99_ms": float(np.percentile(qp_b, 99)),
        "qp_ratio": float(np.median(qp_b) / np.median(qp_o)),
        "cpu_median_ms": float(np.median(cpu_o)),
        "cpu_p99_ms": float(np.percentile(cpu_o, 99)),
        "baseline_cpu_median_ms": float(np.median(cpu_b)),
        "baseline_cpu_p99_ms": float(np.percentile(cpu_b, 99)),
        "ticks": int(len(calls)),
        "failures": int(fail_o),
        "baseline_failures": int(fail_b),
        "tau_diff_median_Nm": float(np.median(dtau)),
        "solver": "proxsuite dense (warm start per contact pattern)",
        "baseline": "OSQP (same QP, eps_abs 1e-6, polished)",
        "core": core,
    }
    if args.json:
        print(json.dumps(out))
    else:
        print(f"WBC tick (Pinocchio + QP), {len(calls)} closed-loop ticks, core {core}")
        print(f"{'':22}{'tick med':>10}{'tick p99':>10}{'QP med':>9}{'QP p99':>9}{'fails':>7}   [ms]")
        print(
            f"{'ours (proxsuite)':22}{out['median_ms']:10.3f}{out['p99_ms']:10.3f}{out['qp_median_ms']:9.3f}"
            f"{out['qp_p99_ms']:9.3f}{fail_o:7d}"
        )
        print(
            f"{'OSQP (baseline)':22}{out['baseline_median_ms']:10.3f}{out['baseline_p99_ms']:10.3f}"
            f"{out['baseline_qp_median_ms']:9.3f}{out['baseline_qp_p99_ms']:9.3f}{fail_b:7d}"
        )
        print(
            f"thread CPU time per tick (excludes preemption): ours median {out['cpu_median_ms']:.3f} / p99 "
            f"{out['cpu_p99_ms']:.3f} ms, OSQP {out['baseline_cpu_median_ms']:.3f} / {out['baseline_cpu_p99_ms']:.3f} ms"
        )
        print(
            f"ratio baseline/ours: tick {out['ratio']:.2f}x, QP {out['qp_ratio']:.2f}x; "
            f"median |tau_ours - tau_osqp|_max = {out['tau_diff_median_Nm']:.3g} N*m"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
