"""The node's outputs encode and decode through the wire codec (dtypes, shapes, finiteness)."""

import numpy as np

from services.perception.core import PerceptionCore
from services.perception.node import obstacles_message, odometry_message
from services.perception.synthetic import simulate_frame
from shared_msgs import Obstacles, Odometry, decode, encode

from .conftest import make_cfg


def test_outputs_round_trip(scene, straight):
    core = PerceptionCore(make_cfg((straight.x[0], straight.y[0], straight.yaw[0])))
    core.set_reference(straight.prior(0.0))
    for k in range(6):
        f = simulate_frame(scene, straight, k)
        res = core.process(f.points, f.time_offsets, f.sensor_in_base, f.period, f.prior)
    o = decode(encode(odometry_message(res)), Odometry)
    assert abs(o.x - res.odometry.x) < 1e-12 and o.covariance.shape == (3, 3)
    ob = decode(encode(obstacles_message(res)), Obstacles)
    assert len(ob.centres) == len(res.obstacles) > 0
    assert ob.walls.shape[1] == 4 and len(ob.walls) > 0
    assert np.all((ob.confidence > 0) & (ob.confidence <= 1))
    assert len(set(ob.ids.tolist())) == len(ob.ids)


def test_degraded_output_still_encodes(scene, straight):
    core = PerceptionCore(make_cfg((straight.x[0], straight.y[0], straight.yaw[0])))
    res = core.process(
        np.zeros((0, 3), np.float32), np.zeros(0, np.float32), np.array([0, 0, 0, 1.0, 0, 0, 0]), 0.1, None
    )
    o = decode(encode(odometry_message(res)), Odometry)
    assert o.degraded and np.isfinite(o.covariance).all()
    assert len(decode(encode(obstacles_message(res)), Obstacles).centres) == 0


def test_registered_frames_carry_their_quality(scene, straight):
    core = PerceptionCore(make_cfg((straight.x[0], straight.y[0], straight.yaw[0])))
    core.set_reference(straight.prior(0.0))
    regs = []
    for k in range(12):
        f = simulate_frame(scene, straight, k)
        res = core.process(f.points, f.time_offsets, f.sensor_in_base, f.period, f.prior)
        regs.append((res.odometry.reason, core.odometry.last_registration))
    icp = [r for why, r in regs if why == ""]
    assert icp, regs  # some frames went through ICP
    assert all(0.8 < r.fitness <= 1.0 and r.correspondences > 100 for r in icp), icp
    assert all(r.fitness == -1.0 for why, r in regs if why == "bootstrap")
    o = decode(encode(odometry_message(res, 123, core.odometry.last_registration, 0.02, "")), Odometry)
    assert o.valid_ns == 123 and o.wall_drift == 0.02 and not o.degraded and o.quality == ""
    d = decode(encode(odometry_message(res, 123, core.odometry.last_registration, 0.4, "wall_drift")), Odometry)
    assert d.degraded and d.quality == "wall_drift"


def test_a_late_release_registers_the_newest_frames_and_counts_the_rest():
    from services.perception.node import newest_frames

    q = ["f1", "f2", "f3", "f4"]
    assert newest_frames(q, 1) == (["f4"], 3)
    assert newest_frames(q, 2) == (["f3", "f4"], 2)
    assert newest_frames(q, 0) == (q, 0)  # every queued frame: the behaviour before
    assert newest_frames(["f1"], 1) == (["f1"], 0)  # lockstep: one frame a release
    assert newest_frames([], 1) == ([], 0)
