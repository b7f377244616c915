"""Whole-body QP at a static stand, its constraints, the OSQP baseline, the never-NaN fallback."""

import numpy as np
import pytest

from services.go2_model import home_q_pin, load_pinocchio_model
from services.srb_mpc.core import gait as G
from services.wbc.core.controller import WBCConfig, WholeBodyController
from services.wbc.core.qp import OsqpWBCSolver, ProxsuiteWBCSolver

from .plans import recorded_trot, stand_plan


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


def test_static_stand_forces_sum_to_mg_and_lie_in_cones(wbc):
    q = _stand_state(wbc)
    cmd = wbc.compute(0.0, q, np.zeros(18), stand_plan(q[0:3]))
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
    wbc.compute(0.0, q, v, stand_plan(q[0:3]))
    p = wbc.last_problem
    x = wbc.solver.solve(p).x
    np.testing.assert_allclose(p.A @ x, p.b, atol=1e-5)


def test_osqp_baseline_solves_the_same_problem(wbc):
    q = _stand_state(wbc)
    wbc.compute(0.0, q, np.zeros(18), stand_plan(q[0:3]))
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
    wbc.compute(0.0, q, np.zeros(18), stand_plan(q[0:3]))
    bad = q.copy()
    bad[8] = np.nan
    before = wbc.failures
    cmd = wbc.compute(0.002, bad, np.zeros(18), stand_plan(q[0:3]))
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
    plan = stand_plan(q[0:3])
    plan.gait = G.initial_gait_state(True)
    plan.gait = G.advance_gait(plan.gait_cfg, plan.gait, 0.13, 0.3, 0.0)
    for tau in np.linspace(0.0, 0.39, 40):
        ps = sample_plan(plan, tau)
        np.testing.assert_array_equal(ps.contact, G.contact_at(plan.gait_cfg, plan.gait, tau))
        np.testing.assert_allclose(ps.swing_s, G.swing_progress(plan.gait_cfg, plan.gait, tau), atol=1e-12)


def test_pooled_aligned_copies_give_the_same_commands_to_the_bit():
    """The WBC's QP arrays copied into reused aligned buffers (proxsuite copies them in) give the
    same commands, bit for bit, as fresh aligned copies every tick, over a trot with pattern changes."""
    from services.common.aligned import AlignedPool, is_aligned
    from services.wbc.core.factory import make_wbc

    pool = AlignedPool()
    a = pool.take(0, np.arange(6.0).reshape(2, 3))
    assert is_aligned(a) and a.flags.f_contiguous and pool.take(0, np.ones((2, 3))) is a and a.sum() == 6.0
    assert pool.take(0, np.ones(4)) is not a  # another shape, another buffer

    calls = recorded_trot(1.6, 0.3, 0.2)
    fresh, pooled = make_wbc(), make_wbc()
    fresh.solver._pool = None  # the reference: a new aligned copy of every array, every tick
    patterns = set()
    for c in calls:
        x, y = fresh.compute(*c), pooled.compute(*c)
        patterns.add(x.contact)
        for f in ("q", "dq", "kp", "kd", "tau"):
            assert np.array_equal(getattr(x, f), getattr(y, f)), f
    assert len(patterns) >= 3  # stand and both trot diagonals went through the pooled buffers


def test_reduced_and_full_forms_give_the_same_commands():
    """The torques eliminated (the default) or kept as variables: over a trot with turns the two
    forms give the same torques and forces to the solver's tolerance, and the reduced solution
    satisfies all 18 rows of the dynamics with the torques it implies."""
    from services.wbc.core.factory import make_wbc

    calls = recorded_trot(1.6, 0.3, 0.3)
    reduced, full = make_wbc(), make_wbc(WBCConfig(qp_form="full"))
    solved = 0
    for c in calls:
        a, b = reduced.compute(*c), full.compute(*c)
        assert a.found == b.found and a.contact == b.contact
        if not a.found:
            continue
        solved += 1
        np.testing.assert_allclose(a.tau, b.tau, atol=1e-3)
        np.testing.assert_allclose(a.forces, b.forces, atol=1e-3)
        p, terms = reduced.last_problem, reduced.last_terms
        assert p.n == 18 + 3 * p.n_contacts and p.tau_map is not None
        qdd, f, tau = p.split(reduced.solver.solve(p).x)
        rhs = np.concatenate([np.zeros(6), tau]) + terms.J_feet.T @ f.reshape(-1)
        np.testing.assert_allclose(terms.M @ qdd + terms.h, rhs, atol=1e-5)
        assert np.all(np.abs(tau) <= reduced.dyn.tau_limit + 1e-4)
    assert solved > 0.9 * len(calls)


def test_qp_form_is_checked():
    with pytest.raises(ValueError, match="qp_form: 'sparse' is not one of reduced, full"):
        WBCConfig(qp_form="sparse")


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_a_non_finite_velocity_is_a_bad_state_too(wbc, bad):
    q = _stand_state(wbc)
    v = np.zeros(18)
    v[17] = bad
    before = wbc.failures
    cmd = wbc.compute(0.0, q, v, stand_plan(q[0:3]))
    assert not cmd.found and wbc.failures == before + 1


def test_swing_joint_targets_solve_each_leg_and_skip_a_singular_one(wbc):
    """Each swing leg gets its own 3x3 step, a stance leg nothing; with one singular foot Jacobian the
    others are still solved and that leg keeps its target."""
    q = _stand_state(wbc)
    terms = wbc.dyn.terms(q, np.zeros(18))
    rng = np.random.default_rng(4)
    swing = {
        i: G.SwingSample(pos=terms.foot_pos[i] + rng.normal(0, 0.02, 3), vel=np.zeros(3), acc=np.zeros(3))
        for i in (0, 2, 3)
    }
    qj = q[7:].copy()
    q_des = qj + 1.0  # marks what was not written
    wbc._swing_joint_targets(swing, terms, qj, q_des)
    for i in (0, 2, 3):
        j = slice(3 * i, 3 * i + 3)
        one = qj[j] + np.linalg.solve(terms.J_feet[j, 6 + 3 * i : 9 + 3 * i], swing[i].pos - terms.foot_pos[i])
        assert q_des[j].tobytes() == one.tobytes()
    assert np.all(q_des[3:6] == qj[3:6] + 1.0)  # leg 1 in stance: untouched
    terms.J_feet[6:9, 12:15] = 0.0  # leg 2's Jacobian singular
    q_des2 = qj + 1.0
    wbc._swing_joint_targets(swing, terms, qj, q_des2)
    assert np.all(q_des2[6:9] == qj[6:9] + 1.0)
    assert q_des2[0:3].tobytes() == q_des[0:3].tobytes() and q_des2[9:12].tobytes() == q_des[9:12].tobytes()
