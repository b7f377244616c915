"""Truth -> onboard-estimate model for ``go2/base_state`` and IMU noise for ``go2/low_state``."""

from __future__ import annotations

import math

import mujoco
import numpy as np

from .config import EstimatorNoiseCfg

__all__ = ["EstimatorNoise", "quat_mul", "small_angle_quat"]


_IDENT = np.array([1.0, 0.0, 0.0, 0.0])


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of (w, x, y, z) quaternions."""
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ]
    )


def small_angle_quat(rv: np.ndarray) -> np.ndarray:
    """Quaternion of the rotation vector ``rv`` [rad]."""
    x, y, z = float(rv[0]), float(rv[1]), float(rv[2])
    a = math.sqrt(x * x + y * y + z * z)
    if a < 1e-12:
        k = 1.0 / math.sqrt(1.0 + 0.25 * a * a)
        return np.array([k, 0.5 * x * k, 0.5 * y * k, 0.5 * z * k])
    s = math.sin(a / 2) / a
    return np.array([math.cos(a / 2), s * x, s * y, s * z])


class EstimatorNoise:
    """White noise plus an xy-position and yaw random walk (drift), seeded."""

    def __init__(self, cfg: EstimatorNoiseCfg, dt: float, seed: int):
        self.cfg = cfg
        self.dt = dt
        self.rng = np.random.default_rng(np.random.SeedSequence([seed, 0xE57]))
        self.drift_xy = np.zeros(2)
        self.drift_yaw = 0.0

    def base(self, pos, quat, lin_vel, ang_vel):
        """(position, quat, lin_vel, ang_vel) of the estimate, from the truth (same frames)."""
        c = self.cfg
        n = self.rng.standard_normal(15)
        sq = math.sqrt(self.dt)
        self.drift_xy += (c.position_drift_std * sq) * n[12:14]
        self.drift_yaw += c.yaw_drift_std * sq * float(n[14])
        p = np.array(pos, dtype=float)
        p[:2] += self.drift_xy
        p += c.position_noise_std * n[0:3]
        dq = small_angle_quat(c.attitude_noise_std * n[3:6]) if c.attitude_noise_std > 0 else _IDENT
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

    def imu(self, gyro, accel):
        """Noisy gyro [rad/s] and accelerometer [m/s^2] readings."""
        n = self.rng.normal(0.0, 1.0, 6)
        return (
            np.asarray(gyro, dtype=float) + self.cfg.gyro_noise_std * n[:3],
            np.asarray(accel, dtype=float) + self.cfg.accel_noise_std * n[3:],
        )
