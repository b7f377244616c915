"""srb_mpc on the runtime: 60 Hz, reads go2/low_state, go2/base_state, safety/cmd_vel; publishes loco/plan.

Per release (read, compute, write):
  read     the latest low_state / base_state (max age 50 ms) and cmd_vel (max age ``cmd_timeout_ms``);
           a missing, stale or ``stop`` command is (0, 0): the gait decelerates to a stand;
  compute  feet by forward kinematics (go2_model's Pinocchio model), then SRBPlanner.step;
  write    loco/plan (visible at the next release: logical execution time).
``--cmd-schedule "t:v:w,..."`` replaces cmd_vel by a fixed schedule (evaluation without a planner).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Literal

import numpy as np

from services.go2_model import foot_positions, load_pinocchio_model, pin_state
from services.runtime import Node, RuntimeConfig
from services.runtime.threads import single_thread_blas
from shared_msgs import topics

from .core import gait as G
from .core.errors import SRBMPCError
from .core.factory import make_planner
from .core.mpc import SRBMPCConfig
from .core.plan_msg import plan_to_msg
from .core.planner import BaseEstimate, PlannerConfig

__all__ = ["SrbMpcConfig", "SrbMpcNode", "parse_schedule"]


@dataclass(frozen=True)
class SrbMpcConfig:
    """Node settings (the SRB NMPC's main knobs; the rest keep the core's defaults)."""

    rate_hz: float = 60.0  # release rate (paper: 60 Hz)
    height: float = 0.28  # base height reference [m]
    horizon: int = 16  # knots
    knot_dt: float = 0.025  # [s]
    mu: float = 0.6  # friction coefficient
    sqp_iters: int = 1  # SQP iterations per release
    period: float = 0.4  # trot period [s]
    swing_height: float = 0.08  # [m]
    stand_delay: float = 1.0  # zero command this long -> stand [s]; 0: trot in place forever
    trot_in_place: bool = False  # start trotting at once (and never stand: stand_delay = 0)
    cmd_timeout_ms: float = 500.0  # older cmd_vel -> decelerate to a stand [ms]
    cmd_schedule: str = ""  # "t:v:w,t:v:w": fixed command steps [s, m/s, rad/s] instead of cmd_vel
    start_after_s: float = 0.0  # publish nothing before this stack time [s]
    # the command followed: the robot-side safety stage's output (default), or the planner's
    # directly (the paper's path, no robot-side filter)
    cmd_vel_topic: Literal["safety/cmd_vel", "planner/cmd_vel"] = "safety/cmd_vel"
    # the command scaled by the largest gap between releases in the last second: 1 up to late_gap_ok,
    # 0 (a stand) from late_gap_stop (docs/realtime.md)
    slow_when_late: bool = True  # a starved release loop slows the robot down; false: the command as given
    late_gap_ok: float = 0.3  # largest release gap with the command as given [s]
    late_gap_stop: float = 0.5  # release gap from which the robot stands [s]

    def validate(self) -> None:
        if not 1.0 <= self.rate_hz <= 500.0:
            raise SRBMPCError.out_of_range("rate_hz", self.rate_hz, 1.0, 500.0, "Hz")
        parse_schedule(self.cmd_schedule)
        self.planner_config()  # the planner's own checks (the late-release gaps)

    def planner_config(self) -> PlannerConfig:
        gait = G.GaitConfig(
            period=self.period,
            swing_height=self.swing_height,
            stand_delay=0.0 if self.trot_in_place else self.stand_delay,
        )
        mpc = replace(SRBMPCConfig(), horizon=self.horizon, dt=self.knot_dt, mu=self.mu, sqp_iters=self.sqp_iters)
        return PlannerConfig(
            height=self.height,
            mpc=mpc,
            gait=gait,
            slow_when_late=self.slow_when_late,
            late_gap_ok=self.late_gap_ok,
            late_gap_stop=self.late_gap_stop,
        )


def parse_schedule(text: str) -> list[tuple[float, float, float]]:
    """'t:v:w,...' [s, m/s, rad/s] -> sorted [(t, v, w)]; raises SRBMPCError naming the bad item."""
    out = []
    for item in filter(None, (s.strip() for s in text.split(","))):
        parts = item.split(":")
        if len(parts) != 3:
            raise SRBMPCError(f"cmd_schedule item {item!r}: expected t:v:omega (three numbers)")
        try:
            t, v, w = (float(x) for x in parts)
        except ValueError as exc:
            raise SRBMPCError(f"cmd_schedule item {item!r}: not numbers (expected t:v:omega)") from exc
        if not all(np.isfinite([t, v, w])):
            raise SRBMPCError(f"cmd_schedule item {item!r}: not finite (expected finite t:v:omega)")
        out.append((t, v, w))
    return sorted(out)


class SrbMpcNode(Node):
    SERVICE = "srb_mpc"

    def __init__(self, cfg: SrbMpcConfig, rt: RuntimeConfig):
        super().__init__(rt, name="srb_mpc", rate_hz=cfg.rate_hz)
        cfg.validate()
        single_thread_blas()
        self.cfg = cfg
        self.planner = make_planner(cfg.planner_config())
        if cfg.trot_in_place:
            self.planner.gait = G.initial_gait_state(True)
        self._model, feet = load_pinocchio_model()
        self._data = self._model.createData()
        self._foot_ids = [self._model.getFrameId(f) for f in feet]
        self.cmd_steps = parse_schedule(cfg.cmd_schedule)
        # the bridge's copies at 60 Hz: the state of each release tick, not all 500 a second
        self.low = self.latest(topics.LOW_STATE, max_age_ms=50.0, pull=True, at_my_rate=True)
        self.base = self.latest(topics.BASE_STATE, max_age_ms=50.0, pull=True, at_my_rate=True)
        cmd_topic = topics.SAFE_CMD_VEL if cfg.cmd_vel_topic == topics.SAFE_CMD_VEL.name else topics.CMD_VEL
        self.cmd = self.latest(cmd_topic, max_age_ms=cfg.cmd_timeout_ms)
        # safety layers (docs/design.md): the joystick's e-stop goes straight to a stand, whatever the planner says
        self.teleop = self.latest(topics.TELEOP_COMMAND)
        self.estops = 0
        self.out = self.publisher(topics.LOCO_PLAN)
        self._last_t: float | None = None
        self.solve_ms = 0.0
        self.stale_cmd = 0

    def _command(self, t: float) -> tuple[float, float]:
        tc = self.teleop.get()
        if tc is not None and tc.estop:
            self.estops += 1
            self.planner.request_stand()
            return 0.0, 0.0
        if self.cmd_steps:
            v = w = 0.0
            for ti, vi, wi in self.cmd_steps:
                if t >= ti - 1e-9:
                    v, w = vi, wi
            return v, w
        c = self.cmd.get()
        if c is None or not self.cmd.fresh():
            self.stale_cmd += 1
            return 0.0, 0.0
        if c.stop:
            self.planner.request_stand()
            return 0.0, 0.0
        return float(c.v), float(c.omega)

    def step(self, t_ns: int) -> None:
        t = t_ns * 1e-9
        if t < self.cfg.start_after_s - 1e-9:
            return
        low, base = self.low.get(), self.base.get()
        if low is None or base is None or not (self.low.fresh() and self.base.fresh()):
            return
        q, _ = pin_state(low, base)
        feet = foot_positions(self._model, self._data, q, self._foot_ids)
        est = BaseEstimate(
            position=np.array(base.position),
            quat=np.array(base.quat),
            lin_vel=np.array(base.lin_vel),
            ang_vel=np.array(base.ang_vel),
        )
        dt = 0.0 if self._last_t is None else t - self._last_t
        self._last_t = t
        v, w = self._command(t)
        plan = self.planner.step(t, est, feet, v, w, dt)
        self.solve_ms = plan.solution.solve_ms
        self.out.put(plan_to_msg(plan, self.planner.failures))

    def health_state(self) -> str:
        return "ok" if self.planner.failures == 0 else "degraded"

    def health_detail(self) -> dict:
        return {
            "srb_failures": self.planner.failures,
            "solve_ms": round(self.solve_ms, 3),
            "gait_mode": self.planner.gait.mode,
            "stale_cmd_releases": self.stale_cmd,
            "late_scale": round(self.planner.late_scale, 3),  # the command's scale for late releases (1: on time)
            "slowed_releases": self.planner.slowed_releases,
            "estop_releases": self.estops,
        }
