"""The ``paper`` profile: the paper's formulation and IPOPT alone, one switch away."""

import dataclasses

import numpy as np
import pytest

from services.common.scenario import ScenarioError, load_scenario, parse_scenario
from services.planner.core.config import PAPER_PROFILE, PlannerConfig, PlannerConfigError, resolve_profile
from services.planner.core.models import BoltzmannOperator, unicycle_step
from services.planner.core.nmpc import build_nmpc
from services.planner.core.planner import SharedAutonomyPlanner, shift_multipliers
from services.planner.core.solvers import IpoptSolver


def test_paper_profile_sets_the_papers_formulation():
    cfg = resolve_profile(PlannerConfig(profile="paper", command_guard=True, solver="rti"))
    for k, v in PAPER_PROFILE.items():
        assert getattr(cfg, k) == v
    assert cfg.reference == "goal" and not cfg.hard_barrier and not cfg.command_guard
    assert cfg.takeover_s == 0 and cfg.wall_slots == 0 and cfg.solver == "ipopt" and cfg.ipopt_max_iter == 10
    assert resolve_profile(PlannerConfig()) == PlannerConfig()  # tandem: unchanged
    with pytest.raises(PlannerConfigError, match="profile"):
        PlannerConfig(profile="papers")


def test_paper_profile_closed_loop_accepts_every_tick():
    """10 s on lab_gA with the scenario's Boltzmann operator: IPOPT's last iterate applied every tick."""
    lab = load_scenario("lab_gA")
    pl = SharedAutonomyPlanner(PlannerConfig(profile="paper"))
    assert isinstance(pl.solver, IpoptSolver)
    g, o = np.array(lab.goal.pose), lab.obstacles_array()
    op = BoltzmannOperator(lab.operator.theta, beta=lab.operator.beta, seed=lab.operator.seed)
    x = np.array(lab.robot.start, float)
    statuses, thetas = [], []
    for _ in range(100):
        st = pl.step(x, g, o, np.array(op.act(x, g, o)))
        assert st.ok and not st.stop, (st.status, st.violation)
        assert np.all(np.isfinite(st.u)) and st.iterations <= 10
        statuses.append(st.status)
        thetas.append(st.theta_hat)
        x = unicycle_step(x, st.u, pl.cfg.ts)
    assert pl.failed_solves == 0
    assert "Maximum_Iterations_Exceeded" in statuses  # accepted although IPOPT did not converge
    assert not np.allclose(thetas[-1], PlannerConfig().theta0)  # theta-hat adapts
    assert np.hypot(x[0] - lab.robot.start[0], x[1] - lab.robot.start[1]) > 1.0  # it drove


def test_gross_infeasibility_is_still_rejected():
    """One IPOPT iteration from a cold start is far from feasible: above accept_max_violation it falls back."""
    cfg = resolve_profile(PlannerConfig(profile="paper", horizon=20, accept_max_violation=1e-6))
    lab = load_scenario("lab_gA")
    pl = SharedAutonomyPlanner(cfg, solver=IpoptSolver(build_nmpc(cfg), max_iter=1))
    st = pl.step(np.array(lab.robot.start, float), np.array(lab.goal.pose), lab.obstacles_array(), (0.3, 0.0))
    assert st.status == "Maximum_Iterations_Exceeded" and st.violation > 1e-6
    assert not st.ok and st.stop and np.array_equal(st.u, np.zeros(2))


def test_shift_multipliers_moves_stage_blocks():
    pl = SharedAutonomyPlanner(PlannerConfig(horizon=5, solver="ipopt"))
    L = pl.L
    lam = np.arange(L.n_g, dtype=float)
    out = shift_multipliers(L, lam).reshape(L.N, -1)
    blocks = lam.reshape(L.N, -1)
    assert np.array_equal(out[:-1], blocks[1:]) and np.array_equal(out[-1], blocks[-1])


def test_scenario_profile_key():
    raw = {
        "name": "t",
        "world": {"size": [4.0, 4.0], "obstacles": []},
        "robot": {"start": [0.5, 0.5, 0.0]},
        "goal": {"pose": [3.0, 3.0, 0.0]},
        "planner": {"profile": "paper"},
    }
    assert parse_scenario(raw).planner.profile == "paper"
    with pytest.raises(ScenarioError, match="planner.profile"):
        parse_scenario({**raw, "planner": {"profile": "ours"}})
    assert dataclasses.replace(load_scenario("lab_gA").planner).profile == "tandem"
