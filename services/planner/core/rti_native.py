"""Native real-time-iteration solver: CasADi-generated stage function + C structured IP.

The library (:mod:`.rti_build`) holds the Gauss-Newton SQP loop and a Riccati-based Mehrotra
interior point for the stage QP (``rti_kernel.c``); it is called through ctypes, one call
per tick, no Python in the inner loop. Each solver owns its own C context (every array the
kernel works in), so any number of solvers live side by side in one process, in any threads.
"""

from __future__ import annotations

import ctypes
import time
import weakref

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import PlannerBuildError, PlannerInputError
from .nmpc import NmpcProblem
from .rti_build import build_library
from .rti_layout import STATUS, RtiInfo, RtiWeights
from .solvers import SolveResult, constraint_violation

__all__ = ["NativeRtiSolver"]

_dp = ctypes.POINTER(ctypes.c_double)
_ip = ctypes.POINTER(ctypes.c_int)
_STATUS_NAME = {code: name for name, code in STATUS.items()}


def _c_array(values: ArrayLike) -> NDArray[np.float64]:
    return np.ascontiguousarray(values, dtype=float)


class NativeRtiSolver:
    """Gauss-Newton SQP on the exact NLP (13), QPs by a structured interior point in C.

    ``weights`` (an :class:`.rti_layout.RtiWeights`) may be changed between calls; ``max_retries``
    bounds the Levenberg-Marquardt safeguard of :meth:`iterate`.
    """

    def __init__(
        self,
        prob: NmpcProblem,
        qp_max_iter: int = 40,
        qp_tol: float = 1e-8,
        prox: float = 0.0,
        prox_u: float | None = None,
    ) -> None:
        self.prob = prob
        self.L = prob.layout
        cfg = prob.cfg
        self.cfg = cfg
        self.native = build_library(cfg)
        self.npc = self.native.npc
        self.nin = self.native.layout.nin
        lib = self.native.lib
        ctx = lib.rti_create(self.L.N, self.npc)
        if not ctx:
            raise PlannerBuildError(f"rti_create: no memory for a context of horizon {self.L.N}")
        self._ctx = ctypes.c_void_p(ctx)
        weakref.finalize(self, lib.rti_free, self._ctx)
        self.weights = RtiWeights()
        self.weights.q[:] = cfg.q_r
        self.weights.p[:] = cfg.p_r
        self.weights.r[:] = cfg.r_r
        self.weights.rh[:] = cfg.r_h
        self.weights.w_slack = cfg.w
        self.weights.v_max = cfg.v_max
        self.weights.omega_max = cfg.omega_max
        self.weights.prox = prox
        self.weights.prox_u = prox if prox_u is None else prox_u
        self.qp_max_iter, self.qp_tol = qp_max_iter, qp_tol
        self.g_fun = ca.Function("g", [prob.w, prob.p], [prob.g])
        self.info = RtiInfo()
        self.max_retries = 2
        self.retries = 0
        self.last_violation = 0.0

    def _call(
        self,
        pc: NDArray[np.float64],
        xref: NDArray[np.float64],
        x0: NDArray[np.float64],
        rows: NDArray[np.int32],
        w: NDArray[np.float64],
        iters: int,
        tol: float,
    ) -> int:
        return int(
            self.native.lib.rti_iterate(
                self._ctx,
                pc.ctypes.data_as(_dp),
                xref.ctypes.data_as(_dp),
                x0.ctypes.data_as(_dp),
                ctypes.byref(self.weights),
                rows.ctypes.data_as(_ip),
                w.ctypes.data_as(_dp),
                int(iters),
                int(self.qp_max_iter),
                float(self.qp_tol),
                float(tol),
                ctypes.byref(self.info),
            )
        )

    def iterate(
        self,
        w: ArrayLike,
        p: ArrayLike,
        lbw: ArrayLike,
        ubw: ArrayLike,
        lbg: ArrayLike,
        ubg: ArrayLike,
        iters: int = 1,
        tol: float = 0.0,
        check: bool = False,
        hard: bool = True,
    ) -> SolveResult:
        """``iters`` GN-SQP steps from ``w`` at parameters ``p`` (bounds as built by NmpcProblem.bounds).

        The bounds are implied by p (x_0 = x(t), U^R, live obstacle rows); ``check`` re-evaluates
        the violation with the CasADi NLP as well (slow; tests). ``iterations`` of the result
        counts every SQP iteration run, those of redone attempts included."""
        n = self.L.n_obs
        t0 = time.perf_counter()
        w = np.array(w, dtype=float)
        p = _c_array(p)
        pc = _c_array(p[3 : 11 + 4 * n])
        xref = _c_array(p[11 + 4 * n :])
        x0 = _c_array(p[0:3])
        active = pc[8 + 3 * n : 8 + 4 * n] > 0.5
        masks = [active] + ([active & (p[10] > 0) & hard] if self.L.hard else [])
        rows = np.concatenate(masks).astype(np.int32)
        w_start = w.copy()
        base = (self.weights.prox, self.weights.prox_u)
        sqp_total = qp_total = 0
        rc = STATUS["ok"]
        attempt = 0
        for attempt in range(self.max_retries + 1):
            # Levenberg-Marquardt safeguard: a step that blows the violation up is redone with a
            # 10x stronger proximal term (fixed points, i.e. the KKT points of (13), are unchanged)
            scale = 10.0**attempt
            self.weights.prox, self.weights.prox_u = base[0] * scale, base[1] * scale
            if attempt:
                w[:] = w_start
            rc = self._call(pc, xref, x0, rows, w, iters, tol)
            sqp_total += self.info.sqp_iterations
            qp_total += self.info.qp_iterations
            if rc == STATUS["ok"] and self.info.violation <= max(4.0 * self.last_violation, 1e-2):
                break
        self.weights.prox, self.weights.prox_u = base
        self.retries = attempt
        if rc == STATUS["ok"]:
            self.last_violation = float(self.info.violation)
        solve_ms = (time.perf_counter() - t0) * 1e3
        finite = bool(np.all(np.isfinite(w)))
        ok = rc == STATUS["ok"] and finite
        viol = float(self.info.violation)
        if check:
            g = np.asarray(self.g_fun(w, p)).ravel()
            viol = constraint_violation(g, np.asarray(lbg, float), np.asarray(ubg, float))
        status = "not_finite" if rc == STATUS["ok"] and not finite else _STATUS_NAME.get(rc, f"code_{rc}")
        return SolveResult(
            found=ok,
            status=status,
            iterations=sqp_total,
            solve_ms=solve_ms,
            w=w,
            lam=np.zeros(0),
            violation=viol,
            step=float(self.info.step),
            qp_iterations=qp_total,
        )

    def eval_stage(self, x: ArrayLike, u: ArrayLike, p_stage: ArrayLike) -> ctypes.Structure:
        """The stage function at (x_k, u_k) with stage parameters (pc, x^ref_k), as a StageOut."""
        out = self.native.stage_out()
        xs, us, ps = _c_array(x), _c_array(u), _c_array(p_stage)
        if ps.size != self.npc + 3:
            raise PlannerInputError(f"p_stage: {ps.size} entries, the stage function takes {self.npc + 3}")
        rc = self.native.lib.rti_eval_stage(
            self._ctx, xs.ctypes.data_as(_dp), us.ctypes.data_as(_dp), ps.ctypes.data_as(_dp), ctypes.byref(out)
        )
        if rc != 0:
            raise PlannerBuildError(f"rti_eval_stage: the stage function returned {rc}")
        return out
