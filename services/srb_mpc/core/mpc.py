"""SRB nonlinear MPC (paper Sec. IV, ref. [14]): real-time-iteration SQP on the RK2-discretised SRB dynamics.

NLP over the horizon k = 0..N-1 (knot spacing dt):

    min_U  sum_{k=1..N} |x_k - xref_k|^2_Q + sum_{k=0..N-1} |u_k - uref_k|^2_R
    s.t.   x_{k+1} = F(x_k, u_k, r_k),  x_0 = measured state           (SRB dynamics, srb_model)
           |f_x|, |f_y| <= mu f_z,  c_ik f_min <= f_z <= c_ik f_max       (friction pyramid, force bounds)
           f_ik = 0 if leg i is in swing at knot k                        (contact schedule)

Solver route (fast): sequential quadratic programming in the real-time-iteration form.
Each SQP iteration rolls the warm-start forces out through the nonlinear dynamics, takes the
exact Jacobians A_k, B_k along that rollout (CasADi), condenses the states away
(X = Xbar + G (U - Ubar)) and solves the dense QP in the forces with proxsuite, warm-started
from the previous solution. Baseline route: the same NLP (multiple shooting) through IPOPT.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
import numpy.typing as npt

from services.common.aligned import aligned
from services.common.proxqp import proxqp

from .errors import SRBMPCError
from .plan import SRBSolution
from .srb_model import NU, NX, SRBParams, srb_step_function

__all__ = ["SRBMPCConfig", "SRBSolution", "CondensedQP", "SRBNMPC", "IpoptSRB", "SRBMPCError"]

FloatArray = npt.NDArray[np.float64]
LINEARIZE = ("shifted", "rollout")


@dataclass(frozen=True)
class SRBMPCConfig:
    """SRB NMPC settings; defaults track a 0.4 s trot with a 0.4 s horizon."""

    horizon: int = 16  # knots N
    dt: float = 0.025  # knot spacing [s]  (horizon N*dt = 0.4 s >= 0.3 s)
    mu: float = 0.6  # friction coefficient of the pyramid
    f_min: float = 2.0  # min normal force of a stance foot [N]
    f_max: float = 200.0  # max normal force of a stance foot [N]
    # state weights Q: p(3), rpy(3), v(3), w(3)
    q_weights: tuple[float, ...] = (5.0, 5.0, 300.0, 200.0, 200.0, 50.0, 20.0, 20.0, 10.0, 2.0, 2.0, 10.0)
    r_weight: float = 1e-4  # force weight R [1/N^2]
    sqp_iters: int = 1  # SQP iterations per call (1 = real-time iteration)
    qp_eps: float = 1e-5  # proxsuite absolute tolerance
    # RTI linearisation points: "shifted" at the previous solution's states (multiple-shooting RTI),
    # "rollout" along the rollout of the shifted forces
    linearize: str = "shifted"
    codegen: bool = True  # compile the rollout/Jacobian function to C once (cached); False: CasADi's VM

    def __post_init__(self) -> None:
        if self.horizon < 2:
            raise SRBMPCError(f"horizon: {self.horizon!r} knots must be >= 2")
        if self.horizon * self.dt < 0.3 - 1e-9:
            raise SRBMPCError(
                f"horizon*dt: {self.horizon} x {self.dt} = {self.horizon * self.dt:.3f} s must be >= 0.3 s"
            )
        if not 0.0 < self.mu <= 2.0:
            raise SRBMPCError(f"mu: {self.mu!r} is outside (0, 2]")
        if not 0.0 <= self.f_min < self.f_max:
            raise SRBMPCError(f"f_min, f_max: need 0 <= f_min < f_max [N], got {self.f_min!r}, {self.f_max!r}")
        if len(self.q_weights) != NX:
            raise SRBMPCError(f"q_weights: needs {NX} values (p, rpy, v, w), got {len(self.q_weights)}")
        if self.linearize not in ("shifted", "rollout"):
            raise SRBMPCError.choice("linearize", self.linearize, LINEARIZE)
        if self.sqp_iters < 1:
            raise SRBMPCError(f"sqp_iters: {self.sqp_iters!r} must be >= 1")


@dataclass
class CondensedQP:
    """min 0.5 U'HU + g'U  s.t.  l <= C U <= u,  lb <= U <= ub over the stance forces U (condensed SQP subproblem)."""

    H: np.ndarray
    g: np.ndarray
    C: np.ndarray
    l: np.ndarray  # noqa: E741 (lower bounds: the QP notation l <= C x <= u)
    u: np.ndarray
    lb: np.ndarray
    ub: np.ndarray
    x_bar: np.ndarray  # rollout the QP is linearised about (N+1, 12)
    u_bar: np.ndarray  # forces of that rollout (N, 12)
    G: np.ndarray  # d(x_1..x_N)/dU_active
    active: np.ndarray  # indices of the QP variables in the flat (N*12,) force vector


def compiled(fn: ca.Function) -> ca.Function:
    """``fn`` generated to C and compiled once per machine (cache ``$TANDEM_CACHE`` or ~/.cache/tandem,
    keyed by the code's hash); falls back to ``fn`` itself if no C compiler works."""
    import hashlib
    import logging
    import os
    import shutil
    import subprocess
    import tempfile

    cc = shutil.which(os.environ.get("CC", "gcc")) or shutil.which("cc")
    if cc is None:
        return fn
    cache = os.environ.get("TANDEM_CACHE") or os.path.join(os.path.expanduser("~"), ".cache", "tandem")
    try:
        os.makedirs(cache, exist_ok=True)
        with tempfile.TemporaryDirectory() as tmp:
            cwd = os.getcwd()
            os.chdir(tmp)
            try:
                c_file = fn.generate(f"{fn.name()}.c", {"with_header": False})
            finally:
                os.chdir(cwd)
            code = open(os.path.join(tmp, c_file), "rb").read()
            tag = hashlib.sha256(code).hexdigest()[:16]
            so = os.path.join(cache, f"{fn.name()}_{tag}.so")
            if not os.path.exists(so):
                logging.getLogger("srb_mpc").info("compiling %s to C (once, cached in %s) ...", fn.name(), cache)
                part = so + f".{os.getpid()}.part"
                subprocess.run(
                    [cc, "-O1", "-fPIC", "-shared", os.path.join(tmp, c_file), "-o", part, "-lm"],
                    check=True,
                    capture_output=True,
                )
                os.replace(part, so)
        return ca.external(fn.name(), so)
    except (OSError, subprocess.CalledProcessError, RuntimeError) as exc:
        logging.getLogger("srb_mpc").warning("C code generation of %s failed (%s); using CasADi's VM", fn.name(), exc)
        return fn


class NumpyFunction:
    """A CasADi function called on numpy buffers (CasADi's ``FunctionBuffer``): no DM in or out.

    Calling a ``ca.Function`` with numpy arrays converts every argument to a DM and every result
    back through a Python list of its elements (``DM.full``), which cost about a quarter of the
    SRB NMPC's time at 60 Hz. Here the arguments are copied into preallocated column-major
    buffers, the function writes its nonzeros into preallocated result buffers, and each result
    comes back as a new dense C-ordered array (sparse results scattered by their pattern). The
    numbers are the function's own: bit for bit those of the DM call.
    """

    def __init__(self, fn: ca.Function) -> None:
        self.fn = fn
        buf_eval: tuple[Any, Any] = fn.buffer()  # (FunctionBuffer, its eval); CasADi's stubs are wrong here
        self._buf, self._eval = buf_eval
        self._args: list[FloatArray] = []
        self._in_shapes: list[tuple[int, int]] = []
        for i in range(fn.n_in()):
            sp = fn.sparsity_in(i)
            if not sp.is_dense():
                raise SRBMPCError(f"{fn.name()}: input {i} is sparse; NumpyFunction takes dense inputs only")
            a = np.zeros(sp.numel())
            self._buf.set_arg(i, a.data)  # CasADi checks the buffer's size
            self._args.append(a)
            self._in_shapes.append((sp.size1(), sp.size2()))
        self._res: list[FloatArray] = []
        self._out: list[tuple[tuple[int, int], npt.NDArray[np.int64] | None]] = []
        for i in range(fn.n_out()):
            sp = fn.sparsity_out(i)
            r = np.zeros(sp.nnz())
            self._buf.set_res(i, r.data)
            self._res.append(r)
            shape = (sp.size1(), sp.size2())
            if sp.is_dense():
                self._out.append((shape, None))
            else:
                rows, cols = (np.asarray(ix, dtype=np.int64) for ix in sp.get_triplet())  # CasADi's nonzero order
                self._out.append((shape, rows * shape[1] + cols))

    def __call__(self, *args: npt.ArrayLike) -> list[FloatArray]:
        if len(args) != len(self._args):
            raise SRBMPCError(f"{self.fn.name()}: {len(args)} arguments, expected {len(self._args)}")
        for i, (a, x, shape) in enumerate(zip(self._args, args, self._in_shapes, strict=True)):
            x = np.asarray(x, dtype=float)
            if x.ndim == 1 and shape[1] == 1:
                x = x[:, None]
            if x.shape != shape:
                raise SRBMPCError(f"{self.fn.name()}: argument {i} has shape {x.shape}, expected {shape}")
            a[:] = np.ravel(x, order="F")
        self._eval()
        out: list[FloatArray] = []
        for r, (shape, flat) in zip(self._res, self._out, strict=True):
            if flat is None:
                out.append(r.reshape(shape[1], shape[0]).T.copy())
            else:
                d = np.zeros(shape)
                d.reshape(-1)[flat] = r
                out.append(d)
        return out


def friction_rows(n_knots: int, mu: float) -> np.ndarray:
    """Pyramid rows (4 per foot per knot): +-f_x - mu f_z <= 0, +-f_y - mu f_z <= 0."""
    blk = np.array([[1.0, 0.0, -mu], [-1.0, 0.0, -mu], [0.0, 1.0, -mu], [0.0, -1.0, -mu]])
    nf = 4 * n_knots
    C = np.zeros((4 * nf, 3 * nf))
    for j in range(nf):
        C[4 * j : 4 * j + 4, 3 * j : 3 * j + 3] = blk
    return C


def force_bounds(cfg: SRBMPCConfig, contact: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Box bounds (N*12,) for the forces from the contact schedule (N, 4)."""
    c = np.repeat(np.asarray(contact, dtype=float), 3, axis=1).reshape(-1, 4, 3)
    lo = np.zeros_like(c)
    hi = np.zeros_like(c)
    lo[..., 0] = lo[..., 1] = -cfg.mu * cfg.f_max
    hi[..., 0] = hi[..., 1] = cfg.mu * cfg.f_max
    lo[..., 2] = cfg.f_min
    hi[..., 2] = cfg.f_max
    return (lo * c).reshape(-1), (hi * c).reshape(-1)


def gravity_share(params: SRBParams, contact: np.ndarray) -> np.ndarray:
    """Reference forces (N, 12): m g split evenly over the stance feet of each knot."""
    contact = np.asarray(contact, dtype=float)
    n = np.maximum(contact.sum(axis=1, keepdims=True), 1.0)
    u = np.zeros((contact.shape[0], 4, 3))
    u[..., 2] = params.mass * params.gravity * contact / n
    return u.reshape(contact.shape[0], 12)


def _check_inputs(
    cfg: SRBMPCConfig, x0: npt.ArrayLike, x_ref: npt.ArrayLike, contact: npt.ArrayLike, feet: npt.ArrayLike
) -> tuple[FloatArray, FloatArray, npt.NDArray[Any], FloatArray]:
    """The inputs as arrays of the horizon's shapes; raises SRBMPCError naming a bad one."""
    n = cfg.horizon
    x0 = np.asarray(x0, dtype=float).reshape(-1)
    x_ref = np.asarray(x_ref, dtype=float)
    contact = np.asarray(contact)
    feet = np.asarray(feet, dtype=float)
    for name, a, shape in (
        ("x0", x0, (NX,)),
        ("x_ref", x_ref, (n, NX)),
        ("contact", contact, (n, 4)),
        ("feet", feet, (n, 12)),
    ):
        if a.shape != shape:
            raise SRBMPCError(f"{name}: shape {a.shape}, expected {shape}")
        if not np.all(np.isfinite(a)):
            raise SRBMPCError(f"{name}: not finite (NaN or inf at {np.argwhere(~np.isfinite(a))[0].tolist()})")
    return x0, x_ref, contact, feet


class SRBNMPC:
    """The SRB NMPC: build (``build_qp``) then solve (``solve``), warm-started across calls."""

    def __init__(self, cfg: SRBMPCConfig | None = None, params: SRBParams | None = None):
        self.cfg = cfg or SRBMPCConfig()
        self.params = params or SRBParams()
        n = self.cfg.horizon
        step = srb_step_function(self.params, self.cfg.dt)
        x = ca.SX.sym("x", NX)
        u = ca.SX.sym("u", NU)
        r = ca.SX.sym("r", 12)
        xn = step(x, u, r)
        lin = ca.Function("lin", [x, u, r], [xn, ca.jacobian(xn, x), ca.jacobian(xn, u)])
        # rollout of U from x0 (mapaccum), then Jacobians along it (map): one CasADi call
        roll = step.mapaccum("roll", n)
        x0s = ca.MX.sym("x0", NX)
        us = ca.MX.sym("U", NU, n)
        rs = ca.MX.sym("R", 12, n)
        xs = roll(x0s, us, rs)
        xprev = ca.horzcat(x0s, xs[:, : n - 1])
        _, a_all, b_all = lin.map(n)(xprev, us, rs)
        self._roll_lin = ca.Function("roll_lin", [x0s, us, rs], [xs, a_all, b_all]).expand()
        if self.cfg.codegen:
            self._roll_lin = compiled(self._roll_lin)
        self._roll = ca.Function("roll", [x0s, us, rs], [xs]).expand()
        self.step_fn = step
        xk = ca.MX.sym("Xk", NX, n)
        fn_k, a_k, b_k = lin.map(n)(xk, us, rs)
        self._lin_at = ca.Function("lin_at", [xk, us, rs], [fn_k, a_k, b_k]).expand()
        if self.cfg.codegen:
            self._lin_at = compiled(self._lin_at)
            self._roll = compiled(self._roll)
        # called on numpy buffers (bit for bit the DM call, without its conversions)
        self._roll_lin_np = NumpyFunction(self._roll_lin)
        self._lin_at_np = NumpyFunction(self._lin_at)
        self._roll_np = NumpyFunction(self._roll)
        self._q = np.tile(np.asarray(self.cfg.q_weights, dtype=float), n)
        self._C = friction_rows(n, self.cfg.mu)
        self._u_warm: np.ndarray | None = None
        self._x_warm: np.ndarray | None = None
        self._warm_contact: np.ndarray | None = None

    def reset(self) -> None:
        self._u_warm = None

    def _warm_forces(self, contact: np.ndarray) -> np.ndarray:
        ref = gravity_share(self.params, contact)
        if self._u_warm is None:
            return ref
        u = np.vstack([self._u_warm[1:], self._u_warm[-1:]])
        # legs whose contact flag differs from the warm start's get the gravity share
        c = np.asarray(contact, dtype=bool)
        wc = self._warm_contact
        assert wc is not None  # set with _u_warm
        prev = np.vstack([wc[1:], wc[-1:]]).astype(bool)
        mask = np.repeat(c != prev, 3, axis=1)
        u[mask] = ref[mask]
        return u

    def build_qp(
        self,
        x0: npt.ArrayLike,
        x_ref: npt.ArrayLike,
        contact: npt.ArrayLike,
        feet: npt.ArrayLike,
        u_bar: npt.ArrayLike | None = None,
        about_reference: bool = False,
        x_lin: npt.ArrayLike | None = None,
    ) -> CondensedQP:
        """Linearise the NLP along the rollout of u_bar (default: shifted warm start) and condense.

        Swing-foot forces are fixed at zero by eliminating them: the QP variables are the
        stance forces only (``CondensedQP.active`` indexes them in the flat (N*12,) force vector).
        """
        x0, x_ref, contact, feet = _check_inputs(self.cfg, x0, x_ref, contact, feet)
        n = self.cfg.horizon
        if u_bar is None:
            u_bar = self._warm_forces(contact)
        u_bar = np.array(u_bar, dtype=float)
        cmask = np.repeat(np.asarray(contact, dtype=bool), 3, axis=1)
        u_bar[~cmask] = 0.0
        if about_reference or x_lin is not None:
            # linearise at given points (x0, then the reference or the shifted previous states) instead of
            # a rollout: a tumbling open-loop rollout cannot spoil the Jacobians; the free response d
            # of the affine model carries the defects
            if x_lin is None:
                x_lin = np.vstack([x0[None, :], x_ref[:-1]])
            else:
                x_lin = np.vstack([x0[None, :], np.asarray(x_lin, dtype=float)[1:n]])
            fn_k, a_all, b_all = self._lin_at_np(x_lin.T, u_bar.T, feet.T)
            d = np.empty((n, NX))
            prev = x0
            for k in range(n):
                A = a_all[:, k * NX : (k + 1) * NX]
                B = b_all[:, k * NU : (k + 1) * NU]
                prev = fn_k[:, k] + A @ (prev - x_lin[k]) - B @ u_bar[k]
                d[k] = prev
            xs = d  # X = G U + d: the response to U = 0 of the affine model
            u_off = np.zeros_like(u_bar)
        else:
            xs, a_all, b_all = self._roll_lin_np(x0, u_bar.T, feet.T)
            xs = xs.T  # (N, 12): x_1..x_N
            u_off = u_bar
        active = np.flatnonzero(cmask.reshape(-1))
        G = np.zeros((NX * n, NU * n))
        G[0:NX, 0:NU] = b_all[:, 0:NU]
        for k in range(1, n):
            G[k * NX : (k + 1) * NX, : k * NU] = a_all[:, k * NX : (k + 1) * NX] @ G[(k - 1) * NX : k * NX, : k * NU]
            G[k * NX : (k + 1) * NX, k * NU : (k + 1) * NU] = b_all[:, k * NU : (k + 1) * NU]
        Ga = G[:, active]
        q = self._q
        rw = self.cfg.r_weight
        u_ref = gravity_share(self.params, contact).reshape(-1)[active]
        e = (xs - x_ref).reshape(-1) - Ga @ u_off.reshape(-1)[active]  # X - Xref = Ga Ua + e
        GtQ = Ga.T * q
        H = 2.0 * (GtQ @ Ga) + 2.0 * rw * np.eye(active.size)
        g = 2.0 * (GtQ @ e) - 2.0 * rw * u_ref
        lb, ub = force_bounds(self.cfg, contact)
        feet_active = active[2::3] // 3  # one pyramid per active foot-knot
        C = self._C[(4 * feet_active[:, None] + np.arange(4)).reshape(-1)][:, active]
        x_bar = np.vstack([x0[None, :], xs])
        return CondensedQP(
            H=H,
            g=g,
            C=C,
            l=np.full(C.shape[0], -1e20),
            u=np.zeros(C.shape[0]),
            lb=lb[active],
            ub=ub[active],
            x_bar=x_bar,
            u_bar=u_bar,
            G=Ga,
            active=active,
        )

    def _solve_qp(self, qp: CondensedQP) -> tuple[np.ndarray, bool, int]:
        nv = qp.H.shape[0]
        solver = proxqp.dense.QP(nv, 0, qp.C.shape[0], True)
        solver.settings.eps_abs = self.cfg.qp_eps
        solver.settings.eps_rel = 0.0
        solver.settings.max_iter = 1000
        solver.settings.verbose = False
        solver.init(aligned(qp.H), aligned(qp.g), None, None, *(aligned(a) for a in (qp.C, qp.l, qp.u, qp.lb, qp.ub)))
        solver.settings.initial_guess = proxqp.InitialGuess.WARM_START
        solver.solve(aligned(np.clip(qp.u_bar.reshape(-1)[qp.active], qp.lb, qp.ub)), None, None)
        res = solver.results
        ok = res.info.status == proxqp.QPSolverOutput.PROXQP_SOLVED
        u = np.zeros(qp.u_bar.size)
        u[qp.active] = np.array(res.x)
        return u, bool(ok), int(res.info.iter)

    def solve(
        self, x0: npt.ArrayLike, x_ref: npt.ArrayLike, contact: npt.ArrayLike, feet: npt.ArrayLike
    ) -> SRBSolution:
        """Run ``sqp_iters`` SQP iterations from the warm start; returns the rolled-out plan.

        x0 (12,) measured SRB state, x_ref (N, 12) reference at knots 1..N, contact (N, 4) stance
        flags, feet (N, 12) lever-arm foot positions [m] (see srb_model for the layouts)."""
        t0 = time.perf_counter()
        n = self.cfg.horizon
        contact = np.asarray(contact)
        u_bar = None
        ok = True
        iters = 0
        for it_sqp in range(self.cfg.sqp_iters):
            cold = it_sqp == 0 and self._u_warm is None  # no warm start: linearise about the reference
            x_lin = None
            if not cold and self.cfg.linearize == "shifted":
                x_lin = self._x_warm if it_sqp == 0 else None
            qp = self.build_qp(x0, x_ref, contact, feet, u_bar, about_reference=cold, x_lin=x_lin)
            u, ok_i, it = self._solve_qp(qp)
            iters += it
            if not ok_i and it_sqp == 0 and not cold:
                # retry once linearised about the reference (a bad warm start can spoil the linearisation)
                qp = self.build_qp(x0, x_ref, contact, feet, gravity_share(self.params, contact), about_reference=True)
                u, ok_i, it = self._solve_qp(qp)
                iters += it
            ok = ok and ok_i and bool(np.all(np.isfinite(u)))
            if not ok:
                break
            u_bar = u.reshape(n, NU)
        if not ok or u_bar is None:
            self._u_warm = None
            return SRBSolution(
                x=qp.x_bar,
                u=qp.u_bar,
                found=False,
                status="qp_failed",
                iterations=iters,
                solve_ms=1e3 * (time.perf_counter() - t0),
            )
        xs = self._roll_np(np.asarray(x0, dtype=float), u_bar.T, np.asarray(feet, dtype=float).T)[0].T
        x_traj = np.vstack([np.asarray(x0, dtype=float)[None, :], xs])
        self._u_warm = u_bar.copy()
        self._x_warm = np.vstack([x_traj[2:], x_traj[-1:]])  # states shifted by one knot, (N, 12)
        self._warm_contact = np.asarray(contact).copy()
        cost = self.cost(x_traj, u_bar, x_ref, contact)
        return SRBSolution(
            x=x_traj,
            u=u_bar,
            found=True,
            status="solved",
            iterations=iters,
            solve_ms=1e3 * (time.perf_counter() - t0),
            cost=cost,
        )

    def cost(self, x_traj: npt.ArrayLike, u: npt.ArrayLike, x_ref: npt.ArrayLike, contact: npt.ArrayLike) -> float:
        """NLP objective of a trajectory (for comparing solvers)."""
        e = (np.asarray(x_traj)[1:] - x_ref).reshape(-1)
        du = (np.asarray(u) - gravity_share(self.params, np.asarray(contact))).reshape(-1)
        return float(e @ (self._q * e) + self.cfg.r_weight * du @ du)


class IpoptSRB:
    """Baseline: the same NLP (multiple shooting, same dynamics, cost, constraints) through IPOPT."""

    def __init__(self, cfg: SRBMPCConfig | None = None, params: SRBParams | None = None, max_iter: int = 100):
        self.cfg = cfg or SRBMPCConfig()
        self.params = params or SRBParams()
        n = self.cfg.horizon
        step = srb_step_function(self.params, self.cfg.dt)
        X = ca.MX.sym("X", NX, n)
        U = ca.MX.sym("U", NU, n)
        P = ca.MX.sym("P", NX + NX * n + 12 * n + NU * n)  # x0, xref, feet, uref
        x0 = P[:NX]
        xr = ca.reshape(P[NX : NX + NX * n], NX, n)
        rr = ca.reshape(P[NX + NX * n : NX + NX * n + 12 * n], 12, n)
        ur = ca.reshape(P[NX + NX * n + 12 * n :], NU, n)
        xprev = ca.horzcat(x0, X[:, : n - 1])
        xnext = step.map(n)(xprev, U, rr)
        q = ca.DM(np.asarray(self.cfg.q_weights))
        e = X - xr
        du = U - ur
        J = ca.sum2(ca.sum1((q @ ca.DM.ones(1, n)) * e * e)) + self.cfg.r_weight * ca.sumsqr(du)
        mu = self.cfg.mu
        fr = []
        for i in range(4):
            fx, fy, fz = U[3 * i, :], U[3 * i + 1, :], U[3 * i + 2, :]
            fr += [fx - mu * fz, -fx - mu * fz, fy - mu * fz, -fy - mu * fz]
        g = ca.vertcat(ca.vec(xnext - X), ca.vec(ca.vertcat(*fr)))
        self._n_dyn = NX * n
        self._n_fr = 16 * n
        w = ca.vertcat(ca.vec(X), ca.vec(U))
        opts: dict[str, Any] = {
            "ipopt.print_level": 0,
            "print_time": False,
            "ipopt.max_iter": max_iter,
            "ipopt.tol": 1e-6,
            "ipopt.sb": "yes",
            "ipopt.warm_start_init_point": "yes",
        }
        nlp: dict[str, Any] = {"x": w, "p": P, "f": J, "g": g}
        self._solver = ca.nlpsol("srb_ipopt", "ipopt", nlp, opts)
        self._w_warm: np.ndarray | None = None

    def solve(
        self, x0: npt.ArrayLike, x_ref: npt.ArrayLike, contact: npt.ArrayLike, feet: npt.ArrayLike
    ) -> SRBSolution:
        """The same NLP to IPOPT's convergence, warm-started from its own previous solution."""
        x0, x_ref, contact, feet = _check_inputs(self.cfg, x0, x_ref, contact, feet)
        n = self.cfg.horizon
        t0 = time.perf_counter()
        u_ref = gravity_share(self.params, contact)
        p = np.concatenate([x0, x_ref.reshape(-1), feet.reshape(-1), u_ref.reshape(-1)])
        lb_u, ub_u = force_bounds(self.cfg, contact)
        lbw = np.concatenate([np.full(NX * n, -np.inf), lb_u.reshape(n, NU).reshape(-1)])
        ubw = np.concatenate([np.full(NX * n, np.inf), ub_u.reshape(n, NU).reshape(-1)])
        # X, U are stored column-major (NX x n): vec(X) stacks knots, same as reshape(-1) of (n, NX)
        if self._w_warm is None:
            w0 = np.concatenate([np.tile(x0, n), u_ref.reshape(-1)])
        else:
            w0 = self._w_warm
        w0 = np.clip(w0, lbw, ubw)
        lbg = np.concatenate([np.zeros(self._n_dyn), np.full(self._n_fr, -np.inf)])
        ubg = np.zeros(self._n_dyn + self._n_fr)
        sol = self._solver(x0=w0, p=p, lbx=lbw, ubx=ubw, lbg=lbg, ubg=ubg)
        stats = self._solver.stats()
        w = np.asarray(sol["x"]).reshape(-1)
        self._w_warm = w
        X = w[: NX * n].reshape(n, NX)
        U = w[NX * n :].reshape(n, NU)
        return SRBSolution(
            x=np.vstack([x0[None, :], X]),
            u=U,
            found=bool(stats["success"]),
            status=str(stats["return_status"]),
            iterations=int(stats["iter_count"]),
            solve_ms=1e3 * (time.perf_counter() - t0),
            cost=float(sol["f"]),
        )
