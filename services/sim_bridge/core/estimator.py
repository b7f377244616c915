"""Truth -> onboard-estimate model for ``go2/base_state`` and IMU noise for ``go2/low_state``."""

from __future__ import annotations

import math

import numpy as np

from .config import EstimatorNoiseCfg

__all__ = ["EstimatorNoise", "quat_mul", "small_angle_quat"]


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of (w, x, y, z) quaternions."""
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([
        w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
        w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
        w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
        w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
    ])


def small_angle_quat(rv: np.ndarray) -> np.ndarray:
    """Quaternion of the rotation vector ``rv`` [rad]."""
    a = float(np.linalg.norm(rv))
    if a < 1e-12:
        return np.array([1.0, *(0.5 * rv)]) / math.sqrt(1.0 + 0.25 * a * a)
    s = math.sin(a / 2) / a
    return np.array([math.cos(a / 2), s * rv[0], s * rv[1], s * rv[2]])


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
        r = self.rng
        sq = math.sqrt(self.dt)
        self.drift_xy += r.normal(0.0, c.position_drift_std * sq, 2)
        self.drift_yaw += r.normal(0.0, c.yaw_drift_std * sq)
        n = r.normal(0.0, 1.0, 12)
        p = np.array(pos, dtype=float)
        p[:2] += self.drift_xy
        p += c.position_noise_std * n[0:3]
        dq = small_angle_quat(c.attitude_noise_std * n[3:6])
        yq = np.array([math.cos(self.drift_yaw / 2), 0.0, 0.0, math.sin(self.drift_yaw / 2)])
        q = quat_mul(yq, quat_mul(np.asarray(quat, dtype=float), dq))
        q /= np.linalg.norm(q)
        if q[0] < 0:
            q = -q
        v = np.asarray(lin_vel, dtype=float) + c.lin_vel_noise_std * n[6:9]
        w = np.asarray(ang_vel, dtype=float) + c.ang_vel_noise_std * n[9:12]
        return p, q, v, w

    def imu(self, gyro, accel):
        """Noisy gyro [rad/s] and accelerometer [m/s^2] readings."""
        n = self.rng.normal(0.0, 1.0, 6)
        return (np.asarray(gyro, dtype=float) + self.cfg.gyro_noise_std * n[:3],
                np.asarray(accel, dtype=float) + self.cfg.accel_noise_std * n[3:])
