"""In-process closed loop: the sim bridge's SimCore (MuJoCo Go2, the Go2 joint law, estimator
noise) + SRB NMPC (60 Hz) + WBC (500 Hz) on the stack's 2 ms tick schedule.

Same timing as the lockstep runtime (logical execution time): the SRB planner released at tick
k reads the state of tick k and its plan becomes visible at its next release; the WBC released
at tick k reads the state of tick k and its command is applied from tick k+1 (one-tick
deadline). Between ticks SimCore evaluates the Go2 joint law tau = kp (q_des - q) + kd (dq_des - dq)
+ tau_ff at every physics step (1 ms), as on the robot, clipped to the torque limits. The
controllers see the bridge's published (noisy) ``low_state`` / ``base_state``; the figures use
``sim/truth``.

Used by tests/wbc, bench/eval_loco.py (``--inprocess``) and bench/wbc.py / bench/srb.py
(to record realistic problem instances).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import mujoco
import numpy as np

from services.common.geometry import quat_to_matrix, quat_to_rpy
from services.go2_model import home_q_pin, load_params, load_pinocchio_model
from services.srb_mpc.core.plan_msg import plan_from_msg, plan_to_msg
from services.srb_mpc.core.planner import BaseEstimate, PlannerConfig, SRBPlanner
from services.srb_mpc.core.srb_model import srb_params_from_pinocchio
from shared_msgs import Header, LocoPlan, LowCmd, decode, encode

from .core.controller import JointCommand, WBCConfig, WholeBodyController
from .core.state import foot_positions, pin_state, to_low_cmd
from .threads import single_thread_blas

__all__ = ["LoopConfig", "LoopResult", "ClosedLoop", "hip_offsets_from_params", "make_planner", "make_wbc"]

TICK = 0.002


def hip_offsets_from_params() -> tuple[tuple[float, float], ...]:
    """Hip (x, y) in the base frame incl. the thigh's lateral offset, FR FL RR RL, from go2_model."""
    p = load_params()
    out = []
    for leg in p.legs:
        out.append((leg.hip.pos[0], leg.hip.pos[1] + leg.thigh.pos[1]))
    return tuple(out)


def make_planner(cfg: PlannerConfig | None = None) -> SRBPlanner:
    """SRB planner with mass, composite inertia and CoM offset of the go2_model at its stand."""
    from dataclasses import replace

    model, _ = load_pinocchio_model()
    cfg = cfg or PlannerConfig()
    params, c_b = srb_params_from_pinocchio(model, home_q_pin(cfg.height))
    cfg = replace(cfg, hip_offsets=hip_offsets_from_params(), com_offset=tuple(float(x) for x in c_b))
    return SRBPlanner(cfg, params)


def make_wbc(cfg: WBCConfig | None = None) -> WholeBodyController:
    model, feet = load_pinocchio_model()
    return WholeBodyController(model, feet, cfg, hip_offsets=hip_offsets_from_params())


@dataclass
class LoopConfig:
    """One in-process run."""

    duration: float = 10.0  # [s] stack time
    v: float = 0.0  # commanded forward speed [m/s] (after ``cmd_start``)
    omega: float = 0.0  # commanded yaw rate [rad/s]
    cmd_start: float = 1.5  # command applied from this time on [s] (stand-up before)
    schedule: list[tuple[float, float, float]] = field(default_factory=list)  # (t, v, omega) step changes
    push_force: float = 0.0  # lateral push on the base [N] (+y of the base)
    push_time: float = 5.0  # [s]
    push_duration: float = 0.1  # [s]
    settle: float = 2.0  # velocity errors are measured from this long after each command change [s]
    fall_height: float = 0.15  # base below this = fell [m]
    fall_tilt: float = 1.0  # |roll| or |pitch| above this = fell [rad]


