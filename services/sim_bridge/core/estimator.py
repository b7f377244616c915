"""Truth -> onboard-estimate model for ``go2/base_state`` and IMU noise for ``go2/low_state``."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import numpy.typing as npt

from services.common.geometry import quat_from_rotvec

from .config import EstimatorNoiseCfg

FloatArray = npt.NDArray[np.float64]

__all__ = ["EstimatorNoise"]


_IDENT = np.array([1.0, 0.0, 0.0, 0.0])


class EstimatorNoise:
    """White noise plus an xy-position and yaw random walk (drift), seeded."""

    def __init__(self, cfg: EstimatorNoiseCfg, dt: float, seed: int):
        self.cfg = cfg
        self.dt = dt
        self.rng = np.random.default_rng(np.random.SeedSequence([seed, 0xE57]))
        self.drift_xy = np.zeros(2)
        self.drift_yaw = 0.0

    def base(
        self, pos: npt.ArrayLike, quat: npt.ArrayLike, lin_vel: npt.ArrayLike, ang_vel: npt.ArrayLike
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """(position, quat, lin_vel, ang_vel) of the estimate, from the truth (same frames)."""
        c = self.cfg
        n = self.rng.standard_normal(15)
        sq = math.sqrt(self.dt)
        self.drift_xy += (c.position_drift_std * sq) * n[12:14]
        self.drift_yaw += c.yaw_drift_std * sq * float(n[14])
        p = np.array(pos, dtype=float)
        p[:2] += self.drift_xy
        p += c.position_noise_std * n[0:3]
        dq = quat_from_rotvec(c.attitude_noise_std * n[3:6]) if c.attitude_noise_std > 0 else _IDENT
        yq = np.array([math.cos(self.drift_yaw / 2), 0.0, 0.0, math.sin(self.drift_yaw / 2)])
        qa = np.empty(4)
        q = np.empty(4)
        mujoco.mju_mulQuat(qa, np.ascontiguousarray(quat, dtype=float), dq)
        mujoco.mju_mulQuat(q, yq, qa)
        mujoco.mju_normalize4(q)
        if q[0] < 0:
            q = -q
        v = np.asarray(lin_vel, dtype=float) + c.lin_vel_noise_std * n[6:9]
        w = np.asarray(ang_vel, dtype=float) + c.ang_vel_noise_std * n[9:12]
        return p, q, v, w

    def imu(self, gyro: npt.ArrayLike, accel: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Noisy gyro [rad/s] and accelerometer [m/s^2] readings."""
        n = self.rng.normal(0.0, 1.0, 6)
        return (
            np.asarray(gyro, dtype=float) + self.cfg.gyro_noise_std * n[:3],
            np.asarray(accel, dtype=float) + self.cfg.accel_noise_std * n[3:],
        )
