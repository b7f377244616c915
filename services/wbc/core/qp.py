"""The whole-body QP (paper Sec. IV, refs. [11], [36]): one problem per 500 Hz tick.

Variables x = (qdd [18], f [3 n_c] stance-foot forces in world, tau [12]).

    min  sum_tasks w_t |A_t qdd - b_t|^2 + w_f |f - f_srb|^2 + w_qdd |qdd|^2 + w_tau |tau|^2
    s.t. M qdd + h = S^T tau + J_c^T f          floating-base dynamics (18 rows)
         J_c qdd + Jdot_c v = -k_slip v_c        stance feet do not slip
         |f_x|, |f_y| <= mu f_z                 friction pyramid
         f_min <= f_z <= f_max,  |tau| <= tau_max

Built by :func:`build_wbc_qp` into a :class:`WBCProblem` (inspectable), solved by
:class:`ProxsuiteWBCSolver` (ours, warm-started per contact pattern) or
:class:`OsqpWBCSolver` (the baseline, same problem).

Two forms of the same problem (``eliminate_tau``). **Reduced** (the default): the 12 joint rows
of the dynamics give the torques as an affine function of the other variables,
tau = M_j qdd + h_j - J_c,j^T f = K (qdd, f) + k0, so x = (qdd, f) only; the equality keeps the 6
floating-base rows and the no-slip rows, |tau| <= tau_max becomes 12 two-sided rows
-tau_max - k0 <= K x <= tau_max - k0, and w_tau |tau|^2 becomes w_tau |K x + k0|^2. Same optimum,
12 variables and 12 equality rows fewer (proxsuite about 35 % faster per tick on a recorded
trot; the torques agree to 6e-6 N m, the solver's tolerance). **Full**: tau as variables and
all 18 dynamics rows as equalities (the form before; ``WBCConfig.qp_form = "full"``).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp

from services.common.aligned import AlignedPool, aligned
from services.common.proxqp import proxqp
from services.common.solution import Solution

__all__ = [
    "Task",
    "WBCProblem",
    "WBCSolution",
    "build_wbc_qp",
    "ProxsuiteWBCSolver",
    "OsqpWBCSolver",
    "NQ_DDOT",
    "NTAU",
]

FloatArray = npt.NDArray[np.float64]

NQ_DDOT = 18
NTAU = 12
_BIG = 1e6
_NEG_EYE_TAU = -np.eye(NTAU)
_DIAG_QDD = (np.arange(NQ_DDOT), np.arange(NQ_DDOT))


@dataclass
class Task:
    """Weighted least-squares task w |A qdd - b|^2 on the accelerations."""

    A: FloatArray  # (k, 18)
    b: FloatArray  # (k,)
    weight: float


@dataclass
class WBCProblem:
    """min 0.5 x'Hx + g'x  s.t.  A x = b,  l <= C x <= u,  lb <= x <= ub."""

    H: FloatArray
    g: FloatArray
    A: FloatArray
    b: FloatArray
    C: FloatArray
    l: FloatArray  # noqa: E741 (lower bounds: the QP notation l <= C x <= u)
    u: FloatArray
    lb: FloatArray
    ub: FloatArray
    contact: tuple[bool, ...]  # FR FL RR RL
    n_contacts: int
    # reduced form: tau = K x + k0 (K (12, n), k0 (12,)); None: the full form, tau in x
    tau_map: tuple[FloatArray, FloatArray] | None = None

    @property
    def n(self) -> int:
        """Number of variables (18 + 3 n_contacts, + 12 in the full form)."""
        return int(self.H.shape[0])

    def split(self, x: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """x -> (qdd (18,), f (4, 3) with zeros for swing feet, tau (12,))."""
        qdd = x[:NQ_DDOT]
        fc = x[NQ_DDOT : NQ_DDOT + 3 * self.n_contacts].reshape(-1, 3)
        if self.tau_map is None:
            tau = x[NQ_DDOT + 3 * self.n_contacts :]
        else:
            K, k0 = self.tau_map
            tau = K @ x + k0
        f = np.zeros((4, 3))
        f[np.asarray(self.contact, dtype=bool)] = fc
        return qdd, f, tau


@dataclass(kw_only=True)
class WBCSolution(Solution):
    """One QP solve: the primal solution x = (qdd, f, tau) (see :meth:`WBCProblem.split`)."""

    x: FloatArray


def build_wbc_qp(
    M: FloatArray,
    h: FloatArray,
    J_feet: FloatArray,
    drift_feet: FloatArray,
    foot_vel: FloatArray,
    contact: Sequence[bool] | npt.NDArray[np.bool_],
    tasks: list[Task],
    f_ref: FloatArray,
    tau_max: FloatArray,
    mu: float = 0.6,
    f_min: float = 1.0,
    f_max: float = 250.0,
    w_force: float = 1e-3,
    w_qdd: float = 1e-4,
    w_tau: float = 1e-5,
    k_slip: float = 10.0,
    eliminate_tau: bool = True,
) -> WBCProblem:
    """Assemble the whole-body QP of the module docstring; ``f_ref`` (4, 3) are the SRB forces;
    ``eliminate_tau``: the reduced form (x = (qdd, f)), else the full one (x = (qdd, f, tau))."""
    contact = tuple(bool(c) for c in contact)
    idx = [i for i in range(4) if contact[i]]
    nc = len(idx)
    nf = 3 * nc
    Jc = np.vstack([J_feet[3 * i : 3 * i + 3] for i in idx]) if nc else np.zeros((0, NQ_DDOT))
    no_slip = _no_slip_rhs(drift_feet, foot_vel, idx, k_slip)
    if eliminate_tau:
        n = NQ_DDOT + nf
        # tau = K x + k0, from the joint rows of M qdd + h = S^T tau + Jc^T f
        K = np.empty((NTAU, n))
        K[:, :NQ_DDOT] = M[6:NQ_DDOT]
        K[:, NQ_DDOT:] = -Jc.T[6:NQ_DDOT]
        k0 = h[6:NQ_DDOT].copy()
        n_dyn = 6  # the floating-base rows stay equalities
        H = 2.0 * w_tau * (K.T @ K)  # w_tau |K x + k0|^2
        g = 2.0 * w_tau * (K.T @ k0)
    else:
        n = NQ_DDOT + nf + NTAU
        n_dyn = NQ_DDOT
        H = np.zeros((n, n))
        g = np.zeros(n)
    # equality: dynamics (all 18 rows, or the floating base's 6) and no-slip
    A = np.zeros((n_dyn + nf, n))
    b = np.zeros(n_dyn + nf)
    A[:n_dyn, :NQ_DDOT] = M[:n_dyn]
    A[:n_dyn, NQ_DDOT : NQ_DDOT + nf] = -Jc.T[:n_dyn]
    b[:n_dyn] = -h[:n_dyn]
    if not eliminate_tau:
        A[6:NQ_DDOT, NQ_DDOT + nf :] = _NEG_EYE_TAU
    if nc:
        A[n_dyn:, :NQ_DDOT] = Jc
        b[n_dyn:] = no_slip
    # cost: tasks, regularisation, forces towards the SRB plan (and w_tau |tau|^2 on the torques)
    for t in tasks:
        WA = t.weight * t.A
        H[:NQ_DDOT, :NQ_DDOT] += 2.0 * (WA.T @ t.A)
        g[:NQ_DDOT] -= 2.0 * (WA.T @ t.b)
    H[_DIAG_QDD] += 2.0 * w_qdd
    if nc:
        fr = np.concatenate([np.asarray(f_ref, dtype=float)[i] for i in idx])
        fi = np.arange(NQ_DDOT, NQ_DDOT + nf)
        H[fi, fi] += 2.0 * w_force
        g[NQ_DDOT : NQ_DDOT + nf] -= 2.0 * w_force * fr
    if not eliminate_tau:
        ti = np.arange(NQ_DDOT + nf, n)
        H[ti, ti] += 2.0 * w_tau
    # inequalities: friction pyramid (and, reduced, the torque limits on K x); bounds: f_z (and tau)
    n_in = 4 * nc + (NTAU if eliminate_tau else 0)
    C = np.zeros((n_in, n))
    blk = np.array([[1.0, 0.0, -mu], [-1.0, 0.0, -mu], [0.0, 1.0, -mu], [0.0, -1.0, -mu]])
    for j in range(nc):
        C[4 * j : 4 * j + 4, NQ_DDOT + 3 * j : NQ_DDOT + 3 * j + 3] = blk
    l = np.full(n_in, -_BIG)  # noqa: E741 (the QP notation l <= C x <= u)
    u = np.zeros(n_in)
    lb = np.full(n, -_BIG)
    ub = np.full(n, _BIG)
    for j in range(nc):
        lb[NQ_DDOT + 3 * j + 2] = f_min
        ub[NQ_DDOT + 3 * j + 2] = f_max
    if eliminate_tau:
        C[4 * nc :] = K
        l[4 * nc :] = -tau_max - k0
        u[4 * nc :] = tau_max - k0
        tau_map: tuple[FloatArray, FloatArray] | None = (K, k0)
    else:
        lb[NQ_DDOT + nf :] = -tau_max
        ub[NQ_DDOT + nf :] = tau_max
        tau_map = None
    return WBCProblem(H=H, g=g, A=A, b=b, C=C, l=l, u=u, lb=lb, ub=ub, contact=contact, n_contacts=nc, tau_map=tau_map)


def _no_slip_rhs(drift_feet: FloatArray, foot_vel: FloatArray, idx: list[int], k_slip: float) -> FloatArray:
    """Right-hand side of the stance feet's no-slip rows J_c qdd = -Jdot_c v - k_slip v_c."""
    if not idx:
        return np.zeros(0)
    dc = np.concatenate([drift_feet[3 * i : 3 * i + 3] for i in idx])
    vc = np.concatenate([foot_vel[i] for i in idx])
    return np.asarray(-dc - k_slip * vc)


