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
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np

from bench.loco_metrics import TICK, LoopResult
from services.common.geometry import quat_to_matrix, quat_to_rpy
from services.go2_model import foot_positions, pin_state
from services.runtime.threads import single_thread_blas
from services.sim_bridge.core import LidarCfg, LowLevelCfg, SimCfg, SimCore, TickOutputs
from services.srb_mpc.core.factory import make_planner
from services.srb_mpc.core.plan import PlanData
from services.srb_mpc.core.plan_msg import plan_from_msg, plan_to_msg
from services.srb_mpc.core.planner import BaseEstimate, PlannerConfig
from services.wbc.core.command import JointCommand, to_low_cmd
from services.wbc.core.controller import WBCConfig
from services.wbc.core.factory import make_wbc
from shared_msgs import BaseState, Header, LocoPlan, LowCmd, decode, encode

__all__ = ["LoopConfig", "LoopResult", "ClosedLoop", "BaseStateSource"]

BaseStateSource = Callable[[TickOutputs], BaseState]
"""Where the controllers' ``go2/base_state`` comes from (default: the bridge's own)."""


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


class ClosedLoop:
    """SimCore (the sim bridge's pure core) + planner + WBC stepped tick by tick (see module docstring).

    Every plan and command goes through the wire codec (encode/decode), as between processes.
    """

    def __init__(
        self,
        planner_cfg: PlannerConfig | None = None,
        wbc_cfg: WBCConfig | None = None,
        sim_cfg: SimCfg | None = None,
        scenario: Any = None,
        start_after: float = 0.5,
        base_state: BaseStateSource | None = None,
        srb_gap_s: tuple[float, float] | None = None,
        seed: int = 0,
        srb_latency_s: tuple[float, float] | None = None,
    ):
        """``start_after`` [s]: the stack sends nothing before this; the bridge holds its startup
        "stand" PD (kp 60, kd 5) and the robot sinks into the home crouch (~0.268 m).
        ``base_state``: replaces each tick's published base state (e.g. by an estimator's).
        ``srb_gap_s`` (lo, hi) [s]: a starved SRB NMPC, as in real time on a loaded computer: after each
        release it is silent for a time drawn uniformly from [lo, hi] (seeded by ``seed``) and releases again
        at the first 60 Hz slot after it. ``srb_latency_s`` (lo, hi) [s]: a starved release also finishes late:
        its plan (stamped with its release tick) becomes visible a time drawn from [lo, hi] after the release
        (default: at the next 60 Hz slot)."""
        single_thread_blas()
        self.start_after = float(start_after)
        self.sim_cfg = sim_cfg or SimCfg(lidar=LidarCfg(enabled=False), lowlevel=LowLevelCfg(startup="stand"))
        self.core = SimCore(scenario, self.sim_cfg)
        self.planner = make_planner(planner_cfg)
        self.wbc = make_wbc(wbc_cfg)
        self._fk_data = self.wbc.dyn.model.createData()
        self.base_id = mujoco.mj_name2id(self.core.m, mujoco.mjtObj.mjOBJ_BODY, "base")
        self._base_state = base_state
        self._srb_gap = srb_gap_s
        self._srb_latency = srb_latency_s
        self._rng = np.random.default_rng(seed)
        self.out = self._published(self.core.outputs())  # the state at tick 0, as the bridge publishes it
        self.plan_active: PlanData | None = None
        self.plan_pending: PlanData | None = None
        self.low_cmd: LowCmd | None = None  # the LowCmd visible to the bridge at the current tick
        self.last_cmd: JointCommand | None = None
        self.tick = 0
        self._next_srb = 0
        self._visible_slot = 0
        self._last_srb_t = 0.0
        self.srb_released = False
        self.last_srb_ms = 0.0

    def _published(self, out: TickOutputs) -> TickOutputs:
        if self._base_state is not None:
            out.base_state = self._base_state(out)
        return out

    def step(self, v: float, omega: float, push: np.ndarray | None = None) -> None:
        """One 2 ms tick: releases due at this tick compute from this tick's published state; then physics."""
        t = self.tick * TICK
        low, base = self.out.low_state, self.out.base_state
        q, vv = pin_state(low, base)
        self.srb_released = False
        if t < self.start_after - 1e-9:  # the stack is not up yet: the bridge holds its startup pose
            self.out = self._published(self.core.step(None))
            self.last_cmd = None
            self.tick += 1
            self._next_srb = int(math.ceil((t + TICK) * 60.0 - 1e-6))
            return
        if self.plan_pending is not None and t >= self._visible_slot * (1.0 / 60.0) - 1e-9:
            self.plan_active = self.plan_pending  # a release's plan is visible from the next 60 Hz slot on
            self.plan_pending = None
        if t >= self._next_srb * (1.0 / 60.0) - 1e-9:  # SRB release (60 Hz)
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
            self._visible_slot = self._next_srb + 1
            if self._srb_latency is not None:
                late = self._rng.uniform(*self._srb_latency)
                self._visible_slot = max(self._visible_slot, int(math.ceil((t + late) * 60.0 - 1e-6)))
            self._last_srb_t = t
            self._next_srb += 1
            if self._srb_gap is not None:
                gap = self._rng.uniform(*self._srb_gap)
                self._next_srb = max(self._next_srb, int(math.ceil((t + gap) * 60.0 - 1e-6)))
            self._next_srb = max(self._next_srb, self._visible_slot)  # the next release starts after this one ends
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
        self.out = self._published(self.core.step(self.low_cmd))  # physics k -> k+1 under the command visible at k
        self.core.d.xfrc_applied[self.base_id, :] = 0.0
        self.low_cmd = wire_cmd  # the WBC's output of release k is visible from tick k+1
        self.tick += 1

    def run(self, cfg: LoopConfig, progress: Callable[[float, float, float, float], None] | None = None) -> LoopResult:
        """Step ``cfg.duration`` of stack time; ``progress(t, height, v, omega)`` every 5 s."""
        n = int(round(cfg.duration / TICK))
        sched = sorted([(cfg.cmd_start, cfg.v, cfg.omega)] + list(cfg.schedule))
        ts: list[float] = []
        vb: list[float] = []
        om: list[float] = []
        cv: list[float] = []
        co: list[float] = []
        hh: list[float] = []
        st: list[bool] = []
        wbc_ms: list[float] = []
        srb_ms: list[float] = []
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
            lin_vel, position = np.asarray(tr.lin_vel), np.asarray(tr.position)
            v_fwd = math.cos(yaw) * lin_vel[0] + math.sin(yaw) * lin_vel[1]
            w_z = float((quat_to_matrix(np.asarray(tr.quat)) @ np.asarray(tr.ang_vel))[2])
            ts.append(t + TICK)
            vb.append(v_fwd)
            om.append(w_z)
            cv.append(cur[0] if t >= cfg.cmd_start else 0.0)
            co.append(cur[1] if t >= cfg.cmd_start else 0.0)
            hh.append(float(position[2]))
            in_push = cfg.push_force and cfg.push_time <= t < cfg.push_time + cfg.push_duration + cfg.settle
            st.append(t >= max(cfg.cmd_start, last_change) + cfg.settle and not in_push)
            if tr.fell:
                fell, fall_t = True, t
                break
            if progress is not None and k % 2500 == 0:
                progress(t, float(position[2]), v_fwd, w_z)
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
