"""Typed configuration of the safety stage (validated: a bad value raises naming the field)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from .errors import SafetyConfigError

__all__ = ["SafetyConfig", "POLICIES", "step_gamma"]

POLICIES = ("stop", "slow")


def _positive(name: str, v: float, unit: str = "") -> None:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
        raise SafetyConfigError.out_of_range(name, v, "0 (exclusive)", "inf", unit)


@dataclass(frozen=True)
class SafetyConfig:
    """The zero-horizon CBF filter and its input supervision.

    ``gamma`` is the paper's discrete-time CBF gain of (10) per step ``ts`` (the planner's T_s):
    h(x_{k+1}) >= (1 - gamma) h(x_k). The stage is released every 1 / ``rate_hz`` and applies
    the same decay per second, ``gamma_T = 1 - (1 - gamma)^(T / ts)`` over its own period T.
    """

    enabled: bool = True  # False: the paper's behaviour, no obstacle filter (staleness and stops only)
    rate_hz: float = 50.0  # releases per second; each filtered command holds for one period
    gamma: float = 0.1  # DT-CBF gain of (10) per ts (the paper's value, as the planner's)
    ts: float = 0.1  # the step gamma refers to [s] (the planner's T_s)
    margin: float = 0.05  # keep-out beyond the footprint: clearance >= margin [m]
    v_max: float = 0.4  # the filter's action box |v| <= v_max (the paper's and the kinematic base's) [m/s]
    omega_max: float = 0.8  # |omega| <= omega_max [rad/s]
    footprint_length: float = 0.70  # the Go2's footprint (go2_model FOOTPRINT), centred on the base [m]
    footprint_width: float = 0.31  # [m]
    circles: int = 3  # the footprint is covered by this many circles on the body axis
    # the closest command: (dv)^2 + w_omega (domega)^2 [(m/s)^2 per (rad/s)^2]; 1: the turn the request
    # asks for is kept as much as its speed (beside an obstacle: back off while turning, not stop)
    w_omega: float = 1.0
    walls: bool = True  # filter against perception's wall segments too (Obstacles.walls)
    # the exact end-of-period DT-CBF test beyond the linear polygon (cbf module docstring): a base
    # inside a barrier may turn where the turn moves no circle closer; False: the polygon alone
    # (off by default: the studies and the fault matrix ran with the polygon alone; see the cbf module docstring)
    refine: bool = False
    cmd_timeout_ms: float = 450.0  # older or missing command -> stop (visible within 0.5 s) [ms]
    odometry_max_age_ms: float = 400.0  # the pose (its own time, the LiDAR frame end) older -> stale [ms]
    obstacles_max_age_ms: float = 500.0  # the obstacle list older -> stale [ms]
    base_state_max_age_ms: float = 50.0  # go2/base_state (pose propagation) older -> stale [ms]
    stale: Literal["stop", "slow"] = "stop"  # stale or missing perception: stop, or filter at slow_scale
    degraded: Literal["stop", "slow"] = "slow"  # odometry flagged degraded: stop, or filter at slow_scale
    slow_scale: float = 0.5  # "slow": the action box shrinks to this share of v_max, omega_max
    degraded_stop_after_ms: float = 2000.0  # degraded odometry this long without a break: stop [ms]
    max_pose_gap_ms: float = 30.0  # base_state farther than this from the pose time: no propagation [ms]

    def __post_init__(self) -> None:
        _positive("rate_hz", self.rate_hz, "Hz")
        if not 0.0 < self.gamma <= 1.0:
            raise SafetyConfigError.out_of_range("gamma", self.gamma, "0 (exclusive)", 1.0)
        _positive("ts", self.ts, "s")
        if not (isinstance(self.margin, (int, float)) and math.isfinite(self.margin) and self.margin >= 0):
            raise SafetyConfigError.out_of_range("margin", self.margin, 0.0, "inf", "m")
        for name in (
            "v_max",
            "omega_max",
            "footprint_length",
            "footprint_width",
            "cmd_timeout_ms",
            "odometry_max_age_ms",
            "obstacles_max_age_ms",
            "base_state_max_age_ms",
            "degraded_stop_after_ms",
            "max_pose_gap_ms",
        ):
            _positive(name, getattr(self, name))
        if isinstance(self.circles, bool) or not isinstance(self.circles, int) or not 1 <= self.circles <= 16:
            raise SafetyConfigError.out_of_range("circles", self.circles, 1, 16)
        _positive("w_omega", self.w_omega)
        if self.stale not in POLICIES:
            raise SafetyConfigError.choice("stale", self.stale, POLICIES)
        if self.degraded not in POLICIES:
            raise SafetyConfigError.choice("degraded", self.degraded, POLICIES)
        if not 0.0 < self.slow_scale <= 1.0:
            raise SafetyConfigError.out_of_range("slow_scale", self.slow_scale, "0 (exclusive)", 1.0)

    @property
    def period(self) -> float:
        """The stage's period T [s]."""
        return 1.0 / self.rate_hz


def step_gamma(gamma: float, ts: float, period: float) -> float:
    """The gain over ``period`` that decays h as fast per second as ``gamma`` per ``ts``."""
    return float(1.0 - (1.0 - gamma) ** (period / ts))
