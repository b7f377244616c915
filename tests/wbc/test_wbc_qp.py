"""Whole-body QP at a static stand, its constraints, the OSQP baseline, the never-NaN fallback."""

import numpy as np
import pytest

from services.go2_model import home_q_pin, load_pinocchio_model
from services.srb_mpc.core import gait as G
from services.srb_mpc.core.plan import PlanData, SRBSolution
from services.wbc.core.controller import WBCConfig, WholeBodyController
from services.wbc.core.qp import OsqpWBCSolver, ProxsuiteWBCSolver


@pytest.fixture(scope="module")
def wbc():
    model, feet = load_pinocchio_model()
    return WholeBodyController(model, feet, WBCConfig())


def _stand_state(wbc):
    """Home joint angles with the base at the height where the feet touch z = 0.022 (sphere centres)."""
    q = home_q_pin(0.3)
    terms = wbc.dyn.terms(q, np.zeros(18))
    q[2] -= terms.foot_pos[:, 2].mean() - 0.022
    return q


def _stand_plan(q, n=16, dt=0.025, mass=15.2064):
    pos = np.tile(q[0:3], (n + 1, 1))
    z = np.zeros((n + 1, 3))
    grf = np.tile([0.0, 0.0, mass * 9.81 / 4], (n, 4))
    return PlanData(
        t0=0.0,
        dt=dt,
        base_pos=pos,
        base_rpy=z.copy(),
        base_vel=z.copy(),
        base_omega=z.copy(),
        grf=grf,
        contact=np.ones((n, 4), np.uint8),
        footholds=np.zeros((4, 3)),
        gait=G.initial_gait_state(False),
        gait_cfg=G.GaitConfig(),
        cmd_v=0.0,
        cmd_omega=0.0,
        height_ref=float(q[2]),
        solution=SRBSolution(x=np.zeros((n + 1, 12)), u=grf, found=True, status="", iterations=0, solve_ms=0.0),
    )


def test_static_stand_forces_sum_to_mg_and_lie_in_cones(wbc):
    q = _stand_state(wbc)
    cmd = wbc.compute(0.0, q, np.zeros(18), _stand_plan(q))
    assert cmd.found
    f = cmd.forces
    mg = wbc.mass * 9.81
    np.testing.assert_allclose(f.sum(axis=0), [0.0, 0.0, mg], atol=1e-3 * mg)
    mu = wbc.cfg.mu
    assert np.all(f[:, 2] > 0)
    assert np.all(np.abs(f[:, :2]) <= mu * f[:, 2:3] + 1e-6)
    assert np.all(np.abs(cmd.tau) <= wbc.dyn.tau_limit + 1e-6)
    assert all(np.all(np.isfinite(a)) for a in (cmd.q, cmd.dq, cmd.kp, cmd.kd, cmd.tau))


def test_dynamics_equality_holds(wbc):
    q = _stand_state(wbc)
    v = np.zeros(18)
    v[0] = 0.2
    v[7] = 0.5
    wbc.compute(0.0, q, v, _stand_plan(q))
    p = wbc.last_problem
    x = wbc.solver.solve(p).x
    np.testing.assert_allclose(p.A @ x, p.b, atol=1e-5)


def test_osqp_baseline_solves_the_same_problem(wbc):
    q = _stand_state(wbc)
    wbc.compute(0.0, q, np.zeros(18), _stand_plan(q))
    p = wbc.last_problem
    ours = ProxsuiteWBCSolver(eps_abs=1e-8).solve(p)
    base = OsqpWBCSolver(eps_abs=1e-8).solve(p)
    assert ours.found and base.found
    qdd_o, f_o, tau_o = p.split(ours.x)
    qdd_b, f_b, tau_b = p.split(base.x)
    np.testing.assert_allclose(f_o, f_b, atol=0.05)
    np.testing.assert_allclose(tau_o, tau_b, atol=0.05)


def test_failed_input_never_sends_nan(wbc):
    q = _stand_state(wbc)
    wbc.compute(0.0, q, np.zeros(18), _stand_plan(q))
    bad = q.copy()
    bad[8] = np.nan
    before = wbc.failures
    cmd = wbc.compute(0.002, bad, np.zeros(18), _stand_plan(q))
    assert not cmd.found and wbc.failures == before + 1
    for a in (cmd.q, cmd.dq, cmd.kp, cmd.kd, cmd.tau):
        assert np.all(np.isfinite(a))
    assert np.all(cmd.kd > 0)
    cmd2 = wbc.compute(0.004, q, np.zeros(18), None)
    assert not cmd2.found and np.all(np.abs(cmd2.tau) <= np.abs(cmd.tau) + 1e-12)  # torques decay


def test_plan_sampling_matches_the_gait_scheduler():
    """The WBC's vectorised schedule equals services/srb_mpc/core/gait.py at every instant."""
    from services.wbc.core.controller import sample_plan

    q = home_q_pin(0.28)
    plan = _stand_plan(q)
    plan.gait = G.initial_gait_state(True)
    plan.gait = G.advance_gait(plan.gait_cfg, plan.gait, 0.13, 0.3, 0.0)
    for tau in np.linspace(0.0, 0.39, 40):
        ps = sample_plan(plan, tau)
        np.testing.assert_array_equal(ps.contact, G.contact_at(plan.gait_cfg, plan.gait, tau))
        np.testing.assert_allclose(ps.swing_s, G.swing_progress(plan.gait_cfg, plan.gait, tau), atol=1e-12)
