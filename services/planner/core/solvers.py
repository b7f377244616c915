"""Solvers for the NLP (13): the structured real-time-iteration SQP (ours) and IPOPT (reference).

``RtiSolver``: Gauss-Newton SQP on the exact NLP. The cost of (13) is a sum of squares with
constant weights, so the Gauss-Newton Hessian is the constant block-diagonal
2 diag(Q^R, R^R, R^H, w, ..., P^R); each iteration linearises the dynamics, phi = 0, the CBF
rows and the inner barrier at the current iterate (a compiled CasADi function, optionally
C code compiled by gcc) and solves the resulting stage-structured QP with HPIPM (Riccati-based
interior point, O(N)). Fixed points are KKT points of (13); nothing in the problem is
approximated. One iteration per tick from the shifted previous solution is the real-time
iteration; ``sqp_iters`` more per tick, and ``converge`` iterates to a tolerance.

``IpoptSolver``: the same NLP, same parameters and bounds, in CasADi + IPOPT with exact
Hessian; ``max_iter`` 10 and warm start from the shifted previous solution, as the paper runs it.
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from services.common.solution import Solution

from .nmpc import NU, NX, NmpcProblem

__all__ = ["SolveResult", "RtiSolver", "IpoptSolver", "constraint_violation", "CACHE_DIR"]

CACHE_DIR = Path(os.environ.get("TANDEM_CACHE", Path.home() / ".cache" / "tandem")) / "planner"


@dataclass(kw_only=True)
class SolveResult(Solution):
    """Outcome of one solve of (13): the :class:`Solution` fields and the solver's point."""

    w: NDArray[np.float64]  # primal solution (stage-wise layout of NlpLayout)
    lam: NDArray[np.float64]  # constraint multipliers (empty where the solver has none)
    violation: float  # max constraint violation of the NLP at w [m, or residual units]
    step: float = float("nan")  # inf-norm of the last SQP step (SQP solvers)
    qp_iterations: int = 0  # interior-point iterations over all QPs of the solve (SQP solvers)


def constraint_violation(g: NDArray[np.float64], lbg: NDArray[np.float64], ubg: NDArray[np.float64]) -> float:
    """max over rows of the distance of g from [lbg, ubg]."""
    lo = np.where(np.isfinite(lbg), lbg - g, -np.inf)
    hi = np.where(np.isfinite(ubg), g - ubg, -np.inf)
    return float(max(0.0, np.max(lo, initial=0.0), np.max(hi, initial=0.0)))


def _compile(fun: ca.Function, tag: str, opt: str = "-O2") -> ca.Function:
    """C-code-generate ``fun`` (in memory) and compile it with gcc into CACHE_DIR (cached by content)."""
    cg = ca.CodeGenerator(f"{tag}.c", {"with_header": False})
    cg.add(fun)
    text = str(cg.dump())
    digest = hashlib.sha1((text + opt).encode()).hexdigest()[:16]
    so = CACHE_DIR / f"{tag}_{digest}.so"
    if not so.exists():
        CACHE_DIR.mkdir(parents=True, exist_ok=True)
        c_path = CACHE_DIR / f"{tag}_{digest}.c"
        c_path.write_text(text)
        tmp = so.with_suffix(f".{os.getpid()}.tmp.so")
        subprocess.run(["gcc", "-shared", "-fPIC", opt, "-o", str(tmp), str(c_path)], check=True)
        os.replace(tmp, so)
    return ca.external(fun.name(), str(so))


