import casadi as ca
import numpy as np

from services.planner.core.config import PlannerConfig
from services.planner.core.models import (
    BoltzmannOperator,
    boltzmann_log_density,
    human_action_residual,
    human_residual_jacobians,
    human_value,
    predicted_human_action,
    unicycle_B,
    unicycle_step,
)
from services.planner.core.nmpc import pack_obstacles, stage_expressions


def test_unicycle_is_input_affine():
    x, u = np.array([1.0, 2.0, 0.7]), np.array([0.3, -0.5])
    assert np.allclose(unicycle_step(x, u, 0.1), x + unicycle_B(x, 0.1) @ u)


def test_phi_is_half_gradient_of_q(rng, lab, theta, random_case):
    for _ in range(20):
        x, u, g, o = random_case(rng, lab)
        grad = np.zeros(2)
        for i in range(2):
            e = np.zeros(2)
            e[i] = 1e-6
            grad[i] = (
                human_value(x, u + e, theta, g, o, 0.1, 0.5) - human_value(x, u - e, theta, g, o, 0.1, 0.5)
            ) / 2e-6
        assert np.allclose(2 * human_action_residual(x, u, theta, g, o, 0.1), grad, rtol=1e-5, atol=1e-6)


def test_phi_jacobians_match_finite_differences(rng, lab, theta, random_case):
    for _ in range(10):
        x, u, g, o = random_case(rng, lab)
        j_u, j_th = human_residual_jacobians(x, u, theta, g, o, 0.1)
        for i in range(2):
            e = np.zeros(2)
            e[i] = 1e-6
            fd = (
                human_action_residual(x, u + e, theta, g, o, 0.1) - human_action_residual(x, u - e, theta, g, o, 0.1)
            ) / 2e-6
            assert np.allclose(j_u[:, i], fd, rtol=1e-5, atol=1e-7)
        for i in range(4):
            e = np.zeros(4)
            e[i] = 1e-6
            fd = (
                human_action_residual(x, u, theta + e, g, o, 0.1) - human_action_residual(x, u, theta - e, g, o, 0.1)
            ) / 2e-6
            assert np.allclose(j_th[:, i], fd, rtol=1e-5, atol=1e-8)


def test_nlp_stage_uses_the_same_phi(rng, lab, theta, random_case):
    cfg = PlannerConfig()
    xs, us, pc = ca.SX.sym("x", 3), ca.SX.sym("u", 5), ca.SX.sym("p", 8 + 4 * cfg.max_obstacles)
    xr = ca.SX.sym("r", 3)
    fx, phi, ineq, e = stage_expressions(cfg, xs, us, pc, xr)
    f = ca.Function("f", [xs, us, pc, xr], [fx, phi, ineq])
    for _ in range(10):
        x, u, g, o = random_case(rng, lab)
        slots, active = pack_obstacles(o, cfg.max_obstacles)
        p = np.concatenate([theta, g, [0.35], slots.ravel(), active])
        ur = np.array([0.1, -0.2])
        fxv, phiv, _ = f(x, np.r_[ur, u, 0.0], p, np.zeros(3))
        assert np.allclose(np.asarray(phiv).ravel(), human_action_residual(x, u, theta, g, o, 0.1), atol=1e-12)
        assert np.allclose(np.asarray(fxv).ravel(), unicycle_step(x, 0.35 * ur + 0.65 * u, 0.1))


def test_predicted_human_action_solves_phi(rng, lab, theta, random_case):
    for _ in range(10):
        x, _, g, o = random_case(rng, lab)
        u = predicted_human_action(x, theta, g, o, 0.1)
        assert np.max(np.abs(human_action_residual(x, u, theta, g, o, 0.1))) < 1e-9


def test_boltzmann_density_normalised(lab, theta):
    """(4) integrates to one over the box; (5) is separable, so the 2-D integral is a product."""
    x, g, o = np.array([1.0, 2.0, 0.3]), np.array(lab.goal.pose), lab.obstacles_array()
    vg, wg = np.linspace(-0.4, 0.4, 1601), np.linspace(-0.8, 0.8, 1601)
    v0, w0 = 0.35, -0.05
    pv = np.exp([boltzmann_log_density((v, w0), x, theta, g, o, 100.0, 0.1, 0.5) for v in vg])
    pw = np.exp([boltzmann_log_density((v0, w), x, theta, g, o, 100.0, 0.1, 0.5) for w in wg])
    p00 = np.exp(boltzmann_log_density((v0, w0), x, theta, g, o, 100.0, 0.1, 0.5))
    assert abs(np.trapezoid(pv, vg) * np.trapezoid(pw, wg) / p00 - 1.0) < 5e-3  # quadrature of a peaked density


def test_boltzmann_sampler_seeded_in_box_and_matches_density(lab, theta):
    x, g, o = np.array([1.0, 2.0, 0.3]), np.array(lab.goal.pose), lab.obstacles_array()
    a = BoltzmannOperator(tuple(theta), 100.0, seed=3)
    b = BoltzmannOperator(tuple(theta), 100.0, seed=3)
    sa = np.array([a.act(x, g, o) for _ in range(600)])
    sb = np.array([b.act(x, g, o) for _ in range(600)])
    assert np.array_equal(sa, sb)
    assert np.all(np.abs(sa[:, 0]) <= 0.4) and np.all(np.abs(sa[:, 1]) <= 0.8)
    # mean of omega under the density (separable: a 1-D quadrature)
    wg = np.linspace(-0.8, 0.8, 801)
    lw = np.array([boltzmann_log_density((0.0, w), x, theta, g, o, 100.0, 0.1, 0.5) for w in wg])
    pw = np.exp(lw - lw.max())
    mean_w = np.trapezoid(pw * wg, wg) / np.trapezoid(pw, wg)
    sd_w = np.sqrt(np.trapezoid(pw * (wg - mean_w) ** 2, wg) / np.trapezoid(pw, wg))
    assert abs(sa[:, 1].mean() - mean_w) < 4 * sd_w / np.sqrt(len(sa))
    assert abs(sa[:, 1].std() - sd_w) < 0.1 * sd_w
    mode = a.mode_action(x, g, o)
    assert abs(mode[1] - wg[np.argmax(lw)]) < 2.5e-3  # two grids (2001 and 801 points)
