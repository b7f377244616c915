"""Bad frames are counted and skipped; odometry follows the base_state and says so."""

import math

import numpy as np
import pytest

from services.perception.core import BadScan, PerceptionCore, prepare_scan
from services.perception.synthetic import simulate_frame

from .conftest import make_cfg


def _bad(kind, f):
    p, t, s = f.points.copy(), f.time_offsets.copy(), f.sensor_in_base.copy()
    if kind == "empty":
        return np.zeros((0, 3), np.float32), np.zeros(0, np.float32), s
    if kind == "nan":
        p[5, 1] = np.nan
    elif kind == "shape":
        p = p[:, :2]
    elif kind == "time_shape":
        t = t[:-3]
    elif kind == "time":
        t = t + 1.0
    elif kind == "sparse":
        p, t = p[:20], t[:20]
    elif kind == "pose":
        s = np.zeros(7)
    return p, t, s


KINDS = {
    "empty": "empty",
    "nan": "nan",
    "shape": "shape",
    "time_shape": "shape",
    "time": "time",
    "sparse": "sparse",
    "pose": "pose",
}


@pytest.mark.parametrize("kind", sorted(KINDS))
def test_prepare_scan_rejects(scene, straight, kind):
    f = simulate_frame(scene, straight, 0)
    p, t, s = _bad(kind, f)
    with pytest.raises(BadScan) as e:
        prepare_scan(p, t, s, f.period, 0.35, 15.0, 200, None)
    assert e.value.reason == KINDS[kind]


def test_bad_frames_counted_skipped_and_predicted(scene, straight):
    core = PerceptionCore(make_cfg((straight.x[0], straight.y[0], straight.yaw[0])))
    core.set_reference(straight.prior(0.0))
    kinds = sorted(KINDS)
    bad_frames = {20 + 2 * i: k for i, k in enumerate(kinds)}  # one in every other frame
    prev_cov = None
    for k in range(50):
        f = simulate_frame(scene, straight, k)
        if k in bad_frames:
            p, t, s = _bad(bad_frames[k], f)
            res = core.process(p, t, s, f.period, f.prior)
            assert res.bad_input == KINDS[bad_frames[k]]
            assert res.odometry.degraded and res.odometry.reason.startswith("bad_scan:")
            assert res.odometry.guess == "base_state"
            # follows the base_state motion: stays on the true path
            assert math.hypot(res.odometry.x - f.truth[0, 3], res.odometry.y - f.truth[1, 3]) < 0.03
            assert res.odometry.covariance[0, 0] > prev_cov[0, 0]  # grows: prediction only
            assert res.odometry.covariance[2, 2] > prev_cov[2, 2]
        else:
            res = core.process(f.points, f.time_offsets, f.sensor_in_base, f.period, f.prior)
            assert not res.odometry.degraded
            assert res.odometry.covariance[0, 0] < core.cfg.odometry.sigma_xy**2  # fused
        assert np.isfinite(res.odometry.covariance).all()
        prev_cov = res.odometry.covariance
    expected = {}
    for kk in kinds:
        expected[KINDS[kk]] = expected.get(KINDS[kk], 0) + 1
    assert core.bad_input == expected
    assert math.hypot(res.odometry.x - f.truth[0, 3], res.odometry.y - f.truth[1, 3]) < 0.03


def test_covariance_grows_over_a_run_of_bad_frames(scene, straight):
    core = PerceptionCore(make_cfg((straight.x[0], straight.y[0], straight.yaw[0])))
    core.set_reference(straight.prior(0.0))
    covs = []
    for k in range(20):
        f = simulate_frame(scene, straight, k)
        if k < 10:
            res = core.process(f.points, f.time_offsets, f.sensor_in_base, f.period, f.prior)
        else:
            res = core.process(
                np.zeros((0, 3), np.float32), np.zeros(0, np.float32), f.sensor_in_base, f.period, f.prior
            )
            covs.append(res.odometry.covariance[2, 2])
    assert all(b > a for a, b in zip(covs, covs[1:], strict=False))
    assert core.bad_input == {"empty": 10}


def test_bad_base_state_is_counted_and_ignored(scene, straight):
    from services.perception.core import BasePrior

    core = PerceptionCore(make_cfg((straight.x[0], straight.y[0], straight.yaw[0])))
    core.set_reference(straight.prior(0.0))
    for k in range(15):
        f = simulate_frame(scene, straight, k)
        prior = f.prior
        if k == 10:
            prior = BasePrior(np.array([np.nan, 0, 0]), prior.quat, prior.lin_vel, prior.ang_vel)
        res = core.process(f.points, f.time_offsets, f.sensor_in_base, f.period, prior)
    assert core.bad_input == {"base_state": 1}
    assert math.hypot(res.odometry.x - f.truth[0, 3], res.odometry.y - f.truth[1, 3]) < 0.03
