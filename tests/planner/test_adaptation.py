import numpy as np

from services.planner.core.adaptation import is_commanding, pgd_cost, pgd_gradient, pgd_update, project_theta
from services.planner.core.models import BoltzmannOperator, predicted_human_action


def test_implicit_gradient_matches_resolving_phi(rng, lab, random_case):
    th = np.array([0.4, 5.0, 2.0, 2.0])
    for _ in range(8):
        x, _, g, o = random_case(rng, lab)
        u = predicted_human_action(x, th, g, o, 0.1)
        _, du = pgd_gradient(x, u, np.zeros(2), th, g, o, 0.1, (0.01, 0.01))
        for i in range(4):
            e = np.zeros(4)
            e[i] = 1e-6
            up = predicted_human_action(x, th + e, g, o, 0.1, u0=u)
            um = predicted_human_action(x, th - e, g, o, 0.1, u0=u)
            assert np.allclose(du[:, i], (up - um) / 2e-6, rtol=1e-4, atol=1e-7)


def test_pgd_gradient_is_gradient_of_cost(rng, lab, random_case):
    th = np.array([0.4, 5.0, 2.0, 2.0])
    x, _, g, o = random_case(rng, lab)
    u_meas = np.array([0.3, -0.2])
    grad, _ = pgd_gradient(x, predicted_human_action(x, th, g, o, 0.1), u_meas, th, g, o, 0.1, (0.01, 0.02))
    fd = np.zeros(4)
    for i in range(4):
        e = np.zeros(4)
        e[i] = 1e-6
        jp = pgd_cost(predicted_human_action(x, th + e, g, o, 0.1), u_meas, (0.01, 0.02))
        jm = pgd_cost(predicted_human_action(x, th - e, g, o, 0.1), u_meas, (0.01, 0.02))
        fd[i] = (jp - jm) / 2e-6
    assert np.allclose(grad, fd, rtol=1e-4, atol=1e-10)


def test_projection_keeps_parameters_positive():
    lo, hi = (0.01, 0.01, 0.01, 0.001), (50.0,) * 4
    out = project_theta([-1.0, 100.0, 0.5, 0.0], lo, hi)
    assert np.allclose(out, [0.01, 50.0, 0.5, 0.001])


def test_commanding_needs_deadman_and_threshold():
    assert not is_commanding((0.3, 0.0), False, 0.02)
    assert not is_commanding((0.005, 0.005), True, 0.02)
    assert is_commanding((0.1, 0.0), True, 0.02)


def test_long_run_drives_pgd_cost_down(lab):
    """Operator with theta = (4, 1, 0.5, 0.05) driving; PGD (19) from the paper's theta0."""
    true = (4.0, 1.0, 0.5, 0.05)
    op = BoltzmannOperator(true, beta=1e4, seed=1)  # nearly rational: the cost is the model error
    g, o = np.array(lab.goal.pose), lab.obstacles_array()
    th = np.array([0.4, 5.0, 2.0, 2.0])
    rng = np.random.default_rng(5)
    costs = []
    for _ in range(1500):
        x = np.array([rng.uniform(0.5, 3.0), rng.uniform(1.0, 4.4), rng.uniform(-1.0, 1.0)])
        if np.min(np.hypot(x[0] - o[:, 0], x[1] - o[:, 1])) < 0.4:
            continue
        u_meas = np.array(op.act(x, g, o))
        u_pred = predicted_human_action(x, th, g, o, 0.1)
        st = pgd_update(x, u_pred, u_meas, th, g, o, 0.1, (0.01, 0.01), 20.0, (0.01, 0.01, 0.01, 0.001), (50.0,) * 4)
        costs.append(st.cost)
        th = st.theta
    first, last = np.mean(costs[:200]), np.mean(costs[-200:])
    assert last < 0.3 * first
    assert th[0] > 0.4 and th[3] < 2.0  # toward the operator's goal-directed values
