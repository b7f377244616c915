import numpy as np
from scipy.linalg import expm

from services.common.geometry import matrix_to_quat, quat_to_matrix, se3_exp_points


def _hat(xi):
    v, w = xi[:3], xi[3:]
    W = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
    M = np.zeros((4, 4))
    M[:3, :3] = W
    M[:3, 3] = v
    return M


def test_se3_exp_points_matches_matrix_exponential():
    rng = np.random.default_rng(1)
    xi = rng.normal(size=6)
    dt = rng.uniform(-0.1, 0.0, 20)
    p = rng.normal(size=(20, 3))
    got = se3_exp_points(xi, dt, p)
    for i in range(20):
        T = expm(_hat(xi) * dt[i])
        np.testing.assert_allclose(got[i], T[:3, :3] @ p[i] + T[:3, 3], atol=1e-12)


def test_se3_exp_points_zero_rotation():
    xi = np.array([0.3, -0.1, 0.0, 0.0, 0.0, 0.0])
    p = np.ones((3, 3))
    got = se3_exp_points(xi, np.array([0.0, -0.05, -0.1]), p)
    np.testing.assert_allclose(got[2], p[2] - 0.1 * xi[:3])


def test_quaternion_round_trip():
    rng = np.random.default_rng(2)
    for _ in range(20):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        q = q if q[0] >= 0 else -q
        np.testing.assert_allclose(matrix_to_quat(quat_to_matrix(q)), q, atol=1e-10)
