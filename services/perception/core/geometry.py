"""Rigid-body helpers on 4x4 homogeneous transforms and (w, x, y, z) quaternions."""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "quat_to_rot",
    "rot_to_quat",
    "pose_to_matrix",
    "matrix_from_xyz_quat",
    "planar_from_matrix",
    "matrix_from_planar",
    "se3_exp_points",
    "twist_from_velocities",
    "wrap_angle",
    "yaw_from_rot",
]


def wrap_angle(a: float) -> float:
    """Angle wrapped to [-pi, pi) [rad]."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def quat_to_rot(q) -> np.ndarray:
    """Rotation matrix of a unit quaternion (w, x, y, z); the quaternion is normalised first."""
    w, x, y, z = np.asarray(q, dtype=float) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def rot_to_quat(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of a rotation matrix, w >= 0."""
    t = np.trace(R)
    if t > 0:
        s = math.sqrt(t + 1.0) * 2
        q = [0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s]
    else:
        i = int(np.argmax(np.diag(R)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = math.sqrt(1.0 + R[i, i] - R[j, j] - R[k, k]) * 2
        q = [0.0, 0.0, 0.0, 0.0]
        q[0] = (R[k, j] - R[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (R[j, i] + R[i, j]) / s
        q[1 + k] = (R[k, i] + R[i, k]) / s
    q = np.array(q)
    return q if q[0] >= 0 else -q


def matrix_from_xyz_quat(p, q) -> np.ndarray:
    """4x4 transform from a translation [m] and a quaternion (w, x, y, z)."""
    T = np.eye(4)
    T[:3, :3] = quat_to_rot(q)
    T[:3, 3] = np.asarray(p, dtype=float)
    return T


def pose_to_matrix(pose7) -> np.ndarray:
    """4x4 transform from ``x y z qw qx qy qz`` (the LidarScan.sensor_in_base layout)."""
    pose7 = np.asarray(pose7, dtype=float).reshape(7)
    return matrix_from_xyz_quat(pose7[:3], pose7[3:])


def yaw_from_rot(R: np.ndarray) -> float:
    """Heading of a rotation matrix: the angle of its x axis in the world xy plane [rad]."""
    return math.atan2(R[1, 0], R[0, 0])


def planar_from_matrix(T: np.ndarray) -> tuple[float, float, float]:
    """(x [m], y [m], yaw [rad]) of a 4x4 transform."""
    return float(T[0, 3]), float(T[1, 3]), yaw_from_rot(T[:3, :3])


def matrix_from_planar(x: float, y: float, yaw: float, z: float = 0.0) -> np.ndarray:
    """4x4 transform of a planar pose at height z [m]."""
    c, s = math.cos(yaw), math.sin(yaw)
    T = np.eye(4)
    T[:2, :2] = [[c, -s], [s, c]]
    T[:3, 3] = (x, y, z)
    return T


def twist_from_velocities(R_wb: np.ndarray, lin_vel_world, ang_vel_base) -> np.ndarray:
    """Body twist (v_body [m/s], omega_body [rad/s]) as a 6-vector from BaseState velocities."""
    v_b = R_wb.T @ np.asarray(lin_vel_world, dtype=float)
    return np.concatenate([v_b, np.asarray(ang_vel_base, dtype=float)])


def se3_exp_points(xi: np.ndarray, dt: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply exp(dt_i * xi^) to each point p_i (constant body twist xi, per-point time dt_i [s]).

    ``xi`` = (v, omega) in the body frame; exact SE(3) exponential (Rodrigues + V matrix),
    vectorised over points. Returns an (N, 3) float64 array.
    """
    v = xi[:3]
    w = xi[3:]
    dt = np.asarray(dt, dtype=float).reshape(-1, 1)
    phi = dt * w  # (N, 3) rotation vectors
    th = np.linalg.norm(phi, axis=1, keepdims=True)
    small = th < 1e-9
    ths = np.where(small, 1.0, th)
    k = phi / ths
    sin_t, cos_t = np.sin(th), np.cos(th)
    p = np.asarray(points, dtype=float)
    # R p  (Rodrigues)
    kxp = np.cross(k, p)
    kdp = np.sum(k * p, axis=1, keepdims=True)
    Rp = np.where(small, p + np.cross(phi, p), p * cos_t + kxp * sin_t + k * kdp * (1 - cos_t))
    # V (dt v): V = I + (1 - cos)/th^2 [phi]x + (th - sin)/th^3 [phi]x^2
    u = dt * v
    a = np.where(small, 0.5, (1 - cos_t) / ths**2)
    b = np.where(small, 1.0 / 6.0, (th - sin_t) / ths**3)
    pxu = np.cross(phi, u)
    Vu = u + a * pxu + b * np.cross(phi, pxu)
    return Rp + Vu
