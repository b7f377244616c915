"""KISS-ICP odometry on synthetic straight and turning paths, with and without a good guess."""

import math

import numpy as np
import pytest

from services.common.geometry import planar_from_matrix, wrap_angle
from services.perception.core import PerceptionCore
from services.perception.synthetic import simulate_frame

from .conftest import make_cfg


def _run(scene, traj, prior_fn, frames=60, deskew=True, noise=0.01, **odo):
    cfg = make_cfg((traj.x[0], traj.y[0], traj.yaw[0]))
    cfg.odometry.deskew = deskew
    for k, v in odo.items():
        setattr(cfg.odometry, k, v)
    core = PerceptionCore(cfg)
    from types import SimpleNamespace

    ref = prior_fn(SimpleNamespace(t_start=0.0, period=0.0, prior=traj.prior(0.0)))  # at t = 0
    core.set_reference(ref if ref is not None else traj.prior(0.0))
    for k in range(frames):
        f = simulate_frame(scene, traj, k, noise=noise)
        res = core.process(f.points, f.time_offsets, f.sensor_in_base, f.period, prior_fn(f))
        assert not (res.odometry.degraded and res.odometry.reason == "icp_rejected")
    x, y, yaw = planar_from_matrix(f.truth)
    return math.hypot(res.odometry.x - x, res.odometry.y - y), abs(wrap_angle(res.odometry.yaw - yaw)), core


@pytest.mark.parametrize("path", ["straight", "turning"])
def test_odometry_with_exact_base_state(scene, path, request):
    traj = request.getfixturevalue(path)
    err, yaw_err, core = _run(scene, traj, lambda f: f.prior)
    assert err < 0.03
    assert math.degrees(yaw_err) < 0.5
    assert core.bad_input == {}


def _drifting(f, scale=1.05, yaw_bias=0.02):
    """A base_state that dead-reckons with a 5 % speed error and a yaw-rate bias [rad/s]."""
    from services.common.geometry import matrix_from_planar, matrix_to_quat, quat_to_matrix
    from services.perception.core.odometry import BasePrior

    t = f.t_start + f.period
    x0, y0 = 0.0, 0.0
    p = f.prior
    yaw = math.atan2(quat_to_matrix(p.quat)[1, 0], quat_to_matrix(p.quat)[0, 0]) + yaw_bias * t
    pos = np.array([x0 + scale * p.position[0], y0 + scale * p.position[1], p.position[2]])
    return BasePrior(
        pos,
        matrix_to_quat(matrix_from_planar(0, 0, yaw)[:3, :3]),
        p.lin_vel * scale,
        p.ang_vel + np.array([0, 0, yaw_bias]),
    )


@pytest.mark.parametrize("path", ["straight", "turning"])
def test_odometry_corrects_a_drifting_base_state(scene, path, request):
    traj = request.getfixturevalue(path)
    # the process noise told to the fusion must match the estimator: this one drifts ~2 mrad
    # and ~2 mm per frame (the defaults are the sim bridge's estimator, ~10x better)
    err, yaw_err, _ = _run(scene, traj, _drifting, q_xy=0.01, q_yaw=0.01)
    assert err < 0.05  # the base_state itself is ~0.07 m and 4.5-7 deg off by then
    assert math.degrees(yaw_err) < 2.5


def test_odometry_without_base_state_straight(scene, straight):
    err, yaw_err, _ = _run(scene, straight, lambda f: None)
    assert err < 0.10  # constant-velocity prediction + ICP only, 2.1 m
    assert math.degrees(yaw_err) < 2.0


def test_deskew_matters_when_turning(scene):
    from services.perception.synthetic import unicycle_trajectory

    fast = unicycle_trajectory(lambda t, s: (0.4, 1.0), 4.5, start=(3.2, 1.5, 0.0))
    err_on, yaw_on, _ = _run(scene, fast, lambda f: f.prior, frames=40, deskew=True, noise=0.0)
    err_off, yaw_off, _ = _run(scene, fast, lambda f: f.prior, frames=40, deskew=False, noise=0.0)
    assert yaw_on < yaw_off
    assert math.degrees(yaw_on) < 0.5
