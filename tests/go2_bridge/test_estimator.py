import numpy as np
import pytest

from bench.scripted_sim import MotionCfg, calibrate_foot_compliance, run_scripted
from services.go2_bridge.core.estimator import EstimatorConfig, EstimatorError, EstimatorInput, LinearKalmanEstimator
from services.go2_bridge.core.kinematics import LegKinematics
from services.go2_model import HOME_JOINT_ANGLES


@pytest.fixture(scope="module")
def kin():
    return LegKinematics()


def _standing(kin, **kw):
    base = dict(
        q=HOME_JOINT_ANGLES.copy(),
        dq=np.zeros(12),
        imu_quat=np.array([1.0, 0, 0, 0]),
        gyro=np.zeros(3),
        accel=np.array([0, 0, 9.81]),
        foot_force=np.full(4, 40.0),
    )
    base.update(kw)
    return EstimatorInput(**base)


def test_kinematic_foot_velocity_matches_finite_difference(kin):
    rng = np.random.default_rng(0)
    q = HOME_JOINT_ANGLES + rng.normal(scale=0.2, size=12)
    dq = rng.normal(size=12)
    h = 1e-6
    fd = (kin(q + h * dq, dq).p_foot - kin(q - h * dq, dq).p_foot) / (2 * h)
    assert np.allclose(kin(q, dq).v_foot, fd, atol=1e-6)


def test_standing_still_estimate_is_still_at_kinematic_height(kin):
    est = LinearKalmanEstimator(EstimatorConfig(), kin)
    for _ in range(500):
        e = est.update(_standing(kin))
    feet = kin(HOME_JOINT_ANGLES, np.zeros(12)).p_foot
    h = -(feet[:, 2].mean() - 0.022)
    assert abs(e.position[2] - h) < 1e-4
    assert np.abs(e.lin_vel).max() < 1e-4
    assert (e.contact_trust == 1).all()


def test_contact_trust_is_monotone_and_bounded(kin):
    est = LinearKalmanEstimator(EstimatorConfig(force_low=5, force_high=30), kin)
    t = est.contact_trust(np.array([-10.0, 5.0, 17.5, 30.0]))
    assert t[0] == 0 and t[1] == 0 and 0 < t[2] < 1 and t[3] == 1


def test_bad_input_is_rejected_with_its_name(kin):
    est = LinearKalmanEstimator(EstimatorConfig(), kin)
    with pytest.raises(EstimatorError, match="gyro"):
        est.update(_standing(kin, gyro=np.array([0.0, np.nan, 0.0])))
    with pytest.raises(EstimatorError, match="imu_quat"):
        est.update(_standing(kin, imu_quat=np.zeros(4)))
    with pytest.raises(EstimatorError, match="q"):
        est.update(_standing(kin, q=np.zeros(11)))
    with pytest.raises(ValueError, match="force_low"):
        EstimatorConfig(force_low=30, force_high=5)


def test_estimator_on_scripted_sway_in_mujoco():
    m = run_scripted(MotionCfg(motion="sway", duration_s=4.0)).metrics
    assert m["true_speed_mean_mps"] > 0.03  # the base really moves
    assert m["vel_rms_mps"] <= 0.05
    assert m["height_err_max_m"] <= 0.01


def test_estimator_on_scripted_supported_trot_in_mujoco():
    m = run_scripted(MotionCfg(motion="trot", duration_s=6.0)).metrics
    assert m["true_speed_mean_mps"] > 0.2
    assert 0.3 < m["stance_fraction"] < 0.8  # feet really lift off
    assert m["vel_rms_mps"] <= 0.05
    assert m["height_err_max_m"] <= 0.01


@pytest.fixture(scope="module")
def foot_compliance():
    """The simulated feet's sink per newton [m/N], calibrated on the scripted sway (not on the trot)."""
    c = calibrate_foot_compliance(duration_s=3.0)["foot_compliance"]
    assert 1e-6 < c < 1e-3
    return c


def test_estimator_on_the_locomotion_stacks_closed_loop_trot(foot_compliance):
    from bench.estimator_loop import run_closed_loop_trot

    runs = run_closed_loop_trot(6.0, 0.3, {"c": EstimatorConfig(foot_compliance=foot_compliance)})
    m = runs["c"].metrics
    assert m["true_speed_mean_mps"] > 0.2
    assert m["vel_rms_mps"] <= 0.05
    assert m["height_err_max_m"] <= 0.01


def test_locomotion_stack_trots_on_the_estimator(foot_compliance):
    from bench.estimator_loop import run_estimator_in_the_loop

    m = run_estimator_in_the_loop(5.0, 0.3, EstimatorConfig(foot_compliance=foot_compliance))
    assert not m["fell"] and m["mean_v"] > 0.2
    assert m["est_vel_rms_mps"] <= 0.05 and m["est_height_err_max_m"] <= 0.01
