"""What the adaptation can learn: the stationarity condition (6) fixes theta only up to scale."""

import numpy as np

from bench.experiment_adaptation import TRUE_THETA, information_matrix, oscillation_index, run_one
from services.common.scenario import load_scenario
from services.planner.core.models import predicted_human_action


def test_predicted_action_is_invariant_to_the_scale_of_theta(rng, lab, random_case):
    th = np.array(TRUE_THETA)
    for _ in range(10):
        x, _, g, o = random_case(rng, lab)
        u1 = predicted_human_action(x, th, g, o[:, :2], 0.1)
        u2 = predicted_human_action(x, 7.3 * th, g, o[:, :2], 0.1, u0=u1)
        assert np.allclose(u1, u2, atol=1e-9)


def test_information_matrix_is_singular_along_theta(rng, lab, random_case):
    xs, us = [], []
    for _ in range(20):
        x, u, _, _ = random_case(rng, lab)
        xs.append(x)
        us.append(u)
    lab = load_scenario("lab_gA")
    F = information_matrix(np.array(xs), np.array(us), np.array(lab.goal.pose), lab.obstacles_array())
    w, v = np.linalg.eigh(F)
    th = np.array(TRUE_THETA) / np.linalg.norm(TRUE_THETA)
    assert w[0] < 1e-9 * w[-1]  # one direction carries no information
    assert abs(v[:, 0] @ th) > 0.999  # and it is theta itself (its scale)
    assert w[1] > 1e-6 * w[-1]  # the other three are seen


def test_oscillation_index():
    assert oscillation_index(np.array([0.0, 1.0, 2.0])) == 1.0
    assert oscillation_index(np.array([0.0, 2.0, 1.0])) == 3.0
    assert oscillation_index(np.array([1.0, 1.0])) == 1.0
    assert oscillation_index(np.array([0.0, 1.0, 0.0])) == float("inf")


def test_a_short_run_reports_real_series():
    r = run_one((1.0, "paper", 3.0, 0))
    assert len(r["t"]) == 30 and len(r["theta"]) == 30
    assert r["theta_final"] != list(r["theta"][0]) or r["adapting_fraction"] == 0.0
    assert r["direction_error_deg_initial"] > 0 and np.isfinite(r["rms_err_first"])
