import numpy as np
import pytest

from services.planner.core.config import PlannerConfig, PlannerConfigError
from services.planner.core.errors import PlannerInputError
from services.planner.core.nmpc import NlpLayout, build_nmpc, pack_obstacles, reference_trajectory
from services.planner.core.planner import SharedAutonomyPlanner, initial_guess
from services.planner.core.rti_native import NativeRtiSolver
from services.planner.core.solvers import IpoptSolver, constraint_violation


def test_paper_case_has_803_decision_variables(paper_cfg):
    L = NlpLayout(paper_cfg.horizon, paper_cfg.max_obstacles, True)
    assert L.n_w == 3 * 101 + 2 * 100 + 2 * 100 + 100 == 803
    prob = build_nmpc(paper_cfg)
    assert prob.w.numel() == 803


def test_config_rejects_bad_values_naming_value_and_range():
    with pytest.raises(PlannerConfigError, match=r"lambda_: 1.5 is outside \[0.0, 1.0\]"):
        PlannerConfig(lambda_=1.5)
    with pytest.raises(PlannerConfigError, match=r"theta_min\[0\]: 0.0 is outside \(0, inf\)"):
        PlannerConfig(theta_min=(0.0, 0.1, 0.1, 0.1))
    with pytest.raises(PlannerConfigError, match="mode: 'fast' is not one of shared, baseline, autonomy"):
        PlannerConfig(mode="fast")
    with pytest.raises(PlannerConfigError, match="solver: 'qp' is not one of rti, rti_hpipm, ipopt"):
        PlannerConfig(solver="qp")  # type: ignore[arg-type]
    with pytest.raises(PlannerConfigError, match=r"ts: 0.0 is outside \(0, inf\) s"):
        PlannerConfig(ts=0.0)


def test_too_many_obstacles_rejected():
    with pytest.raises(PlannerInputError, match=r"number of obstacles: 11 is outside \[0, 10\] \(max_obstacles\)"):
        pack_obstacles(np.ones((11, 3)), 10)
    with pytest.raises(PlannerInputError, match=r"obstacles\[1\]"):
        pack_obstacles([[1.0, 1.0, 0.1], [2.0, 2.0, -0.1]], 10)


def test_reference_walks_to_goal_at_nominal_speed(paper_cfg):
    ref = reference_trajectory([0.0, 0.0, 3.0], [2.0, 0.0, 1.0], paper_cfg)
    steps = np.hypot(*np.diff(ref[:, :2], axis=0).T)
    assert np.all(steps <= paper_cfg.v_ref * paper_cfg.ts + 1e-12)
    assert np.allclose(ref[-1, :2], [2.0, 0.0])
    assert np.isclose(np.cos(ref[-1, 2]), np.cos(1.0))  # goal yaw at the goal
    assert np.isclose(np.cos(ref[0, 2]), 1.0)  # heading along the segment while travelling


def test_initial_guess_satisfies_dynamics_and_phi(lab):
    cfg = PlannerConfig(horizon=30)
    prob = build_nmpc(cfg)
    x0, g, o = np.array(lab.robot.start), np.array(lab.goal.pose), lab.obstacles_array()
    w = initial_guess(cfg, prob.layout, x0, cfg.theta0, g, o, 0.35)
    p = prob.pack_params(x0, cfg.theta0, g, 0.35, o, reference_trajectory(x0, g, cfg))
    import casadi as ca

    gv = np.asarray(ca.Function("g", [prob.w, prob.p], [prob.g])(w, p)).ravel()
    for k in range(cfg.horizon):
        r = prob.layout.g_rows(k)
        assert np.max(np.abs(gv[r["gap"]])) < 1e-12
        assert np.max(np.abs(gv[r["phi"]])) < 1e-8


def test_rti_converges_to_ipopt_solution(lab):
    """The native GN-SQP iterated at one state reaches the KKT point IPOPT finds (exact NLP)."""
    cfg = PlannerConfig()
    pl = SharedAutonomyPlanner(cfg)
    x0, g, o = np.array(lab.robot.start), np.array(lab.goal.pose), lab.obstacles_array()
    w0 = initial_guess(cfg, pl.L, x0, cfg.theta0, g, o, 0.35)
    sol = pl.solve(x0, g, o, 0.35, w0=w0, iters=40)
    res, p, bd = sol.result, sol.p, sol.bounds
    assert res.found and res.violation < 1e-8
    assert 1 < res.iterations < 40  # stopped on the step tolerance
    ref = IpoptSolver(pl.prob, max_iter=500, tol=1e-10).solve(w0, p, *bd)
    assert ref.found
    assert np.max(np.abs(res.w - ref.w)) < 1e-4
    # the native violation measure agrees with the CasADi NLP
    import casadi as ca

    gv = np.asarray(ca.Function("g", [pl.prob.w, pl.prob.p], [pl.prob.g])(res.w, p)).ravel()
    assert constraint_violation(gv, bd[2], bd[3]) < 1e-8


def test_hpipm_rti_matches_native_step(lab):
    from services.planner.core.solvers import RtiSolver

    cfg = PlannerConfig(horizon=40)
    pl = SharedAutonomyPlanner(cfg)
    x0, g, o = np.array(lab.robot.start), np.array(lab.goal.pose), lab.obstacles_array()
    w0 = initial_guess(cfg, pl.L, x0, cfg.theta0, g, o, 0.35)
    assert isinstance(pl.solver, NativeRtiSolver)
    pl.solver.weights.prox = 0.0  # the HPIPM variant has no proximal term
    sol = pl.solve(x0, g, o, 0.35, w0=w0, iters=1)
    a = sol.result
    b = RtiSolver(pl.prob, codegen=False).iterate(w0, sol.p, *sol.bounds, iters=1)
    assert a.found and b.found
    assert np.max(np.abs(a.w - b.w)) < 1e-5
