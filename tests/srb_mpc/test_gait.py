"""Gait scheduler, contact schedule, Raibert footholds, swing trajectories."""

import numpy as np
import pytest

from services.srb_mpc.core import gait as G


@pytest.fixture
def cfg():
    return G.GaitConfig()


def test_trot_moves_diagonal_pairs_together(cfg):
    gs = G.initial_gait_state(walking=True)
    for k in range(200):
        c = G.contact_at(cfg, gs, k * 0.002)
        assert c[0] == c[3] and c[1] == c[2] and c[0] != c[1]  # FR+RL, FL+RR


def test_duty_factor_and_period(cfg):
    sched = G.contact_schedule(cfg, G.initial_gait_state(True), 400, 0.001)
    assert sched[:, 0].mean() == pytest.approx(cfg.duty, abs=0.01)


def test_stands_after_zero_command_and_restarts(cfg):
    gs = G.initial_gait_state(True)
    dt = 0.002
    t = 0.0
    while gs.mode != "stand":
        gs = G.advance_gait(cfg, gs, dt, 0.0, 0.0)
        t += dt
        assert t < cfg.stand_delay + cfg.period + 0.01
    assert t >= cfg.stand_delay
    assert G.contact_at(cfg, gs, 0.3).all()
    gs = G.advance_gait(cfg, gs, dt, 0.3, 0.0)
    assert gs.mode == "walk" and not G.contact_at(cfg, gs, 0.01).all()


@pytest.mark.parametrize("dt", [1 / 60, 0.134, 0.5])
def test_a_trot_from_a_stand_starts_at_phase_zero_whatever_the_gap(cfg, dt):
    """The step that starts the trot does not advance it by the time since the previous step, which was
    spent standing: a starved planner (a release 0.134 s after the last) starts with every foot where the
    stand left it, not two thirds into the first swing."""
    gs = G.initial_gait_state(False)
    assert gs.mode == "stand"
    gs = G.advance_gait(cfg, gs, dt, 0.4, -0.3)
    assert gs.mode == "walk" and gs.phase == 0.0 and not any(gs.locked)
    assert G.swing_progress(cfg, gs).max() == 0.0  # the first swing legs lift off now
    nxt = G.advance_gait(cfg, gs, dt, 0.4, -0.3)  # from then on the phase runs with the time
    assert nxt.phase == pytest.approx((dt / cfg.period) % 1.0)


def test_stopping_keeps_stance_legs_down_and_lands_swing_legs(cfg):
    gs = G.initial_gait_state(True)
    gs = G.advance_gait(cfg, gs, 0.05, 0.3, 0.0)  # FL, RR in swing
    gs = G.GaitState(phase=gs.phase, mode="walk", locked=gs.locked, idle_time=cfg.stand_delay)
    gs = G.advance_gait(cfg, gs, 0.002, 0.0, 0.0)
    assert gs.mode == "stopping"
    c = G.contact_at(cfg, gs, 0.0)
    assert c[0] and c[3] and not c[1]
    assert G.contact_at(cfg, gs, cfg.swing_time).all()  # after the swing all four are down


def test_contact_schedule_shape_and_horizon(cfg):
    s = G.contact_schedule(cfg, G.initial_gait_state(True), 16, 0.025)
    assert s.shape == (16, 4) and s.dtype == np.uint8
    assert set(np.unique(s)) <= {0, 1}


def test_swing_hits_end_points_and_clears_six_cm(cfg):
    p0 = np.array([0.1, -0.14, cfg.ground_z])
    p1 = np.array([0.25, -0.12, cfg.ground_z])
    T = cfg.swing_time
    a = G.swing_sample(p0, p1, cfg.swing_height, 0.0, T)
    b = G.swing_sample(p0, p1, cfg.swing_height, 1.0, T)
    np.testing.assert_allclose(a.pos, p0, atol=1e-12)
    np.testing.assert_allclose(b.pos, p1, atol=1e-12)
    np.testing.assert_allclose(a.vel, 0.0, atol=1e-12)
    np.testing.assert_allclose(b.vel, 0.0, atol=1e-12)
    zs = [G.swing_sample(p0, p1, cfg.swing_height, s, T).pos[2] for s in np.linspace(0, 1, 101)]
    assert max(zs) - cfg.ground_z >= 0.06


def test_swing_velocity_is_derivative_of_position(cfg):
    p0, p1, T = np.array([0.0, 0.0, 0.02]), np.array([0.2, 0.05, 0.02]), cfg.swing_time
    for s in (0.1, 0.3, 0.6, 0.9):
        h = 1e-6
        dp = (G.swing_sample(p0, p1, 0.08, s + h, T).pos - G.swing_sample(p0, p1, 0.08, s - h, T).pos) / (2 * h * T)
        np.testing.assert_allclose(G.swing_sample(p0, p1, 0.08, s, T).vel, dp, atol=1e-5)


def test_raibert_foothold_leads_the_hip_and_feeds_back_velocity(cfg):
    hip = np.array([0.2, -0.14])
    f0 = G.raibert_foothold(cfg, hip, np.array([0.3, 0.0]), np.array([0.3, 0.0]), 0.0, 0.28)
    assert f0[0] == pytest.approx(0.2 + 0.5 * cfg.stance_time * 0.3)
    f1 = G.raibert_foothold(cfg, hip, np.array([0.5, 0.0]), np.array([0.3, 0.0]), 0.0, 0.28)
    assert f1[0] > f0[0]  # faster than commanded -> step further out
    assert f0[2] == cfg.ground_z


def test_bad_config_rejected():
    with pytest.raises(G.GaitError, match="period"):
        G.GaitConfig(period=5.0)
    with pytest.raises(G.GaitError, match="duty"):
        G.GaitConfig(duty=0.1)


def test_request_stand_skips_the_delay():
    from services.srb_mpc.core.planner import SRBPlanner

    p = SRBPlanner()
    p.gait = G.initial_gait_state(True)
    p.request_stand()
    cfg = p.cfg.gait
    gs = G.advance_gait(cfg, p.gait, 0.002, 0.0, 0.0)
    assert gs.mode in ("stopping", "stand")
