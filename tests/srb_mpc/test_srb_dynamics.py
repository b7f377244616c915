"""SRB dynamics (services/srb_mpc/core/srb_model.py): Jacobians vs finite differences, free fall."""

import casadi as ca
import numpy as np
import pytest

from services.common.geometry import quat_to_rpy, rpy_to_matrix
from services.srb_mpc.core.srb_model import SRBParams, srb_continuous, srb_step_function


@pytest.fixture
def params():
    return SRBParams(mass=15.2, inertia=(0.17, 0.0, -0.017, 0.0, 0.48, 0.0, -0.017, 0.0, 0.53))


def _random_point(rng):
    x = np.concatenate([rng.normal(0, 0.3, 3), rng.normal(0, 0.3, 3), rng.normal(0, 0.5, 3), rng.normal(0, 1.0, 3)])
    u = rng.normal(0, 40.0, 12)
    r = rng.normal(0, 0.2, 12)
    return x, u, r


def test_step_jacobians_match_finite_differences(params):
    F = srb_step_function(params, 0.025)
    x, u, r = ca.SX.sym("x", 12), ca.SX.sym("u", 12), ca.SX.sym("r", 12)
    jac = ca.Function("j", [x, u, r], [ca.jacobian(F(x, u, r), x), ca.jacobian(F(x, u, r), u)])
    rng = np.random.default_rng(0)
    for _ in range(5):
        x0, u0, r0 = _random_point(rng)
        A, B = (np.asarray(m) for m in jac(x0, u0, r0))
        eps = 1e-6
        A_fd = np.column_stack(
            [
                (np.asarray(F(x0 + eps * e, u0, r0)) - np.asarray(F(x0 - eps * e, u0, r0))).ravel() / (2 * eps)
                for e in np.eye(12)
            ]
        )
        B_fd = np.column_stack(
            [
                (np.asarray(F(x0, u0 + eps * e, r0)) - np.asarray(F(x0, u0 - eps * e, r0))).ravel() / (2 * eps)
                for e in np.eye(12)
            ]
        )
        np.testing.assert_allclose(A, A_fd, atol=1e-6)
        np.testing.assert_allclose(B, B_fd, atol=1e-6)


def test_continuous_dynamics_match_finite_differences_of_the_rotation(params):
    """rpy_dot = E^-1 w: integrating w over a tiny step must give the same rotation as R exp(w dt)."""
    f = srb_continuous(params)
    rng = np.random.default_rng(1)
    for _ in range(5):
        x0, _, r0 = _random_point(rng)
        xdot = np.asarray(f(x0, np.zeros(12), r0)).ravel()
        h = 1e-6
        R1 = rpy_to_matrix(x0[3:6] + h * xdot[3:6])
        w = x0[9:12]
        W = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
        R1_expected = (np.eye(3) + h * W) @ rpy_to_matrix(x0[3:6])
        np.testing.assert_allclose(R1, R1_expected, atol=1e-10)


def test_free_fall_is_exact(params):
    F = srb_step_function(params, 0.02)
    x = np.zeros(12)
    x[0:3] = (0.1, -0.2, 1.0)
    x[6:9] = (0.5, 0.1, 2.0)
    x0 = x.copy()
    n = 25
    for _ in range(n):
        x = np.asarray(F(x, np.zeros(12), np.zeros(12))).ravel()
    T = n * 0.02
    g = np.array([0.0, 0.0, -params.gravity])
    np.testing.assert_allclose(x[0:3], x0[0:3] + x0[6:9] * T + 0.5 * g * T**2, atol=1e-12)
    np.testing.assert_allclose(x[6:9], x0[6:9] + g * T, atol=1e-12)
    np.testing.assert_allclose(x[3:6], 0.0, atol=1e-15)


def test_gravity_balanced_by_symmetric_stance_forces(params):
    f = srb_continuous(params)
    x = np.zeros(12)
    x[2] = 0.28
    feet = np.array([[0.19, -0.14, 0.0], [0.19, 0.14, 0.0], [-0.19, -0.14, 0.0], [-0.19, 0.14, 0.0]])
    u = np.tile([0.0, 0.0, params.mass * params.gravity / 4], 4)
    xdot = np.asarray(f(x, u, feet.reshape(-1))).ravel()
    np.testing.assert_allclose(xdot, 0.0, atol=1e-12)


def test_quaternion_to_rpy_round_trip():
    rng = np.random.default_rng(2)
    for _ in range(10):
        rpy = rng.uniform([-1, -1, -3], [1, 1, 3])
        R = rpy_to_matrix(rpy)
        w = np.sqrt(max(1e-12, 1 + np.trace(R))) / 2
        q = np.array([w, (R[2, 1] - R[1, 2]) / (4 * w), (R[0, 2] - R[2, 0]) / (4 * w), (R[1, 0] - R[0, 1]) / (4 * w)])
        np.testing.assert_allclose(quat_to_rpy(q), rpy, atol=1e-9)


def test_bad_params_rejected():
    with pytest.raises(ValueError, match="mass"):
        SRBParams(mass=-1.0)
    with pytest.raises(ValueError, match="inertia"):
        SRBParams(inertia=(1.0, 0.0))