@dataclass
class LoopResult:
    fell: bool
    fall_time: float | None
    t: np.ndarray
    v_body: np.ndarray  # forward speed in the heading frame
    omega: np.ndarray  # yaw rate (world z)
    cmd_v: np.ndarray
    cmd_omega: np.ndarray
    height: np.ndarray
    steady: np.ndarray  # bool mask: samples in steady state
    wbc_failures: int
    srb_failures: int
    wbc_ms: list[float]
    srb_ms: list[float]
    min_swing_clearance: float = float("nan")

    def metrics(self, window: float = 0.4) -> dict:
        """Steady-state figures. ``v_rms_error`` / ``omega_rms_error`` use the velocities averaged over
        one gait cycle (``window`` [s], a centred moving average) so the in-cycle trot oscillation
        is not counted as tracking error; the ``*_raw`` keys use the instantaneous velocities."""
        k = max(1, int(round(window / TICK)))
        m = self.steady.copy()
        m[: k // 2] = False
        m[-(k // 2) :] = False  # the centred average is cut at the ends
        if not np.any(m):
            m = np.ones_like(self.t, dtype=bool)
        ker = np.ones(k) / k
        v_avg = np.convolve(self.v_body, ker, mode="same")
        w_avg = np.convolve(self.omega, ker, mode="same")
        segments = []
        cmd = np.stack([self.cmd_v, self.cmd_omega], axis=1)
        change = np.flatnonzero(np.any(np.diff(cmd, axis=0) != 0, axis=1)) + 1
        for c in change:  # the centred average must not reach across a command change
            m[max(0, c - k // 2) : c] = False
        for a, b in zip(np.concatenate([[0], change]), np.concatenate([change, [len(self.t)]])):
            seg = m[a:b]
            if not np.any(seg):
                continue
            idx = np.arange(a, b)[seg]
            segments.append(
                {
                    "t_start": float(self.t[a]),
                    "cmd_v": float(self.cmd_v[a]),
                    "cmd_omega": float(self.cmd_omega[a]),
                    "mean_v": float(np.mean(self.v_body[idx])),
                    "mean_omega": float(np.mean(self.omega[idx])),
                    "v_rms_error": float(np.sqrt(np.mean((v_avg[idx] - self.cmd_v[idx]) ** 2))),
                    "omega_rms_error": float(np.sqrt(np.mean((w_avg[idx] - self.cmd_omega[idx]) ** 2))),
                }
            )
        ev = v_avg[m] - self.cmd_v[m]
        ew = w_avg[m] - self.cmd_omega[m]
        ev_raw = self.v_body[m] - self.cmd_v[m]
        ew_raw = self.omega[m] - self.cmd_omega[m]
        return {
            "fell": bool(self.fell),
            "fall_time": self.fall_time,
            "mean_v": float(np.mean(self.v_body[m])),
            "mean_omega": float(np.mean(self.omega[m])),
            "v_rms_error": float(np.sqrt(np.mean(ev**2))),
            "omega_rms_error": float(np.sqrt(np.mean(ew**2))),
            "v_rms_error_raw": float(np.sqrt(np.mean(ev_raw**2))),
            "omega_rms_error_raw": float(np.sqrt(np.mean(ew_raw**2))),
            "steady_samples": int(np.sum(m)),
            "mean_height": float(np.mean(self.height[m])),
            "wbc_failures": int(self.wbc_failures),
            "srb_failures": int(self.srb_failures),
            "wbc_median_ms": float(np.median(self.wbc_ms)) if self.wbc_ms else 0.0,
            "srb_median_ms": float(np.median(self.srb_ms)) if self.srb_ms else 0.0,
            "duration": float(self.t[-1]) if self.t.size else 0.0,
            "segments": segments,
        }


class ClosedLoop:
    """SimCore (the sim bridge's pure core) + planner + WBC stepped tick by tick (see module docstring).

    Every plan and command goes through the wire codec (encode/decode), as between processes.
    """

    def __init__(
        self,
        planner_cfg: PlannerConfig | None = None,
        wbc_cfg: WBCConfig | None = None,
        sim_cfg=None,
        scenario=None,
        start_after: float = 0.5,
    ):
        """``start_after`` [s]: the stack sends nothing before this; the bridge holds its startup
        "stand" PD (kp 60, kd 5) and the robot sinks into the home crouch (~0.268 m)."""
        from services.sim_bridge.core import SimCfg, SimCore
        from services.sim_bridge.core.config import LidarCfg, LowLevelCfg

        single_thread_blas()
        self.start_after = float(start_after)
        self.sim_cfg = sim_cfg or SimCfg(lidar=LidarCfg(enabled=False), lowlevel=LowLevelCfg(startup="stand"))
        self.core = SimCore(scenario, self.sim_cfg)
        self.planner = make_planner(planner_cfg)
        self.wbc = make_wbc(wbc_cfg)
        self._fk_data = self.wbc.dyn.model.createData()
        self.base_id = mujoco.mj_name2id(self.core.m, mujoco.mjtObj.mjOBJ_BODY, "base")
        self.out = self.core._outputs()  # the state at tick 0, as the bridge publishes it
        self.plan_active = None
        self.plan_pending = None
        self.low_cmd = None  # the LowCmd visible to the bridge at the current tick
        self.last_cmd: JointCommand | None = None
        self.tick = 0
        self._next_srb = 0
        self._last_srb_t = 0.0
        self.srb_released = False

    def step(self, v: float, omega: float, push: np.ndarray | None = None) -> None:
        """One 2 ms tick: releases due at this tick compute from this tick's published state; then physics."""
        t = self.tick * TICK
        low, base = self.out.low_state, self.out.base_state
        q, vv = pin_state(low, base)
        self.srb_released = False
        if t < self.start_after - 1e-9:  # the stack is not up yet: the bridge holds its startup pose
            self.out = self.core.step(None)
            self.last_cmd = None
            self.tick += 1
            self._next_srb = int(math.ceil((t + TICK) * 60.0 - 1e-6))
            return
        if t >= self._next_srb * (1.0 / 60.0) - 1e-9:  # SRB release (60 Hz)
            if self.plan_pending is not None:
                self.plan_active = self.plan_pending  # the previous release's plan is visible now
            feet = foot_positions(self.wbc.dyn.model, self._fk_data, q, self.wbc.dyn.foot_ids)
            est = BaseEstimate(
                position=np.array(base.position),
                quat=np.array(base.quat),
                lin_vel=np.array(base.lin_vel),
                ang_vel=np.array(base.ang_vel),
            )
            dt = t - self._last_srb_t if self.plan_active is not None else 0.0
            plan = self.planner.step(t, est, feet, v, omega, dt)
            self.last_srb_ms = plan.solution.solve_ms
            msg = decode(encode(plan_to_msg(plan, self.planner.failures)), LocoPlan)
            self.plan_pending = plan_from_msg(msg, self.planner.cfg.gait)
            if self.plan_active is None:
                self.plan_active = self.plan_pending
            self._last_srb_t = t
            self._next_srb += 1
            self.srb_released = True
        cmd = self.wbc.compute(t, q, vv, self.plan_active)
        self.last_cmd = cmd
        lc = to_low_cmd(cmd)
        lc.header = Header(
            stamp_ns=int(round((t + TICK) * 1e9)), seq=self.tick, source="wbc"
        )  # as the runtime stamps it
        wire_cmd = decode(encode(lc), LowCmd)
        if push is not None:
            self.core.d.xfrc_applied[self.base_id, 0:3] = push
        self.out = self.core.step(self.low_cmd)  # physics k -> k+1 under the command visible at k
        self.core.d.xfrc_applied[self.base_id, :] = 0.0
        self.low_cmd = wire_cmd  # the WBC's output of release k is visible from tick k+1
        self.tick += 1

    def run(self, cfg: LoopConfig, progress=None) -> LoopResult:
        n = int(round(cfg.duration / TICK))
        sched = sorted([(cfg.cmd_start, cfg.v, cfg.omega)] + list(cfg.schedule))
        ts, vb, om, cv, co, hh, st = [], [], [], [], [], [], []
        wbc_ms, srb_ms = [], []
        fell, fall_t = False, None
        for k in range(n):
            t = k * TICK
            last_change, cur = 0.0, (0.0, 0.0)
            for ti, vi, wi in sched:
                if t >= ti - 1e-9:
                    last_change, cur = ti, (vi, wi)
            push = None
            if cfg.push_force and cfg.push_time <= t < cfg.push_time + cfg.push_duration:
                R = quat_to_matrix(self.core.d.qpos[3:7])
                push = R @ np.array([0.0, cfg.push_force, 0.0])
                push[2] = 0.0
            self.step(cur[0], cur[1], push)
            if self.last_cmd is not None and self.last_cmd.found:
                wbc_ms.append(self.last_cmd.solve_ms)
            if self.srb_released:
                srb_ms.append(self.last_srb_ms)
            tr = self.out.truth
            rpy = quat_to_rpy(np.asarray(tr.quat))
            yaw = rpy[2]
            v_fwd = math.cos(yaw) * tr.lin_vel[0] + math.sin(yaw) * tr.lin_vel[1]
            w_z = float((quat_to_matrix(np.asarray(tr.quat)) @ np.asarray(tr.ang_vel))[2])
            ts.append(t + TICK)
            vb.append(v_fwd)
            om.append(w_z)
            cv.append(cur[0] if t >= cfg.cmd_start else 0.0)
            co.append(cur[1] if t >= cfg.cmd_start else 0.0)
            hh.append(float(tr.position[2]))
            in_push = cfg.push_force and cfg.push_time <= t < cfg.push_time + cfg.push_duration + cfg.settle
            st.append(t >= max(cfg.cmd_start, last_change) + cfg.settle and not in_push)
            if tr.fell:
                fell, fall_t = True, t
                break
            if progress is not None and k % 2500 == 0:
                progress(t, float(tr.position[2]), v_fwd, w_z)
        return LoopResult(
            fell=fell,
            fall_time=fall_t,
            t=np.array(ts),
            v_body=np.array(vb),
            omega=np.array(om),
            cmd_v=np.array(cv),
            cmd_omega=np.array(co),
            height=np.array(hh),
            steady=np.array(st),
            wbc_failures=self.wbc.failures,
            srb_failures=self.planner.failures,
            wbc_ms=wbc_ms,
            srb_ms=srb_ms,
        )
