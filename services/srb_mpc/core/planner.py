"""The SRB planner: gait scheduler + base reference + SRB NMPC -> one locomotion plan (LocoPlan content).

Pure: ``SRBPlanner.step(t, state, feet, cmd, dt)`` is called at 60 Hz by the node (or an
in-process loop) and returns a :class:`PlanData`; no clocks, no I/O.

The SRB point is the whole-body CoM, taken as the base origin plus a constant body-frame
offset ``com_offset`` (the CoM at the home pose); the plan's ``base_pos`` is the base origin.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from services.common.geometry import quat_to_matrix, quat_to_rpy, rpy_to_matrix

from . import gait as G
from .errors import SRBMPCError
from .mpc import SRBNMPC, SRBMPCConfig, gravity_share
from .plan import PlanData, SRBSolution
from .reference import base_reference
from .srb_model import SRBParams

__all__ = ["PlannerConfig", "BaseEstimate", "PlanData", "SRBPlanner"]

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class PlannerConfig:
    """Mid-level settings: nominal height, stand-up ramp, and the parts' configs."""

    height: float = 0.28  # base height reference [m] (paper: 0.28 m standing height)
    stand_up_rate: float = 0.1  # base-height reference ramp from the crouch [m/s]
    hip_offsets: tuple[tuple[float, float], ...] = (
        (0.1934, -0.142),
        (0.1934, 0.142),
        (-0.1934, -0.142),
        (-0.1934, 0.142),
    )
    com_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)  # whole-body CoM in the base frame [m]
    ki_v: float = 1.5  # integral gain on the cycle-averaged forward-speed error [1/s]
    ki_omega: float = 1.5  # integral gain on the cycle-averaged yaw-rate error [1/s]
    bias_limit_v: float = 0.2  # |integral correction| of v [m/s]
    bias_limit_omega: float = 0.4  # |integral correction| of omega [rad/s]
    v_max: float = 0.6  # |v| accepted [m/s]
    omega_max: float = 1.2  # |omega| accepted [rad/s]
    # a starved release loop (real time on a small computer): plans far apart cannot be followed at speed
    # (a trot at 0.6 m/s, turning, fell with plans 0.35-0.5 s apart), so the command is scaled down by the
    # largest gap between releases in the last second: 1 up to late_gap_ok, 0 (stand) from late_gap_stop
    slow_when_late: bool = True  # False: the command as given whatever the gaps (the behaviour before)
    late_gap_ok: float = 0.3  # [s] (no fall seen at 0.6 m/s turning with plans up to 0.35 s apart)
    late_gap_stop: float = 0.5  # [s] (plans 0.5 s apart fell on every seed tried)
    mpc: SRBMPCConfig = field(default_factory=SRBMPCConfig)
    gait: G.GaitConfig = field(default_factory=G.GaitConfig)

    def __post_init__(self) -> None:
        if not 0.0 < self.late_gap_ok < self.late_gap_stop:
            raise SRBMPCError(
                f"late_gap_ok, late_gap_stop: need 0 < ok < stop [s], got {self.late_gap_ok!r}, {self.late_gap_stop!r}"
            )


@dataclass
class BaseEstimate:
    """Floating-base state as the bridge publishes it (BaseState)."""

    position: np.ndarray  # base origin in world [m]
    quat: np.ndarray  # (w, x, y, z) world <- base
    lin_vel: np.ndarray  # world [m/s]
    ang_vel: np.ndarray  # base frame [rad/s]