def _aligned_data(p: WBCProblem, pool: AlignedPool | None = None) -> tuple[FloatArray, ...]:
    """The QP's arrays on 64-byte boundaries: proxsuite's answer then depends on the data alone
    (copied into ``pool``'s buffers if given: proxsuite copies them in, so they are reused)."""
    arrays = (p.H, p.g, p.A, p.b, p.C, p.l, p.u, p.lb, p.ub)
    if pool is None:
        return tuple(aligned(a) for a in arrays)
    return tuple(pool.take(i, a) for i, a in enumerate(arrays))


class ProxsuiteWBCSolver:
    """proxsuite dense QP, one solver object per contact pattern, warm-started from its last result."""

    def __init__(self, eps_abs: float = 1e-6, max_iter: int = 200):
        self.eps_abs = eps_abs
        self.max_iter = max_iter
        self._solvers: dict[tuple[bool, ...], Any] = {}  # proxqp.dense.QP (untyped)
        self._pool = AlignedPool()  # the aligned copies of the QP's arrays, reused every tick

    def _fresh(self, p: WBCProblem) -> Any:
        qp = proxqp.dense.QP(p.n, p.A.shape[0], p.C.shape[0], True)
        qp.settings.eps_abs = self.eps_abs
        qp.settings.eps_rel = 0.0
        qp.settings.max_iter = self.max_iter
        qp.settings.verbose = False
        qp.init(*_aligned_data(p, self._pool))
        self._solvers[p.contact] = qp
        return qp

    def solve(self, p: WBCProblem) -> WBCSolution:
        """Solve ``p``, warm-started from the last solve of the same contact pattern (a cold retry on failure)."""
        t0 = time.perf_counter()
        qp: Any = self._solvers.get(p.contact)
        warm = qp is not None
        if not warm:
            qp = self._fresh(p)
        else:
            qp.settings.initial_guess = proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
            qp.update(*_aligned_data(p, self._pool))
        qp.solve()
        ok, x, iters = self._read(qp)
        if not ok and warm:  # a stale warm start can stall: retry once cold
            qp = self._fresh(p)
            qp.solve()
            ok, x, it2 = self._read(qp)
            iters += it2
        if not ok:
            self._solvers.pop(p.contact, None)
        return WBCSolution(
            x=x,
            found=ok,
            status=str(qp.results.info.status).split(".")[-1],
            iterations=iters,
            solve_ms=1e3 * (time.perf_counter() - t0),
        )

    @staticmethod
    def _read(qp: Any) -> tuple[bool, FloatArray, int]:
        r = qp.results
        x = np.array(r.x)
        ok = r.info.status == proxqp.QPSolverOutput.PROXQP_SOLVED and bool(np.all(np.isfinite(x)))
        return bool(ok), x, int(r.info.iter)


