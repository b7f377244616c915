"""wbc on the runtime: 500 Hz, deadline one tick; reads go2/low_state, go2/base_state, loco/plan;
publishes go2/low_cmd.

Per release (read, compute, write):
  read     the latest low_state / base_state (max age 10 ms) and loco/plan;
           a state older than its max age gives no command at all (counted: ``stale_state_ticks``; the
           bridge holds, then damps on its watchdog); a fresh state from before the release's tick (a late
           release in real time) is used and counted (``state_behind_ticks``, the worst in ms);
  compute  WholeBodyController.compute (one proxsuite QP, ``qp_form``); no plan yet, a plan whose knot 0 is older than
           ``plan_timeout_ms`` (or past its horizon) or a failed QP gives the controller's fallback (decayed
           torques, damped stand hold), counted in health. From the first fresh state on a command goes out
           every release, plan or not: a standing robot is held (``hold_before_plan = false``: nothing is
           sent before the first plan, the bridge keeps its startup mode);
  write    go2/low_cmd (visible at the next tick).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Literal

from services.go2_model import pin_state
from services.runtime import Node, RuntimeConfig
from services.runtime.threads import single_thread_blas
from services.srb_mpc.core.gait import GaitConfig
from services.srb_mpc.core.plan import PlanData
from services.srb_mpc.core.plan_msg import plan_from_msg
from shared_msgs import topics

from .core.command import to_low_cmd
from .core.controller import WBCConfig
from .core.errors import WBCError
from .core.factory import make_wbc

__all__ = ["WbcNodeConfig", "WbcNode"]


@dataclass(frozen=True)
class WbcNodeConfig:
    """Node settings (main WBC knobs; the rest keep the core's defaults)."""

    rate_hz: float = 500.0  # release rate (paper: 500 Hz)
    deadline_ms: float = 2.0  # one tick
    mu: float = 0.6
    w_force: float = 1e-3  # weight of the SRB-force task
    kp_swing_joint: float = 20.0  # joint PD on swing legs [N*m/rad]
    kd_stance: float = 1.0  # [N*m*s/rad]
    plan_timeout_ms: float = 300.0  # a loco/plan whose knot 0 is older -> fallback stand hold [ms] (horizon 400 ms)
    hold_before_plan: bool = True  # before the first plan: hold the stand (False: send nothing)
    start_after_s: float = 0.0  # publish nothing before this stack time [s] (the bridge holds its startup pose)
    qp_form: Literal["reduced", "full"] = "reduced"  # the QP: torques eliminated through the dynamics (or as variables)

    def validate(self) -> None:
        if not 1.0 <= self.rate_hz <= 1000.0:
            raise WBCError.out_of_range("rate_hz", self.rate_hz, 1.0, 1000.0, "Hz")
        if not 1.0 <= self.plan_timeout_ms <= 10000.0:
            raise WBCError.out_of_range("plan_timeout_ms", self.plan_timeout_ms, 1.0, 10000.0, "ms")

    def wbc_config(self) -> WBCConfig:
        return replace(
            WBCConfig(),
            dt=1.0 / self.rate_hz,
            mu=self.mu,
            w_force=self.w_force,
            kp_swing_joint=self.kp_swing_joint,
            kd_stance=self.kd_stance,
            plan_timeout=self.plan_timeout_ms * 1e-3,
            qp_form=self.qp_form,
        )


class WbcNode(Node):
    SERVICE = "wbc"

    def __init__(self, cfg: WbcNodeConfig, rt: RuntimeConfig):
        super().__init__(rt, name="wbc", rate_hz=cfg.rate_hz, deadline_ms=cfg.deadline_ms)
        cfg.validate()
        single_thread_blas()
        self.cfg = cfg
        self.wbc = make_wbc(cfg.wbc_config())
        self._gait_defaults = GaitConfig()
        self.low = self.latest(topics.LOW_STATE, max_age_ms=10.0, pull=True)
        self.base = self.latest(topics.BASE_STATE, max_age_ms=10.0, pull=True)
        self.plan_in = self.latest(topics.LOCO_PLAN, max_age_ms=cfg.plan_timeout_ms)
        self.out = self.publisher(topics.LOW_CMD)
        self._plan_key: tuple[int, int] | None = None
        self._plan: PlanData | None = None
        self.solve_ms = 0.0
        self.stale_state = 0  # releases with a state older than its max age: no command sent
        self.state_behind = 0  # commands computed from a fresh state stamped before the release's tick
        self.state_behind_max_ms = 0.0

    def step(self, t_ns: int) -> None:
        t = t_ns * 1e-9
        if t < self.cfg.start_after_s - 1e-9:
            return
        low, base = self.low.get(), self.base.get()
        if low is None or base is None:
            return
        if not (self.low.fresh() and self.base.fresh()):
            # never a command for a stale state: nothing is sent, the bridge's watchdog takes over
            self.stale_state += 1
            if self.stale_state <= 5 or self.stale_state % 1000 == 0:
                self.log.warning(
                    "state too old at tick %d (low_state %.1f ms, base_state %.1f ms, max %.0f ms): no command "
                    "(%d so far)",
                    self.tick,
                    self.low.age_ms(),
                    self.base.age_ms(),
                    self.low.max_age_ms or 0.0,
                    self.stale_state,
                )
            return
        behind_ns = t_ns - min(low.header.stamp_ns, base.header.stamp_ns)
        if behind_ns > 0:  # real time only: in lockstep the state read at tick k is the state of k
            self.state_behind += 1
            self.state_behind_max_ms = max(self.state_behind_max_ms, behind_ns / 1e6)
        m = self.plan_in.get()
        if m is not None:
            key = (m.header.stamp_ns, m.header.seq)
            if key != self._plan_key:
                self._plan_key = key
                self._plan = plan_from_msg(m, self._gait_defaults)
        if self._plan is None and not self.cfg.hold_before_plan:
            return  # no plan yet: send nothing, the bridge keeps its startup mode
        q, v = pin_state(low, base)
        cmd = self.wbc.compute(t, q, v, self._plan)  # too old to follow, or none: the core's stand hold
        self.solve_ms = cmd.solve_ms
        self.out.put(to_low_cmd(cmd))

    def health_state(self) -> str:
        return "ok" if self.wbc.failures == 0 else "degraded"

    def health_detail(self) -> dict:
        return {
            "wbc_failures": self.wbc.failures,
            "qp_ms": round(self.solve_ms, 4),
            "no_plan_ticks": self.wbc.no_plan_ticks,
            "stale_plan_ticks": self.wbc.stale_plan_ticks,
            "plan_age_ms": round(self.wbc.last_plan_age * 1e3, 1) if self._plan is not None else -1.0,
            "stale_state_ticks": self.stale_state,
            "state_behind_ticks": self.state_behind,
            "state_behind_max_ms": round(self.state_behind_max_ms, 3),
        }
