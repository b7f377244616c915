"""services/common/geometry.py against finite differences, matrix exponentials and round trips."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy.linalg import expm

from services.common.geometry import (
    matrix_from_planar,
    matrix_from_xyz_quat,
    matrix_to_quat,
    planar_from_matrix,
    pose_to_matrix,
    quat_from_rotvec,
    quat_multiply,
    quat_to_matrix,
    quat_to_rpy,
    quats_to_matrices,
    roll_pitch_of_quat,
    rpy_to_matrix,
    se3_exp_points,
    twist_from_velocities,
    wrap_angle,
    yaw_of_matrix,
    yaw_of_quat,
    yaw_quat,
)

H = 1e-6  # finite-difference step [s]


def _skew(w):
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def _hat(xi):
    M = np.zeros((4, 4))
    M[:3, :3] = _skew(xi[3:])
    M[:3, 3] = xi[:3]
    return M


def _unit_quats(n, seed):
    q = np.random.default_rng(seed).normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return q * np.where(q[:, :1] >= 0, 1.0, -1.0)


def _same_rotation(q1, q2, atol):
    """q and -q are the same rotation."""
    return np.allclose(q1, q2, atol=atol) or np.allclose(q1, -q2, atol=atol)


def _axis_rotation(axis, angle):
    return expm(_skew(np.asarray(axis, dtype=float) * angle))


# ---------------------------------------------------------------------------------------
# SO(3): derivatives


def test_world_angular_velocity_is_the_derivative_of_a_left_rotation():
    """d/dt R(exp(w t) q) at t = 0 is [w]x R (w in the world frame)."""
    rng = np.random.default_rng(3)
    for q in _unit_quats(10, 4):
        w = rng.normal(size=3)
        R = quat_to_matrix(q)

        def R_of(t, w=w, q=q):
            return quat_to_matrix(quat_multiply(quat_from_rotvec(w * t), q))

        dR = (R_of(H) - R_of(-H)) / (2 * H)
        np.testing.assert_allclose(dR, _skew(w) @ R, atol=1e-8)


def test_body_angular_velocity_is_the_derivative_of_a_right_rotation():
    """d/dt R(q exp(w t)) at t = 0 is R [w]x (w in the body frame)."""
    rng = np.random.default_rng(5)
    for q in _unit_quats(10, 6):
        w = rng.normal(size=3)

        def R_of(t, w=w, q=q):
            return quat_to_matrix(quat_multiply(q, quat_from_rotvec(w * t)))

        dR = (R_of(H) - R_of(-H)) / (2 * H)
        np.testing.assert_allclose(dR, quat_to_matrix(q) @ _skew(w), atol=1e-8)


def test_quat_from_rotvec_is_the_matrix_exponential():
    rng = np.random.default_rng(7)
    for rv in [*rng.normal(size=(10, 3)) * 2.0, np.array([1e-13, -2e-13, 0.0]), np.zeros(3)]:
        q = quat_from_rotvec(rv)
        assert np.linalg.norm(q) == pytest.approx(1.0, abs=1e-15)
        np.testing.assert_allclose(quat_to_matrix(q), expm(_skew(rv)), atol=1e-12)


def test_quat_multiply_composes_rotations():
    qs = _unit_quats(20, 8)
    for a, b in zip(qs[:10], qs[10:], strict=True):
        np.testing.assert_allclose(
            quat_to_matrix(quat_multiply(a, b)), quat_to_matrix(a) @ quat_to_matrix(b), atol=1e-12
        )


def test_se3_exp_points_matches_matrix_exponential():
    rng = np.random.default_rng(1)
    xi = rng.normal(size=6)
    dt = rng.uniform(-0.1, 0.0, 20)
    p = rng.normal(size=(20, 3))
    got = se3_exp_points(xi, dt, p)
    for i in range(20):
        T = expm(_hat(xi) * dt[i])
        np.testing.assert_allclose(got[i], T[:3, :3] @ p[i] + T[:3, 3], atol=1e-12)


def test_se3_exp_points_small_rotation_branch_matches_matrix_exponential():
    xi = np.array([0.4, -0.2, 0.1, 1e-9, -2e-9, 3e-9])
    dt = np.array([-0.1, -0.01, 0.0])
    p = np.array([[1.0, 2.0, 3.0], [-1.0, 0.5, 0.0], [0.3, 0.3, 0.3]])
    got = se3_exp_points(xi, dt, p)
    for i in range(3):
        T = expm(_hat(xi) * dt[i])
        np.testing.assert_allclose(got[i], T[:3, :3] @ p[i] + T[:3, 3], atol=1e-14)


def test_se3_exp_points_derivative_at_zero_is_the_twist():
    """d/dt exp(t xi^) p at t = 0 is v + w x p."""
    rng = np.random.default_rng(9)
    xi = rng.normal(size=6)
    p = rng.normal(size=(5, 3))
    dp = (se3_exp_points(xi, np.full(5, H), p) - se3_exp_points(xi, np.full(5, -H), p)) / (2 * H)
    np.testing.assert_allclose(dp, xi[:3] + np.cross(xi[3:], p), atol=1e-8)


def test_se3_exp_points_zero_rotation():
    xi = np.array([0.3, -0.1, 0.0, 0.0, 0.0, 0.0])
    p = np.ones((3, 3))
    got = se3_exp_points(xi, np.array([0.0, -0.05, -0.1]), p)
    np.testing.assert_allclose(got[0], p[0])
    np.testing.assert_allclose(got[2], p[2] - 0.1 * xi[:3])


# ---------------------------------------------------------------------------------------
# SO(3): conversions and round trips


def test_quaternion_round_trip():
    for q in _unit_quats(50, 2):
        np.testing.assert_allclose(matrix_to_quat(quat_to_matrix(q)), q, atol=1e-10)


@pytest.mark.parametrize("axis", [0, 1, 2])
@pytest.mark.parametrize("angle", [2 * math.pi / 3, 2.5, 3.0, math.pi - 1e-6, math.pi - 1e-12, math.pi])
def test_matrix_to_quat_branches_near_pi(axis, angle):
    """trace <= 0: the branch of the largest diagonal element, including half turns."""
    rng = np.random.default_rng(axis)
    n = np.eye(3)[axis] + 0.2 * rng.normal(size=3)  # dominated by one coordinate axis
    n /= np.linalg.norm(n)
    R = _axis_rotation(n, angle)
    assert np.trace(R) <= 1e-12 and int(np.argmax(np.diag(R))) == axis
    q = matrix_to_quat(R)
    assert q[0] >= 0 and np.linalg.norm(q) == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(quat_to_matrix(q), R, atol=1e-12)
    want = np.concatenate([[math.cos(angle / 2)], math.sin(angle / 2) * n])
    assert _same_rotation(q, want, atol=1e-10)


def test_matrix_to_quat_positive_trace_branch_and_identity():
    np.testing.assert_array_equal(matrix_to_quat(np.eye(3)), [1.0, 0.0, 0.0, 0.0])
    R = _axis_rotation([0.3, -0.5, 0.8], 1.0)
    assert np.trace(R) > 0
    np.testing.assert_allclose(quat_to_matrix(matrix_to_quat(R)), R, atol=1e-12)


def test_quats_to_matrices_matches_quat_to_matrix():
    q = np.random.default_rng(10).normal(size=(30, 4)) * 3.0  # not normalised: both normalise
    got = quats_to_matrices(q)
    assert got.shape == (30, 3, 3)
    for qi, Ri in zip(q, got, strict=True):
        np.testing.assert_allclose(Ri, quat_to_matrix(qi), atol=1e-15)


def test_quat_to_matrix_normalises():
    q = _unit_quats(1, 11)[0]
    np.testing.assert_allclose(quat_to_matrix(5.0 * q), quat_to_matrix(q), atol=1e-15)


def _rpy_samples(n, seed):
    rng = np.random.default_rng(seed)
    return np.column_stack(
        [rng.uniform(-math.pi, math.pi, n), rng.uniform(-1.5, 1.5, n), rng.uniform(-math.pi, math.pi, n)]
    )


def test_rpy_to_matrix_is_z_y_x():
    for r, p, y in _rpy_samples(10, 12):
        want = _axis_rotation([0, 0, 1], y) @ _axis_rotation([0, 1, 0], p) @ _axis_rotation([1, 0, 0], r)
        np.testing.assert_allclose(rpy_to_matrix((r, p, y)), want, atol=1e-12)


def test_rpy_to_matrix_and_quat_to_rpy_round_trip():
    for rpy in _rpy_samples(50, 13):
        q = matrix_to_quat(rpy_to_matrix(rpy))
        np.testing.assert_allclose(quat_to_rpy(q), rpy, atol=1e-10)


def test_quat_to_rpy_of_an_rpy_quaternion():
    for r, p, y in _rpy_samples(50, 14):
        q = quat_multiply(yaw_quat(y), quat_multiply(quat_from_rotvec([0, p, 0]), quat_from_rotvec([r, 0, 0])))
        np.testing.assert_allclose(quat_to_rpy(q), (r, p, y), atol=1e-10)
        roll, pitch = roll_pitch_of_quat(q)
        assert (roll, pitch) == pytest.approx((r, p), abs=1e-10)
        assert yaw_of_quat(q) == pytest.approx(y, abs=1e-10)


def test_quat_to_rpy_clips_pitch_at_the_pole():
    q = quat_from_rotvec([0.0, math.pi / 2, 0.0]) * (1 + 1e-12)  # |2(wy - zx)| a hair above 1
    assert quat_to_rpy(q)[1] == pytest.approx(math.pi / 2)
    assert roll_pitch_of_quat(q)[1] == pytest.approx(math.pi / 2)


@given(st.floats(-20.0, 20.0))
def test_yaw_quat_and_yaw_of_quat(yaw):
    q = yaw_quat(yaw)
    np.testing.assert_allclose(q, quat_from_rotvec([0.0, 0.0, yaw]), atol=1e-15)
    assert -math.pi <= yaw_of_quat(q) <= math.pi
    assert wrap_angle(yaw_of_quat(q) - yaw) == pytest.approx(0.0, abs=1e-12)
    assert yaw_of_matrix(quat_to_matrix(q)) == pytest.approx(yaw_of_quat(q), abs=1e-12)


# ---------------------------------------------------------------------------------------
# angles


@given(st.floats(-1e4, 1e4))
def test_wrap_angle_range_and_value(a):
    w = wrap_angle(a)
    assert isinstance(w, float)
    assert -math.pi <= w < math.pi
    assert math.cos(w) == pytest.approx(math.cos(a), abs=1e-9)
    assert math.sin(w) == pytest.approx(math.sin(a), abs=1e-9)


def test_wrap_angle_scalar_and_array_agree():
    a = np.concatenate([np.random.default_rng(15).uniform(-50, 50, 200), [-math.pi, math.pi, 0.0, 3 * math.pi]])
    arr = wrap_angle(a)
    assert isinstance(arr, np.ndarray) and arr.shape == a.shape
    assert np.all(arr >= -math.pi) and np.all(arr < math.pi)
    np.testing.assert_array_equal(arr, [wrap_angle(float(x)) for x in a])
    np.testing.assert_array_equal(wrap_angle(list(a)), arr)
    assert wrap_angle(math.pi) == -math.pi and wrap_angle(1) == pytest.approx(1.0)


# ---------------------------------------------------------------------------------------
# SE(3) and SE(2)


def test_pose_and_planar_transforms():
    q = _unit_quats(1, 16)[0]
    T = matrix_from_xyz_quat([1.0, 2.0, 3.0], q)
    np.testing.assert_array_equal(T, pose_to_matrix([1.0, 2.0, 3.0, *q]))
    np.testing.assert_array_equal(T[3], [0, 0, 0, 1])
    np.testing.assert_allclose(T[:3, :3], quat_to_matrix(q))

    T2 = matrix_from_planar(1.5, -0.5, 2.0, z=0.3)
    x, y, yaw = planar_from_matrix(T2)
    assert (x, y, yaw) == pytest.approx((1.5, -0.5, 2.0))
    assert T2[2, 3] == 0.3
    np.testing.assert_allclose(T2[:3, :3], quat_to_matrix(yaw_quat(2.0)), atol=1e-15)


def test_twist_from_velocities():
    R = quat_to_matrix(_unit_quats(1, 17)[0])
    v_world = np.array([0.5, -0.2, 0.1])
    tw = twist_from_velocities(R, v_world, [0.0, 0.1, 0.2])
    np.testing.assert_allclose(R @ tw[:3], v_world, atol=1e-15)
    np.testing.assert_array_equal(tw[3:], [0.0, 0.1, 0.2])
