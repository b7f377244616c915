"""Locomotion figures from a velocity series: steady-state tracking errors, per-command segments.

Shared by the in-process loop (bench/loco_loop.py) and the process path of ``tandem eval loco``
(bench/eval_loco.py), which fill a :class:`LoopResult` from ``sim/truth``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

__all__ = ["LoopResult", "TICK"]

TICK = 0.002  # the stack's tick [s]
FloatArray = npt.NDArray[np.float64]


@dataclass
class LoopResult:
    """One run's series, one sample per tick."""

    fell: bool
    fall_time: float | None  # [s]
    t: FloatArray  # stack time [s]
    v_body: FloatArray  # forward speed in the heading frame [m/s]
    omega: FloatArray  # yaw rate (world z) [rad/s]
    cmd_v: FloatArray  # [m/s]
    cmd_omega: FloatArray  # [rad/s]
    height: FloatArray  # base height [m]
    steady: npt.NDArray[np.bool_]  # samples in steady state
    wbc_failures: int
    srb_failures: int
    wbc_ms: list[float]  # QP solve times of the WBC's solved ticks [ms]
    srb_ms: list[float]  # NMPC solve times per release [ms]
    min_swing_clearance: float = float("nan")  # [m]

    def metrics(self, window: float = 0.4) -> dict[str, Any]:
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
        for a, b in zip(np.concatenate([[0], change]), np.concatenate([change, [len(self.t)]]), strict=True):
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