class RtiSolver:
    """Structured Gauss-Newton SQP / real-time iteration for (13), QPs solved by HPIPM."""

    def __init__(self, prob: NmpcProblem, codegen: bool = True, hpipm_opts: dict[str, Any] | None = None) -> None:
        self.prob = prob
        L = prob.layout
        self.L = L
        w, p = prob.w, prob.p
        r = prob.residual
        jr = ca.jacobian(r, w)
        # Gauss-Newton Hessian is constant: 2 J_r^T J_r (J_r has constant entries)
        jr_fun = ca.Function("jr", [w, p], [jr])
        jr0 = jr_fun(np.zeros(L.n_w), np.zeros(L.n_p)).sparse()
        self.H = 2.0 * (jr0.T @ jr0)
        grad = 2.0 * ca.mtimes(jr.T, r)
        jg = ca.jacobian(prob.g, w)
        self.jg_sp = jg.sparsity()
        ev = ca.Function("planner_rti_eval", [w, p], [grad, prob.g, jg], ["w", "p"], ["grad", "g", "jg"])
        self.eval = _compile(ev, "planner_rti_eval") if codegen else ev
        g_only = ca.Function("planner_g", [w, p], [prob.g, prob.f])
        self.g_fun = _compile(g_only, "planner_g") if codegen else g_only
        nx = [NX] * (L.N + 1)
        nu = [NU] * L.N + [0]
        ng = [L.n_lincon] * L.N + [0]
        hpipm: dict[str, Any] = {
            "mode": "robust",
            "iter_max": 100,
            "res_g_max": 1e-7,
            "res_b_max": 1e-8,
            "res_d_max": 1e-8,
            "res_m_max": 1e-7,
            "warm_start": 0,
        }
        if hpipm_opts:
            hpipm.update(hpipm_opts)
        opts: dict[str, Any] = {
            "N": L.N,
            "nx": nx,
            "nu": nu,
            "ng": ng,
            "error_on_fail": False,
            "print_problem": False,
            "hpipm": hpipm,
        }
        Hsp = ca.DM(self.H).sparsity()
        self.qp = ca.conic("planner_qp", "hpipm", {"h": Hsp, "a": self.jg_sp}, opts)
        self.H_dm = ca.DM(self.H)

    def iterate(
        self,
        w: NDArray[np.float64],
        p: NDArray[np.float64],
        lbw: NDArray[np.float64],
        ubw: NDArray[np.float64],
        lbg: NDArray[np.float64],
        ubg: NDArray[np.float64],
        iters: int = 1,
        tol: float = 0.0,
    ) -> SolveResult:
        """``iters`` full Gauss-Newton SQP steps from ``w`` (stop early if the step < tol)."""
        t0 = time.perf_counter()
        w = np.array(w, dtype=float)
        lam = np.zeros(self.L.n_g)
        ok, status, n, step = True, "ok", 0, float("inf")
        for _ in range(iters):
            n += 1  # SQP iterations run (the failed one included)
            grad, g_dm, jg = self.eval(w, p)
            g = np.asarray(g_dm).ravel()
            sol = self.qp(h=self.H_dm, g=grad, a=jg, lba=lbg - g, uba=ubg - g, lbx=lbw - w, ubx=ubw - w)
            stats = self.qp.stats()
            dw = np.asarray(sol["x"]).ravel()
            if not stats.get("success", False) or not np.all(np.isfinite(dw)):
                ok, status = False, str(stats.get("return_status", "qp failed"))
                break
            w = w + dw
            lam = np.asarray(sol["lam_a"]).ravel()
            step = float(np.max(np.abs(dw)))
            if step < tol:
                break
        solve_ms = (time.perf_counter() - t0) * 1e3
        g_end, _ = self.g_fun(w, p)
        viol = constraint_violation(np.asarray(g_end).ravel(), lbg, ubg)
        return SolveResult(
            found=ok, status=status, iterations=n, solve_ms=solve_ms, w=w, lam=lam, violation=viol, step=step
        )


class IpoptSolver:
    """The reference: the NLP (13) in CasADi + IPOPT, exact Hessian, warm-started."""

    def __init__(self, prob: NmpcProblem, max_iter: int = 10, tol: float = 1e-8, print_level: int = 0) -> None:
        self.prob = prob
        nlp = {"x": prob.w, "p": prob.p, "f": prob.f, "g": prob.g}
        opts: dict[str, Any] = {
            "ipopt.max_iter": max_iter,
            "ipopt.print_level": print_level,
            "print_time": False,
            "ipopt.tol": tol,
            "ipopt.sb": "yes",
            "error_on_fail": False,
        }
        if max_iter <= 20:
            opts.update(
                {
                    "ipopt.warm_start_init_point": "yes",
                    "ipopt.mu_init": 1e-3,
                    "ipopt.warm_start_bound_push": 1e-6,
                    "ipopt.warm_start_mult_bound_push": 1e-6,
                }
            )
        self.solver = ca.nlpsol("planner_ipopt", "ipopt", nlp, opts)
        self.g_fun = ca.Function("g", [prob.w, prob.p], [prob.g])

    def solve(
        self,
        w0: NDArray[np.float64],
        p: NDArray[np.float64],
        lbw: NDArray[np.float64],
        ubw: NDArray[np.float64],
        lbg: NDArray[np.float64],
        ubg: NDArray[np.float64],
        lam_g0: NDArray[np.float64] | None = None,
    ) -> SolveResult:
        """Solve (13) from ``w0`` (and multipliers ``lam_g0``) with IPOPT."""
        t0 = time.perf_counter()
        args = dict(x0=w0, p=p, lbx=lbw, ubx=ubw, lbg=lbg, ubg=ubg)
        if lam_g0 is not None:
            args["lam_g0"] = lam_g0
        sol = self.solver(**args)
        solve_ms = (time.perf_counter() - t0) * 1e3
        st = self.solver.stats()
        w = np.asarray(sol["x"]).ravel()
        g = np.asarray(self.g_fun(w, p)).ravel()
        return SolveResult(
            found=bool(st["success"]),
            status=str(st["return_status"]),
            iterations=int(st["iter_count"]),
            solve_ms=solve_ms,
            w=w,
            lam=np.asarray(sol["lam_g"]).ravel(),
            violation=constraint_violation(g, lbg, ubg),
        )
