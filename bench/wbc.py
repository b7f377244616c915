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
import sys
from typing import TYPE_CHECKING, Any

import numpy as np

from bench.harness import Timer, emit, headline, stats
from services.runtime.threads import pin_to_core, single_thread_blas

if TYPE_CHECKING:  # the controllers are imported once BLAS is set to one thread
    from services.srb_mpc.core.plan import PlanData
    from services.wbc.core.qp import OsqpWBCSolver, ProxsuiteWBCSolver

__all__ = ["main"]

Call = tuple[float, np.ndarray, np.ndarray, "PlanData | None"]


def _record(duration: float) -> list[Call]:
    """The (t, q, v, plan) of every WBC call in an in-process closed loop (stand-up, trot, steps)."""
    from bench.loco_loop import ClosedLoop, LoopConfig

    loop = ClosedLoop()
    calls: list[Call] = []
    orig = loop.wbc.compute

    def rec(t: float, q: np.ndarray, v: np.ndarray, plan: PlanData | None) -> Any:
        calls.append((t, np.array(q), np.array(v), plan))
        return orig(t, q, v, plan)

    loop.wbc.compute = rec  # type: ignore[method-assign]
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


def _replay(calls: list[Call], solver: ProxsuiteWBCSolver | OsqpWBCSolver, name: str) -> tuple[Timer, Timer, int, list]:
    """A fresh WBC with ``solver`` replays ``calls`` in order: (tick timer, QP timer, failures, torques)."""
    from services.wbc.core.command import BAD_STATE, NO_PLAN
    from services.wbc.core.factory import make_wbc

    wbc = make_wbc()
    wbc.solver = solver  # type: ignore[assignment]
    tick, qp = Timer(name), Timer(f"{name} QP")
    taus = []
    for t, q, v, plan in calls:
        with tick:
            cmd = wbc.compute(t, q, v, plan)
        if cmd.status not in (NO_PLAN, BAD_STATE):  # a QP was solved (found or not)
            qp.add(cmd.solve_ms)
        taus.append(cmd.tau)
    return tick, qp, wbc.failures, taus


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="tandem bench wbc", description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=4.0, help="closed-loop time recorded [s]")
    ap.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    args = ap.parse_args(argv)

    single_thread_blas()
    core = pin_to_core()
    from services.wbc.core.qp import OsqpWBCSolver, ProxsuiteWBCSolver

    print(f"recording {args.duration:.1f} s of closed-loop WBC ticks ...", file=sys.stderr)
    calls = _record(args.duration)
    tick_o, qp_o, fail_o, tau_o = _replay(calls, ProxsuiteWBCSolver(), "ours (proxsuite)")
    tick_b, qp_b, fail_b, tau_b = _replay(calls, OsqpWBCSolver(), "OSQP (baseline)")
    dtau = np.max(np.abs(np.array(tau_o) - np.array(tau_b)), axis=1)
    head = headline(tick_o, tick_b)
    qo, qb = stats(qp_o.wall_ms), stats(qp_b.wall_ms)
    out = {
        "median_ms": head["median_ms"],
        "p99_ms": head["p99_ms"],
        "max_ms": head["max_ms"],
        "baseline_median_ms": head["baseline_median_ms"],
        "baseline_p99_ms": head["baseline_p99_ms"],
        "ratio": head["ratio"],
        "qp_median_ms": qo.median_ms,
        "qp_p99_ms": qo.p99_ms,
        "baseline_qp_median_ms": qb.median_ms,
        "baseline_qp_p99_ms": qb.p99_ms,
        "qp_ratio": qb.median_ms / qo.median_ms,
        "cpu_median_ms": head["cpu_median_ms"],
        "cpu_p99_ms": head["cpu_p99_ms"],
        "baseline_cpu_median_ms": head["baseline_cpu_median_ms"],
        "baseline_cpu_p99_ms": head["baseline_cpu_p99_ms"],
        "ticks": int(len(calls)),
        "failures": int(fail_o),
        "baseline_failures": int(fail_b),
        "tau_diff_median_Nm": float(np.median(dtau)),
        "solver": "proxsuite dense (warm start per contact pattern)",
        "baseline": "OSQP (same QP, eps_abs 1e-6, polished)",
        "core": core,
    }

    def table() -> None:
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
            f"{out['cpu_p99_ms']:.3f} ms, "
            f"OSQP {out['baseline_cpu_median_ms']:.3f} / {out['baseline_cpu_p99_ms']:.3f} ms"
        )
        print(
            f"ratio baseline/ours: tick {out['ratio']:.2f}x, QP {out['qp_ratio']:.2f}x; "
            f"median |tau_ours - tau_osqp|_max = {out['tau_diff_median_Nm']:.3g} N*m"
        )

    emit(out, as_json=args.json, table=table)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
