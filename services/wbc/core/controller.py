"""Whole-body controller: SRB plan + measured state -> Go2 LowCmd content (tau_ff + joint PD targets).

Passive: ``WholeBodyController.compute(t, q, v, plan) -> JointCommand``; no clocks, no I/O.
Per tick (500 Hz): read the plan at the current time, evaluate the same gait schedule as the
SRB NMPC (services/srb_mpc/core/gait.py), track swing feet along minimum-jerk trajectories
to Raibert footholds with velocity feedback, build and solve one whole-body QP
(services/wbc/core/qp.py). A failed QP never sends NaN: the previous torques decay and the
joints are held by a damped PD on the stand pose; every failure is counted.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from services.common.geometry import rpy_to_matrix
from services.srb_mpc.core import gait as G
from services.srb_mpc.core.plan import PlanData

from .command import BAD_STATE, NO_PLAN, JointCommand
from .dynamics import Go2Dynamics, RobotTerms
from .errors import WBCError
from .qp import ProxsuiteWBCSolver, Task, WBCProblem, build_wbc_qp

__all__ = ["QP_FORMS", "WBCConfig", "PlanSample", "WholeBodyController", "sample_plan"]

FloatArray = npt.NDArray[np.float64]
QP_FORMS = ("reduced", "full")


@dataclass(frozen=True)
class WBCConfig:
    """Task gains and weights, friction, fallback; defaults tuned for the Go2 trot at 500 Hz."""

    dt: float = 0.002  # control period [s]
    mu: float = 0.6
    f_min: float = 1.0  # [N]
    f_max: float = 250.0  # [N]
    kp_base_lin: tuple[float, float, float] = (60.0, 60.0, 150.0)  # [1/s^2]
    kd_base_lin: tuple[float, float, float] = (15.0, 15.0, 25.0)  # [1/s]
    kp_base_ang: tuple[float, float, float] = (250.0, 250.0, 300.0)
    kd_base_ang: tuple[float, float, float] = (25.0, 25.0, 35.0)
    kp_swing: float = 900.0
    kd_swing: float = 50.0
    w_base_lin: float = 20.0
    w_base_ang: float = 50.0
    w_swing: float = 100.0
    w_force: float = 1e-3
    w_qdd: float = 1e-4
    w_tau: float = 1e-5
    k_slip: float = 10.0  # stance-foot velocity damping in the no-slip equality [1/s]
    # joint PD sent with tau_ff (the Go2 law tau = kp (q_des - q) + kd (dq_des - dq) + tau_ff)
    kp_stance: float = 0.0
    kd_stance: float = 1.0
    kp_swing_joint: float = 20.0
    kd_swing_joint: float = 1.0
    # fallback after a failed QP
    fail_decay: float = 0.9  # previous torques scaled by this per failed tick
    fail_kp: float = 40.0
    fail_kd: float = 3.0
    # a plan is followed while its knot 0 is at most this old (and never past its own horizon); older: the
    # fallback stand hold. The SRB plan is a trajectory over its horizon (16 x 25 ms = 0.4 s by default): a
    # starved SRB NMPC (real time on a small computer) releasing every 0.1-0.3 s is still tracked.
    plan_timeout: float = 0.3  # [s]
    touchdown_depth: float = 0.005  # swing target below the ground contact height [m]
    # the QP's form (services/wbc/core/qp.py): "reduced", the torques eliminated through the joint rows
    # of the dynamics (x = (qdd, f)); "full", the torques as variables (x = (qdd, f, tau)), the form before
    qp_form: str = "reduced"

    def __post_init__(self) -> None:
        if self.qp_form not in QP_FORMS:
            raise WBCError.choice("qp_form", self.qp_form, QP_FORMS)


@dataclass
class PlanSample:
    """The plan read at one instant."""

    base_pos: FloatArray  # (3,) [m]
    base_rpy: FloatArray  # (3,) [rad]
    base_vel: FloatArray  # (3,) [m/s]
    base_omega: FloatArray  # (3,) [rad/s]
    grf: FloatArray  # (4, 3) [N]
    contact: npt.NDArray[np.bool_]  # (4,)
    swing_s: FloatArray  # (4,) swing progress
    time_to_td: FloatArray  # (4,) [s]
    gait: G.GaitState


def sample_plan(plan: PlanData, t: float) -> PlanSample:
    """Linear interpolation of the base trajectory at t [s]; forces held per knot; the gait evaluated exactly."""
    tau = max(0.0, t - plan.t0)
    n = plan.grf.shape[0]
    s = min(tau / plan.dt, float(n))
    k = min(int(s), n - 1)
    a = min(s - k, 1.0)

    def lerp(x: FloatArray) -> FloatArray:
        y: FloatArray = (1.0 - a) * x[k] + a * x[k + 1]
        return y

    gc, gs = plan.gait_cfg, plan.gait
    ph = (gs.phase + tau / gc.period) % 1.0
    lp = (ph + np.asarray(gc.offsets)) % 1.0  # per-leg phase
    if gs.mode == "walk":  # the common case, vectorised (same result as G.contact_at / G.swing_progress)
        contact = lp < gc.duty
        swing_s = np.where(contact, 0.0, np.clip((lp - gc.duty) / (1.0 - gc.duty), 0.0, 1.0))
    else:
        contact = G.contact_at(gc, gs, tau)
        swing_s = G.swing_progress(gc, gs, tau)
    ttd = np.where(contact, 0.0, (1.0 - lp) * gc.period)
    return PlanSample(
        base_pos=lerp(plan.base_pos),
        base_rpy=lerp(plan.base_rpy),
        base_vel=lerp(plan.base_vel),
        base_omega=lerp(plan.base_omega),
        grf=plan.grf[k].reshape(4, 3).copy(),
        contact=contact,
        swing_s=swing_s,
        time_to_td=ttd,
        gait=gs,
    )


class WholeBodyController:
    """Plan tracking by one QP per tick; keeps swing lift-off points and the fallback state."""

    def __init__(
        self,
        model: Any,
        foot_frames: Sequence[str],
        cfg: WBCConfig | None = None,
        hip_offsets: Sequence[tuple[float, float]] | None = None,
        mass: float | None = None,
    ):
        """``model``: a ``pinocchio.Model`` of the Go2 (free flyer); ``foot_frames`` FR FL RR RL;
        ``hip_offsets``: hip (x, y) [m] in the base frame (default: the Go2's); ``mass`` [kg] (default: the model's)."""
        self.cfg = cfg or WBCConfig()
        self.dyn = Go2Dynamics(model, tuple(foot_frames))
        self.solver = ProxsuiteWBCSolver()
        self.mass = float(mass if mass is not None else sum(i.mass for i in model.inertias))
        self.hips = np.array(
            [
                [hx, hy, 0.0]
                for hx, hy in (hip_offsets or ((0.1934, -0.142), (0.1934, 0.142), (-0.1934, -0.142), (-0.1934, 0.142)))
            ]
        )
        self.stand_q = np.tile([0.0, 0.9, -1.8], 4)
        self.failures = 0  # failed QPs and bad states
        self.no_plan_ticks = 0  # ticks held without a plan, or with one too old to follow
        self.stale_plan_ticks = 0  # ... of which a plan was there but too old (see ``plan_usable``)
        self.last_plan_age = float("nan")  # age of the plan at the last tick [s] (nan: none)
        self._fail_streak = 0
        self._prev_tau = np.zeros(12)
        self._prev_contact = np.ones(4, dtype=bool)
        self._liftoff = np.zeros((4, 3))
        self._touchdown = np.zeros((4, 3))
        self.last_problem: WBCProblem | None = None
        self.last_terms: RobotTerms | None = None

    def _swing_targets(self, ps: PlanSample, terms: RobotTerms, plan: PlanData) -> dict[int, G.SwingSample]:
        gc = plan.gait_cfg
        out: dict[int, G.SwingSample] = {}
        yaw = ps.base_rpy[2]
        Rz = rpy_to_matrix(np.array([0.0, 0.0, yaw]))
        v_meas = terms.base_vel[0:3]
        cmd_xy = Rz[:2, :2] @ np.array([plan.cmd_v, 0.0])
        cmd_xyz = np.concatenate([cmd_xy, [0.0]])
        for i in range(4):
            if ps.contact[i]:
                continue
            if self._prev_contact[i]:
                self._liftoff[i] = terms.foot_pos[i]
            # hip at touchdown, predicted along the commanded motion
            ttd = ps.time_to_td[i]
            yaw_td = yaw + plan.cmd_omega * ttd
            R_td = rpy_to_matrix(np.array([0.0, 0.0, yaw_td]))
            hip_td = terms.base_pos + cmd_xyz * ttd + R_td @ self.hips[i]
            if ps.swing_s[i] < 0.85:
                self._touchdown[i] = G.raibert_foothold(
                    gc, hip_td[:2], v_meas[:2], cmd_xy, plan.cmd_omega, plan.height_ref
                )
                self._touchdown[i][2] = gc.ground_z - self.cfg.touchdown_depth
            out[i] = G.swing_sample(self._liftoff[i], self._touchdown[i], gc.swing_height, ps.swing_s[i], gc.swing_time)
        return out

    def plan_usable(self, plan: PlanData, t: float) -> bool:
        """True if the plan may be followed at stack time t [s]: its knot 0 at most ``plan_timeout`` old and t
        inside its horizon (past it ``sample_plan`` would hold the last knot)."""
        age = t - plan.t0
        return bool(age <= min(self.cfg.plan_timeout, plan.dt * plan.grf.shape[0]) + 1e-9)

    def compute(self, t: float, q: FloatArray, v: FloatArray, plan: PlanData | None) -> JointCommand:
        """One tick at stack time t [s]. q, v in Pinocchio convention (19,), (18,). ``plan`` None, or too old
        to follow (:meth:`plan_usable`): hold the stand (the fallback, status :data:`NO_PLAN`)."""
        cfg = self.cfg
        self.last_plan_age = float("nan") if plan is None else t - plan.t0
        if plan is not None and not self.plan_usable(plan, t):
            self.stale_plan_ticks += 1
            plan = None
        if plan is None or not (np.all(np.isfinite(q)) and np.all(np.isfinite(v))):
            return self._fallback(NO_PLAN if plan is None else BAD_STATE)
        terms = self.dyn.terms(q, v)
        self.last_terms = terms
        ps = sample_plan(plan, t)
        # base tasks (world axes): feed-forward from the SRB forces plus PD on the plan
        R = terms.base_rot
        R_ref = rpy_to_matrix(ps.base_rpy)
        e_rot = pin.log3(R_ref @ R.T)
        a_lin = (
            ps.grf.sum(axis=0) / self.mass
            + np.array([0.0, 0.0, -9.81])
            + np.asarray(cfg.kp_base_lin) * (ps.base_pos - terms.base_pos)
            + np.asarray(cfg.kd_base_lin) * (ps.base_vel - terms.base_vel[0:3])
        )
        a_ang = np.asarray(cfg.kp_base_ang) * e_rot + np.asarray(cfg.kd_base_ang) * (
            ps.base_omega - terms.base_vel[3:6]
        )
        tasks = [
            Task(terms.J_base[0:3], a_lin - terms.drift_base[0:3], cfg.w_base_lin),
            Task(terms.J_base[3:6], a_ang - terms.drift_base[3:6], cfg.w_base_ang),
        ]
        swing = self._swing_targets(ps, terms, plan)
        for i, sw in swing.items():
            a_sw = sw.acc + cfg.kp_swing * (sw.pos - terms.foot_pos[i]) + cfg.kd_swing * (sw.vel - terms.foot_vel[i])
            tasks.append(Task(terms.J_feet[3 * i : 3 * i + 3], a_sw - terms.drift_feet[3 * i : 3 * i + 3], cfg.w_swing))
        contact = ps.contact.copy()
        f_ref = ps.grf.copy()
        nc = int(contact.sum())
        for i in range(4):  # a stance foot the SRB plan had in swing at this knot: share the weight
            if contact[i] and f_ref[i, 2] <= 0.0:
                f_ref[i] = np.array([0.0, 0.0, self.mass * 9.81 / max(nc, 1)])
        prob = build_wbc_qp(
            terms.M,
            terms.h,
            terms.J_feet,
            terms.drift_feet,
            terms.foot_vel,
            contact,
            tasks,
            f_ref,
            self.dyn.tau_limit,
            mu=cfg.mu,
            f_min=cfg.f_min,
            f_max=cfg.f_max,
            w_force=cfg.w_force,
            w_qdd=cfg.w_qdd,
            w_tau=cfg.w_tau,
            k_slip=cfg.k_slip,
            eliminate_tau=cfg.qp_form == "reduced",
        )
        self.last_problem = prob
        res = self.solver.solve(prob)
        self._prev_contact = contact
        if not res.found:
            return self._fallback(res.status, res.iterations, res.solve_ms)
        qdd, f, tau = prob.split(res.x)
        self._prev_tau = tau.copy()
        self._fail_streak = 0
        qj, dqj = q[7:], v[6:]
        dq_des = dqj + qdd[6:] * cfg.dt
        q_des = qj + dqj * cfg.dt + 0.5 * qdd[6:] * cfg.dt**2
        kp = np.full(12, cfg.kp_stance)
        kd = np.full(12, cfg.kd_stance)
        self._swing_joint_targets(swing, terms, qj, q_des)
        for i in swing:
            j = slice(3 * i, 3 * i + 3)
            kp[j] = cfg.kp_swing_joint
            kd[j] = cfg.kd_swing_joint
        return JointCommand(
            q=q_des,
            dq=dq_des,
            kp=kp,
            kd=kd,
            tau=tau,
            found=True,
            status=res.status,
            iterations=res.iterations,
            solve_ms=res.solve_ms,
            contact=tuple(bool(c) for c in contact),
            forces=f,
        )

    @staticmethod
    def _swing_joint_targets(
        swing: dict[int, G.SwingSample], terms: RobotTerms, qj: FloatArray, q_des: FloatArray
    ) -> None:
        """A swing leg's joints one Newton step towards its swing target (its 3x3 foot Jacobian), into
        ``q_des``; a leg whose Jacobian is singular keeps its ``q_des``."""
        for i, sw in swing.items():
            j = slice(3 * i, 3 * i + 3)
            try:
                q_des[j] = qj[j] + np.linalg.solve(terms.J_feet[j, 6 + 3 * i : 9 + 3 * i], sw.pos - terms.foot_pos[i])
            except np.linalg.LinAlgError:
                pass

    def _fallback(self, status: str, iterations: int = 0, solve_ms: float = 0.0) -> JointCommand:
        """Previous torques decayed, joints damped towards the stand pose; never NaN."""
        cfg = self.cfg
        if status == NO_PLAN:
            self.no_plan_ticks += 1
        else:
            self.failures += 1
        self._fail_streak += 1
        self._prev_tau = cfg.fail_decay * self._prev_tau
        q_des = self.stand_q.copy()
        return JointCommand(
            q=q_des,
            dq=np.zeros(12),
            kp=np.full(12, cfg.fail_kp),
            kd=np.full(12, cfg.fail_kd),
            tau=self._prev_tau.copy(),
            found=False,
            status=status,
            iterations=iterations,
            solve_ms=solve_ms,
        )
