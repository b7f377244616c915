"""Floating-base state estimator: IMU orientation + leg kinematics in a linear Kalman filter.

The approach of the MIT Cheetah ``PositionVelocityEstimator`` and legged_control's
``LinearKalmanFilter``: orientation R is taken from the IMU (its onboard attitude filter),
and an 18-state linear filter estimates, in the world frame,

    x = (p, v, p_1, ..., p_4)        base position, base velocity, four foot contact points

Process (dt = 2 ms): p+ = p + dt v + dt^2/2 a,  v+ = v + dt a,  p_i+ = p_i, with
a = R a_imu + g (the IMU's specific force rotated to the world, plus gravity).

Measurements per foot i (28 in all):
  p_i - p = R r_i                             (kinematic foot position, 3)
  v      = -R (omega x r_i + dr_i/dt)         (stance foot does not move, 3)
  p_i,z  = ground height - c F_i              (stance foot on flat ground, sunk by c F_i, 1)
where r_i is the contact point of the foot sphere (centre minus radius along world down,
expressed in the base frame) and dr_i/dt the velocity of the calf's material point there
(so a rolling foot is not mistaken for base motion).

Contact detection: each foot's trust t_i in [0, 1] rises smoothly from ``force_low`` to
``force_high`` of its foot force, and over ``touchdown_ramp_s`` after a touchdown (impacts
slip); a foot with low trust gets its process noise multiplied
by ``swing_noise_factor`` (its stored point is free to move) and its measurement noise
by 1 + (1 - t_i) * swing_noise_factor, and its velocity and height measurements are
blended towards the prediction, as in the Cheetah estimator.

Foot compliance (``foot_compliance`` c [m/N], 0 = rigid): a loaded foot sinks by c F (the
rubber foot on the robot, the soft contact in MuJoCo: 4-5 mm at trot loads), so the stance
height measurement is ground - c F_i and each foot's implied base velocity gets -c dF_i/dt
in z.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from services.common.geometry import quat_to_matrix
from shared_msgs.errors import TandemError

if TYPE_CHECKING:
    from .kinematics import LegKinematics

__all__ = [
    "EstimatorConfig",
    "EstimatorInput",
    "BaseEstimate",
    "LinearKalmanEstimator",
    "EstimatorError",
]

GRAVITY = np.array([0.0, 0.0, -9.81])


class EstimatorError(TandemError, ValueError):
    """Input the estimator cannot use (wrong shape, non-finite, not a rotation)."""


@dataclass(frozen=True)
class EstimatorConfig:
    dt: float = 0.002  # filter period [s] (500 Hz)
    process_noise_p: float = 0.02  # imu_process_noise_position (Cheetah)
    process_noise_v: float = 0.02  # imu_process_noise_velocity
    process_noise_foot: float = 0.002  # foot_process_noise_position
    sensor_noise_p_foot: float = 0.001  # foot_sensor_noise_position [m]
    sensor_noise_v_foot: float = 0.3  # foot_sensor_noise_velocity [m/s] (Cheetah 0.1; 0.3 on the MuJoCo trot)
    sensor_noise_z_foot: float = 0.001  # foot_height_sensor_noise [m]
    swing_noise_factor: float = 100.0  # high_suspect_number
    force_low: float = 5.0  # foot force at which trust starts rising [foot_force units]
    force_high: float = 30.0  # foot force of full trust [foot_force units]
    ground_height: float = 0.0  # world z of the flat ground [m]
    foot_compliance: float = 0.0  # foot/ground sink per newton of foot force [m/N] (stance height = ground - c F)
    touchdown_ramp_s: float = 0.02  # trust ramps in over this long after a touchdown (impacts slip) [s]
    foot_radius: float = 0.022  # [m]
    initial_height: float | None = None  # None: from kinematics at the first update

    def __post_init__(self) -> None:
        if self.foot_compliance < 0:
            raise EstimatorError(f"foot_compliance: {self.foot_compliance!r} m/N must be >= 0")
        if self.dt <= 0:
            raise EstimatorError(f"dt: {self.dt!r} s must be > 0")
        if not 0 <= self.force_low < self.force_high:
            raise EstimatorError(
                "force_low, force_high: need 0 <= force_low < force_high [N], "
                f"got {self.force_low!r}, {self.force_high!r}"
            )
        for k in (
            "process_noise_p",
            "process_noise_v",
            "process_noise_foot",
            "sensor_noise_p_foot",
            "sensor_noise_v_foot",
            "sensor_noise_z_foot",
        ):
            if not getattr(self, k) > 0:
                raise EstimatorError(f"{k}: {getattr(self, k)!r} must be > 0")


class EstimatorInput(NamedTuple):
    """One low-state sample (stack order)."""

    q: np.ndarray  # (12,) [rad]
    dq: np.ndarray  # (12,) [rad/s]
    imu_quat: np.ndarray  # (4,) (w, x, y, z), world <- base
    gyro: np.ndarray  # (3,) [rad/s], base frame
    accel: np.ndarray  # (3,) [m/s^2] specific force, base frame
    foot_force: np.ndarray  # (4,) FR FL RR RL


class BaseEstimate(NamedTuple):
    position: np.ndarray  # (3,) world [m]
    quat: np.ndarray  # (4,) (w, x, y, z)
    lin_vel: np.ndarray  # (3,) world [m/s]
    ang_vel: np.ndarray  # (3,) base frame [rad/s]
    contact_trust: np.ndarray  # (4,)
    foot_positions: np.ndarray  # (4, 3) world [m]
    leg_odometry_vel: np.ndarray  # (3,) baseline: trust-weighted mean of the feet's implied base velocity [m/s]
    leg_odometry_height: float  # baseline: trust-weighted kinematic height above the ground [m]


def _skew(w: np.ndarray) -> np.ndarray:
    return np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])


class LinearKalmanEstimator:
    """``est = LinearKalmanEstimator(cfg, kinematics); est.update(inp) -> BaseEstimate``.

    ``kinematics(q, dq)`` returns foot centres, their joint-induced linear and angular
    velocities in the base frame (:class:`.kinematics.LegKinematics`).
    """

    def __init__(self, cfg: EstimatorConfig, kinematics: LegKinematics) -> None:
        self.cfg = cfg
        self.kin = kinematics
        dt = cfg.dt
        n = 18
        self.A = np.eye(n)
        self.A[0:3, 3:6] = dt * np.eye(3)
        self.B = np.zeros((n, 3))
        self.B[0:3] = 0.5 * dt * dt * np.eye(3)
        self.B[3:6] = dt * np.eye(3)
        C = np.zeros((28, n))
        for i in range(4):
            C[3 * i : 3 * i + 3, 0:3] = np.eye(3)
            C[3 * i : 3 * i + 3, 6 + 3 * i : 9 + 3 * i] = -np.eye(3)
            C[12 + 3 * i : 15 + 3 * i, 3:6] = np.eye(3)
            C[24 + i, 8 + 3 * i] = 1.0
        self.C = C
        q0 = np.zeros(n)
        q0[0:3] = dt / 20.0 * cfg.process_noise_p
        q0[3:6] = dt * 9.81 / 20.0 * cfg.process_noise_v
        q0[6:] = dt * cfg.process_noise_foot
        self.Q0 = q0
        self.R0 = np.concatenate(
            [
                np.full(12, cfg.sensor_noise_p_foot),
                np.full(12, cfg.sensor_noise_v_foot),
                np.full(4, cfg.sensor_noise_z_foot),
            ]
        )
        self.x = np.zeros(n)
        self.P = np.eye(n) * 100.0
        self.initialised = False
        self.updates = 0
        self._in_contact_s = np.full(4, 1e9)  # time in contact per foot [s]
        self._force_prev = None

    def reset(self) -> None:
        self.x[:] = 0.0
        self.P = np.eye(18) * 100.0
        self.initialised = False

    def _check(self, inp: EstimatorInput) -> None:
        for name, shape in (
            ("q", (12,)),
            ("dq", (12,)),
            ("imu_quat", (4,)),
            ("gyro", (3,)),
            ("accel", (3,)),
            ("foot_force", (4,)),
        ):
            a = np.asarray(getattr(inp, name), dtype=float)
            if a.shape != shape or not np.isfinite(a).all():
                raise EstimatorError(f"estimator input {name}: expected {shape} finite values, got {a!r}")
        n = float(np.linalg.norm(inp.imu_quat))
        if not 0.9 < n < 1.1:
            raise EstimatorError(f"estimator input imu_quat: norm {n:.3f} is not a rotation")

    def contact_trust(self, foot_force: np.ndarray) -> np.ndarray:
        """Per-foot trust in [0, 1] from the foot force (and the time since touchdown, if configured)."""
        f = np.asarray(foot_force, float)
        s = np.clip((f - self.cfg.force_low) / (self.cfg.force_high - self.cfg.force_low), 0, 1)
        trust = s * s * (3 - 2 * s)  # smoothstep
        if self.cfg.touchdown_ramp_s > 0:
            self._in_contact_s = np.where(f > self.cfg.force_low, self._in_contact_s + self.cfg.dt, 0.0)
            r = np.clip(self._in_contact_s / self.cfg.touchdown_ramp_s, 0, 1)
            trust = trust * r * r * (3 - 2 * r)
        return trust

    def update(self, inp: EstimatorInput) -> BaseEstimate:
        self._check(inp)
        cfg = self.cfg
        quat = np.asarray(inp.imu_quat, float)
        quat = quat / np.linalg.norm(quat)
        R = quat_to_matrix(quat)
        omega = np.asarray(inp.gyro, float)
        kin = self.kin(inp.q, inp.dq)
        # contact point of each sphere (material point of the calf) in the base frame
        down_b = R.T @ np.array([0.0, 0.0, -cfg.foot_radius])
        r_c = kin.p_foot + down_b
        dr_c = kin.v_foot + np.cross(kin.w_foot, down_b)
        trust = self.contact_trust(inp.foot_force)
        p_rel_w = r_c @ R.T  # (4, 3) R r_i
        dp_rel_w = -((np.cross(omega, r_c) + dr_c) @ R.T)  # base velocity implied by each foot
        force = np.maximum(0.0, np.asarray(inp.foot_force, float))
        if cfg.foot_compliance > 0 and self._force_prev is not None:
            # the contact point sinks at -c dF/dt: the base moves with it
            dp_rel_w[:, 2] -= cfg.foot_compliance * (force - self._force_prev) / cfg.dt
        self._force_prev = force

        if not self.initialised:
            h = cfg.initial_height
            self.x[0:3] = [0.0, 0.0, cfg.ground_height - float(np.min(p_rel_w[:, 2])) if h is None else h]
            self.x[3:6] = 0.0
            for i in range(4):
                self.x[6 + 3 * i : 9 + 3 * i] = self.x[0:3] + p_rel_w[i]
            self.P = np.eye(18) * 1e-3
            self.initialised = True

        a_w = R @ np.asarray(inp.accel, float) + GRAVITY
        x = self.A @ self.x + self.B @ a_w
        Qd = self.Q0.copy()
        Rd = self.R0.copy()
        y = np.empty(28)
        v0 = x[3:6]
        for i in range(4):
            s = 1.0 - trust[i]
            Qd[6 + 3 * i : 9 + 3 * i] *= 1.0 + s * cfg.swing_noise_factor
            Rd[3 * i : 3 * i + 3] *= 1.0 + s * cfg.swing_noise_factor
            Rd[12 + 3 * i : 15 + 3 * i] *= 1.0 + s * cfg.swing_noise_factor
            Rd[24 + i] *= 1.0 + s * cfg.swing_noise_factor
            y[3 * i : 3 * i + 3] = -p_rel_w[i]
            y[12 + 3 * i : 15 + 3 * i] = (1.0 - trust[i]) * v0 + trust[i] * dp_rel_w[i]
            z_ground = cfg.ground_height - cfg.foot_compliance * max(0.0, float(inp.foot_force[i]))
            y[24 + i] = (1.0 - trust[i]) * x[8 + 3 * i] + trust[i] * z_ground
        P = self.A @ self.P @ self.A.T + np.diag(Qd)
        C = self.C
        S = C @ P @ C.T + np.diag(Rd)
        K = np.linalg.solve(S, C @ P).T  # P C^T S^-1 (S symmetric)
        x = x + K @ (y - C @ x)
        P = (np.eye(18) - K @ C) @ P
        self.P = 0.5 * (P + P.T)
        self.x = x
        self.updates += 1
        wsum = float(trust.sum())
        if wsum > 1e-6:
            leg_v = (trust[:, None] * dp_rel_w).sum(0) / wsum
            leg_h = float((trust * (cfg.ground_height - p_rel_w[:, 2])).sum() / wsum)
        else:
            leg_v, leg_h = np.full(3, np.nan), float("nan")
        return BaseEstimate(
            position=x[0:3].copy(),
            quat=quat,
            lin_vel=x[3:6].copy(),
            ang_vel=omega.copy(),
            contact_trust=trust,
            foot_positions=x[6:].reshape(4, 3).copy(),
            leg_odometry_vel=leg_v,
            leg_odometry_height=leg_h,
        )
