"""SRB NMPC: constraints hold, stand forces balance gravity, RTI-SQP converges to the IPOPT optimum."""

import numpy as np
import pytest

from services.srb_mpc.core import gait as G
from services.srb_mpc.core.mpc import SRBNMPC, IpoptSRB, SRBMPCConfig, SRBMPCError
from services.srb_mpc.core.reference import base_reference

FEET = np.array([[0.19, -0.142, 0.022], [0.19, 0.142, 0.022], [-0.19, -0.142, 0.022], [-0.19, 0.142, 0.022]])


@pytest.fixture(scope="module")
def params():
    """The Go2's lumped body from go2_model (the same as the planner's, so the compiled functions are shared)."""
    from services.go2_model import home_q_pin, load_pinocchio_model
    from services.srb_mpc.core.srb_model import srb_params_from_pinocchio

    model, _ = load_pinocchio_model()
    return srb_params_from_pinocchio(model, home_q_pin(0.28))[0]


def _problem(cfg, v, omega, walking):
    x0 = np.zeros(12)
    x0[2] = 0.30
    x0[6] = v
    ref = base_reference(x0, v, omega, cfg.horizon, cfg.dt, 0.30)
    contact = G.contact_schedule(G.GaitConfig(), G.initial_gait_state(walking), cfg.horizon, cfg.dt)
    feet = np.tile(FEET.reshape(-1), (cfg.horizon, 1))
    return x0, ref, contact, feet


def _check_constraints(cfg, sol, contact):
    f = sol.u.reshape(cfg.horizon, 4, 3)
    c = contact.astype(bool)
    assert np.all(np.abs(f[~c]) < 1e-6), "force on a swing foot"
    fz = f[..., 2][c]
    assert np.all(fz >= cfg.f_min - 1e-4) and np.all(fz <= cfg.f_max + 1e-4)
    ft = np.abs(f[..., :2][c])
    assert np.all(ft <= cfg.mu * fz[:, None] + 1e-4), "outside the friction pyramid"


def test_stand_forces_balance_gravity(params):
    cfg = SRBMPCConfig()
    mpc = SRBNMPC(cfg, params)
    x0, ref, contact, feet = _problem(cfg, 0.0, 0.0, walking=False)
    sol = mpc.solve(x0, ref, contact, feet)
    assert sol.found
    total = sol.u[0].reshape(4, 3).sum(axis=0)
    np.testing.assert_allclose(total, [0.0, 0.0, params.mass * params.gravity], atol=0.5)
    _check_constraints(cfg, sol, contact)


def test_trot_respects_cones_bounds_and_swing(params):
    cfg = SRBMPCConfig()
    mpc = SRBNMPC(cfg, params)
    x0, ref, contact, feet = _problem(cfg, 0.3, 0.5, walking=True)
    sol = mpc.solve(x0, ref, contact, feet)
    assert sol.found and np.all(np.isfinite(sol.x))
    assert sol.x.shape == (cfg.horizon + 1, 12) and sol.u.shape == (cfg.horizon, 12)
    _check_constraints(cfg, sol, contact)


def test_sqp_iterations_reach_the_ipopt_optimum(params):
    cfg = SRBMPCConfig(sqp_iters=8)
    x0, ref, contact, feet = _problem(cfg, 0.3, 0.5, walking=True)
    ours = SRBNMPC(cfg, params).solve(x0, ref, contact, feet)
    base = IpoptSRB(cfg, params).solve(x0, ref, contact, feet)
    assert base.found and ours.found
    assert ours.cost == pytest.approx(base.cost, rel=1e-3)
    np.testing.assert_allclose(ours.u, base.u, atol=0.5)


def test_warm_start_is_used_and_reset(params):
    cfg = SRBMPCConfig()
    mpc = SRBNMPC(cfg, params)
    x0, ref, contact, feet = _problem(cfg, 0.3, 0.0, walking=True)
    mpc.solve(x0, ref, contact, feet)
    assert mpc._u_warm is not None
    mpc.reset()
    assert mpc._u_warm is None


def test_bad_inputs_rejected(params):
    cfg = SRBMPCConfig()
    mpc = SRBNMPC(cfg, params)
    x0, ref, contact, feet = _problem(cfg, 0.0, 0.0, walking=False)
    with pytest.raises(SRBMPCError, match="x_ref"):
        mpc.solve(x0, ref[:-1], contact, feet)
    x0[0] = np.nan
    with pytest.raises(SRBMPCError, match="x0"):
        mpc.solve(x0, ref, contact, feet)
    with pytest.raises(SRBMPCError, match="horizon"):
        SRBMPCConfig(horizon=5, dt=0.02)


@pytest.mark.parametrize("codegen", [True, False])
def test_numpy_buffer_calls_equal_the_dm_calls_to_the_bit(params, codegen):
    """The rollout and Jacobian functions called on numpy buffers give exactly what the DM call gives,
    dense and sparse results alike, including non-finite values, and reject a wrongly shaped argument."""
    from services.srb_mpc.core.mpc import NumpyFunction

    mpc = SRBNMPC(SRBMPCConfig(codegen=codegen), params)
    rng = np.random.default_rng(7)
    for fn in (mpc._roll_lin, mpc._lin_at, mpc._roll):
        nf = NumpyFunction(fn)
        assert any(not fn.sparsity_out(i).is_dense() for i in range(fn.n_out())) or fn.n_out() == 1
        for scale in (0.1, 1.0, 1e3):  # 1e3: the rollout overflows to inf / NaN
            args = [rng.normal(size=fn.sparsity_in(i).shape) * scale for i in range(fn.n_in())]
            ref = fn(*args)
            ref = [np.asarray(r) for r in (ref if isinstance(ref, (list, tuple)) else [ref])]
            got = nf(*args)
            assert len(got) == len(ref)
            for a, b in zip(ref, got, strict=True):
                assert a.shape == b.shape and np.array_equal(a, b, equal_nan=True)
        with pytest.raises(SRBMPCError, match="shape"):
            nf(*[np.zeros((3, 3))] * fn.n_in())
        with pytest.raises(SRBMPCError, match="arguments"):
            nf(np.zeros(12))