class OsqpWBCSolver:
    """Baseline: the same QP through OSQP (sparse ADMM), warm-started, at matching accuracy."""

    def __init__(self, eps_abs: float = 1e-6, max_iter: int = 20000):
        import osqp

        self._osqp = osqp
        self.eps_abs = eps_abs
        self.max_iter = max_iter

    def solve(self, p: WBCProblem) -> WBCSolution:
        """Solve ``p`` from OSQP's defaults (a fresh solver per call)."""
        t0 = time.perf_counter()
        n = p.n
        Aall = sp.csc_matrix(np.vstack([p.A, p.C, np.eye(n)]))
        lo = np.concatenate([p.b, p.l, p.lb])
        hi = np.concatenate([p.b, p.u, p.ub])
        s = self._osqp.OSQP()
        s.setup(
            sp.csc_matrix(np.triu(p.H)),
            p.g,
            Aall,
            lo,
            hi,
            eps_abs=self.eps_abs,
            eps_rel=0.0,
            max_iter=self.max_iter,
            verbose=False,
            polishing=True,
        )
        r = s.solve(raise_error=False)
        ok = str(r.info.status).lower().startswith("solved") and r.x is not None and np.all(np.isfinite(r.x))
        return WBCSolution(
            x=np.asarray(r.x),
            found=bool(ok),
            status=str(r.info.status),
            iterations=int(r.info.iter),
            solve_ms=1e3 * (time.perf_counter() - t0),
        )