class SRBPlanner:
    """Gait + reference + NMPC, with a height ramp for standing up and a stand fallback."""

    def __init__(self, cfg: PlannerConfig | None = None, params: SRBParams | None = None):
        self.cfg = cfg or PlannerConfig()
        self.params = params or SRBParams()
        self.mpc = SRBNMPC(self.cfg.mpc, self.params)
        self.gait = G.initial_gait_state(False)
        self.height_ref: float | None = None
        self.failures = 0
        self._v_filt = np.zeros(2)  # cycle-averaged (forward speed, yaw rate)
        self._bias = np.zeros(2)  # integral correction of (v, omega)
        self._hips = np.array([[hx, hy, 0.0] for hx, hy in self.cfg.hip_offsets])
        self._c = np.asarray(self.cfg.com_offset, dtype=float)
        self._gaps: deque[tuple[float, float]] = deque()  # (t, gap before it) of the last second's releases
        self.late_scale = 1.0  # the factor the last release's command was scaled by
        self.slowed_releases = 0  # releases whose command was scaled down (or to a stand) for late releases

    def srb_state(self, est: BaseEstimate) -> np.ndarray:
        """SRB state (12,) [p_com, rpy, v_com, w_world] from the base estimate."""
        R = quat_to_matrix(est.quat)
        w = R @ np.asarray(est.ang_vel, dtype=float)
        p = np.asarray(est.position, dtype=float) + R @ self._c
        v = np.asarray(est.lin_vel, dtype=float) + np.cross(w, R @ self._c)
        return np.concatenate([p, quat_to_rpy(np.asarray(est.quat, dtype=float)), v, w])

    def _feet_over_horizon(
        self, x0: FloatArray, ref: FloatArray, contact: npt.NDArray[np.uint8], feet_now: npt.ArrayLike
    ) -> tuple[FloatArray, FloatArray]:
        """Lever-arm feet (N, 12): current stance feet, predicted Raibert footholds after touchdowns."""
        n = self.cfg.mpc.horizon
        gc = self.cfg.gait
        feet = np.tile(np.asarray(feet_now, dtype=float).reshape(4, 3), (n, 1, 1))
        feet[..., 2] = np.minimum(feet[..., 2], gc.ground_z)
        footholds = feet[0].copy()
        refs = np.vstack([x0[None, :], ref])
        c_now = G.contact_at(gc, self.gait, 0.0)
        for i in range(4):
            prev = bool(c_now[i])
            cur = feet[0, i].copy()
            first = True
            for k in range(n):
                c = bool(contact[k, i])
                if c and not prev:  # touchdown between knot k-1 and k: foothold from the reference there
                    xr = refs[k]
                    R = rpy_to_matrix(np.array([0.0, 0.0, xr[5]]))
                    hip = xr[0:3] - R @ self._c + R @ self._hips[i]
                    vxy = xr[6:8]
                    cur = G.raibert_foothold(gc, hip[:2], vxy, vxy, xr[11], self.cfg.height)
                    if first:
                        footholds[i] = cur
                        first = False
                feet[k, i] = cur
                prev = c
            if first and not c_now[i]:
                footholds[i] = cur
        return feet.reshape(n, 12), footholds

    def _late_factor(self, t: float, dt: float) -> float:
        """The command's scale from the largest release gap of the last second (1: on time)."""
        cfg = self.cfg
        self._gaps.append((t, dt))
        while self._gaps and self._gaps[0][0] < t - 1.0:
            self._gaps.popleft()
        gap = max(g for _, g in self._gaps)
        self.late_scale = float(np.clip((cfg.late_gap_stop - gap) / (cfg.late_gap_stop - cfg.late_gap_ok), 0.0, 1.0))
        return self.late_scale

    def request_stand(self) -> None:
        """Come to a stand now (e-stop / stop flag): skip the zero-command delay; swing legs still land."""
        gs = self.gait
        if gs.mode == "walk":
            self.gait = G.GaitState(
                phase=gs.phase, mode=gs.mode, locked=gs.locked, idle_time=max(gs.idle_time, self.cfg.gait.stand_delay)
            )

    def step(self, t: float, est: BaseEstimate, feet_now: np.ndarray, v: float, omega: float, dt: float) -> PlanData:
        """One 60 Hz release: advance the gait by dt [s], solve the NMPC at the measured state."""
        cfg = self.cfg
        if not (np.isfinite(v) and np.isfinite(omega)):
            raise SRBMPCError(f"command: (v={v!r}, omega={omega!r}) is not finite")
        v = float(np.clip(v, -cfg.v_max, cfg.v_max))
        omega = float(np.clip(omega, -cfg.omega_max, cfg.omega_max))
        if cfg.slow_when_late and self._late_factor(t, dt) < 1.0:
            v, omega = v * self.late_scale, omega * self.late_scale
            self.slowed_releases += 1
        x0 = self.srb_state(est)
        base_z = float(est.position[2])
        if self.height_ref is None:
            self.height_ref = base_z
        self.height_ref = (
            float(min(cfg.height, self.height_ref + cfg.stand_up_rate * dt))
            if self.height_ref < cfg.height
            else float(max(cfg.height, self.height_ref - cfg.stand_up_rate * dt))
        )
        # hold off the trot until stood up
        standing_up = abs(self.height_ref - cfg.height) > 1e-6
        self.gait = G.advance_gait(cfg.gait, self.gait, dt, 0.0 if standing_up else v, 0.0 if standing_up else omega)
        # velocity feedback: integral action on the gait-cycle-averaged (v, omega) error
        yaw = x0[5]
        meas = np.array([np.cos(yaw) * x0[6] + np.sin(yaw) * x0[7], x0[11]])
        a = min(1.0, dt / cfg.gait.period)
        self._v_filt += a * (meas - self._v_filt)
        if self.gait.mode == "stand":
            v_ref, w_ref = 0.0, 0.0
            self._bias[:] = 0.0
        else:
            err = np.array([v, omega]) - self._v_filt
            self._bias += dt * np.array([cfg.ki_v, cfg.ki_omega]) * err
            self._bias = np.clip(
                self._bias, [-cfg.bias_limit_v, -cfg.bias_limit_omega], [cfg.bias_limit_v, cfg.bias_limit_omega]
            )
            v_ref, w_ref = v + self._bias[0], omega + self._bias[1]
        n, kdt = cfg.mpc.horizon, cfg.mpc.dt
        z_com = self.height_ref + float((quat_to_matrix(est.quat) @ self._c)[2])
        ref = base_reference(x0, v_ref, w_ref, n, kdt, z_com)
        contact = G.contact_schedule(cfg.gait, self.gait, n, kdt)
        feet, footholds = self._feet_over_horizon(x0, ref, contact, feet_now)
        sol = self.mpc.solve(x0, ref, contact, feet)
        if not sol.found:
            self.failures += 1
            # fallback: the reference itself with gravity-sharing forces
            sol = SRBSolution(
                x=np.vstack([x0[None, :], ref]),
                u=gravity_share(self.params, contact),
                found=False,
                status=sol.status,
                iterations=sol.iterations,
                solve_ms=sol.solve_ms,
            )
        xs = sol.x
        base_pos = np.empty((n + 1, 3))
        for k in range(n + 1):
            base_pos[k] = xs[k, 0:3] - rpy_to_matrix(xs[k, 3:6]) @ self._c
        return PlanData(
            t0=t,
            dt=kdt,
            base_pos=base_pos,
            base_rpy=xs[:, 3:6].copy(),
            base_vel=xs[:, 6:9].copy(),
            base_omega=xs[:, 9:12].copy(),
            grf=sol.u.copy(),
            contact=contact,
            footholds=footholds,
            gait=self.gait,
            gait_cfg=cfg.gait,
            cmd_v=v_ref,
            cmd_omega=w_ref,
            height_ref=self.height_ref,
            solution=sol,
        )
