"""Rotations and rigid transforms, once for the whole project: SO(3), SE(3) and SE(2).

Conventions: quaternions are (w, x, y, z), Hamilton product, active rotations that map
body coordinates to world coordinates (``p_world = R p_body``); roll-pitch-yaw are ZYX
Euler angles, ``R = Rz(yaw) Ry(pitch) Rx(roll)``; transforms are 4x4 homogeneous
matrices; planar poses are (x [m], y [m], yaw [rad]); angles are wrapped to [-pi, pi).

Tested once (tests/common/test_geometry.py) against finite differences and round trips.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, cast, overload

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "wrap_angle",
    "quat_to_matrix",
    "quats_to_matrices",
    "matrix_to_quat",
    "quat_multiply",
    "quat_from_rotvec",
    "yaw_quat",
    "yaw_of_quat",
    "roll_pitch_of_quat",
    "quat_to_rpy",
    "rpy_to_matrix",
    "yaw_of_matrix",
    "matrix_from_xyz_quat",
    "pose_to_matrix",
    "planar_from_matrix",
    "matrix_from_planar",
    "twist_from_velocities",
    "se3_exp_points",
]


@overload
def wrap_angle(a: float) -> float: ...
@overload
def wrap_angle(a: NDArray[np.float64]) -> NDArray[np.float64]: ...
@overload
def wrap_angle(a: Any) -> Any: ...
def wrap_angle(a: Any) -> Any:
    """Angle wrapped to [-pi, pi) [rad]: a float for a number, an array for an array."""
    if isinstance(a, (float, int)):
        return (a + math.pi) % (2.0 * math.pi) - math.pi
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi


def quat_to_matrix(q: ArrayLike) -> NDArray[np.float64]:
    """Rotation matrix of a unit quaternion (w, x, y, z); the quaternion is normalised first."""
    w, x, y, z = np.asarray(q, dtype=float) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def matrix_to_quat(R: NDArray[np.float64]) -> NDArray[np.float64]:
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
    out = np.array(q)
    return out if out[0] >= 0 else -out


def quats_to_matrices(q: NDArray[np.float64]) -> NDArray[np.float64]:
    """(n, 4) quaternions (w, x, y, z) -> (n, 3, 3) rotation matrices; each is normalised first."""
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    r = np.empty((q.shape[0], 3, 3))
    r[:, 0, 0] = 1 - 2 * (y * y + z * z)
    r[:, 0, 1] = 2 * (x * y - w * z)
    r[:, 0, 2] = 2 * (x * z + w * y)
    r[:, 1, 0] = 2 * (x * y + w * z)
    r[:, 1, 1] = 1 - 2 * (x * x + z * z)
    r[:, 1, 2] = 2 * (y * z - w * x)
    r[:, 2, 0] = 2 * (x * z - w * y)
    r[:, 2, 1] = 2 * (y * z + w * x)
    r[:, 2, 2] = 1 - 2 * (x * x + y * y)
    return r


def quat_multiply(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """Hamilton product a b of (w, x, y, z) quaternions (rotate by b, then by a)."""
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


def quat_from_rotvec(rv: ArrayLike) -> NDArray[np.float64]:
    """Unit quaternion of the rotation vector ``rv`` (axis times angle [rad])."""
    x, y, z = (float(v) for v in np.asarray(rv, dtype=float).reshape(3))
    a = math.sqrt(x * x + y * y + z * z)
    if a < 1e-12:
        k = 1.0 / math.sqrt(1.0 + 0.25 * a * a)
        return np.array([k, 0.5 * x * k, 0.5 * y * k, 0.5 * z * k])
    s = math.sin(a / 2) / a
    return np.array([math.cos(a / 2), s * x, s * y, s * z])


def yaw_quat(yaw: float) -> NDArray[np.float64]:
    """Quaternion of a rotation by ``yaw`` [rad] about the world z axis."""
    return np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])


def yaw_of_quat(q: ArrayLike) -> float:
    """Heading [rad] of a unit quaternion: the yaw of its ZYX Euler angles."""
    w, x, y, z = cast("Sequence[float]", q)
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def roll_pitch_of_quat(q: ArrayLike) -> tuple[float, float]:
    """Roll and pitch [rad] of a unit quaternion (ZYX Euler angles)."""
    w, x, y, z = cast("Sequence[float]", q)
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    return roll, pitch


def quat_to_rpy(q: ArrayLike) -> NDArray[np.float64]:
    """(w, x, y, z) -> ZYX roll, pitch, yaw [rad] as an array (vectorisable over numpy scalars)."""
    w, x, y, z = cast("Sequence[Any]", q)
    roll = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2.0 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return np.array([roll, pitch, yaw])


def rpy_to_matrix(rpy: ArrayLike) -> NDArray[np.float64]:
    """R = Rz(yaw) Ry(pitch) Rx(roll), world <- body."""
    # in double precision on Python floats: the same IEEE operations as on numpy scalars, a few
    # times cheaper (the 500 Hz WBC builds several a tick)
    r, p, y = (float(a) for a in cast("Sequence[Any]", rpy))
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def matrix_from_xyz_quat(p: ArrayLike, q: ArrayLike) -> NDArray[np.float64]:
    """4x4 transform from a translation [m] and a quaternion (w, x, y, z)."""
    T = np.eye(4)
    T[:3, :3] = quat_to_matrix(q)
    T[:3, 3] = np.asarray(p, dtype=float)
    return T


def pose_to_matrix(pose7: ArrayLike) -> NDArray[np.float64]:
    """4x4 transform from ``x y z qw qx qy qz`` (the LidarScan.sensor_in_base layout)."""
    pose = np.asarray(pose7, dtype=float).reshape(7)
    return matrix_from_xyz_quat(pose[:3], pose[3:])


def yaw_of_matrix(R: NDArray[np.float64]) -> float:
    """Heading of a rotation matrix: the angle of its x axis in the world xy plane [rad]."""
    return math.atan2(R[1, 0], R[0, 0])


def planar_from_matrix(T: NDArray[np.float64]) -> tuple[float, float, float]:
    """(x [m], y [m], yaw [rad]) of a 4x4 transform."""
    return float(T[0, 3]), float(T[1, 3]), yaw_of_matrix(T[:3, :3])


def matrix_from_planar(x: float, y: float, yaw: float, z: float = 0.0) -> NDArray[np.float64]:
    """4x4 transform of a planar pose at height z [m]."""
    c, s = math.cos(yaw), math.sin(yaw)
    T = np.eye(4)
    T[:2, :2] = [[c, -s], [s, c]]
    T[:3, 3] = (x, y, z)
    return T


def twist_from_velocities(
    R_wb: NDArray[np.float64], lin_vel_world: ArrayLike, ang_vel_base: ArrayLike
) -> NDArray[np.float64]:
    """Body twist (v_body [m/s], omega_body [rad/s]) as a 6-vector from BaseState velocities."""
    v_b = R_wb.T @ np.asarray(lin_vel_world, dtype=float)
    return np.concatenate([v_b, np.asarray(ang_vel_base, dtype=float)])


def se3_exp_points(xi: NDArray[np.float64], dt: ArrayLike, points: ArrayLike) -> NDArray[np.float64]:
    """Apply exp(dt_i * xi^) to each point p_i (constant body twist xi, per-point time dt_i [s]).

    ``xi`` = (v, omega) in the body frame; exact SE(3) exponential (Rodrigues + V matrix),
    vectorised over points. Returns an (N, 3) float64 array.
    """
    v = xi[:3]
    w = xi[3:]
    dts = np.asarray(dt, dtype=float).reshape(-1, 1)
    phi = dts * w  # (N, 3) rotation vectors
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
    u = dts * v
    a = np.where(small, 0.5, (1 - cos_t) / ths**2)
    b = np.where(small, 1.0 / 6.0, (th - sin_t) / ths**3)
    pxu = np.cross(phi, u)
    Vu = u + a * pxu + b * np.cross(phi, pxu)
    return Rp + Vu
