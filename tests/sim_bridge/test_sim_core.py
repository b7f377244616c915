"""SimCore in-process: physics, low-level law, watchdog, LiDAR, kinematic mode, determinism."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest

import services.go2_model as g
from services.common.geometry import quats_to_matrices
from services.sim_bridge.core import KinematicCfg, LidarCfg, LowLevelCfg, PoseTrack, SimBridgeError, SimCfg, SimCore

from .conftest import pd_cmd


def test_plain_pd_holds_home_pose_for_5s_in_process():
    core = SimCore("lab_gA", SimCfg())
    for k in range(2500):
        out = core.step(pd_cmd(k))
        assert not out.truth.fell
    assert out.truth.position[2] > 0.24
    assert np.abs(out.low_state.q - g.HOME_JOINT_ANGLES).max() < 0.15
    assert np.abs(out.truth.position[:2] - np.array([0.6, 2.7])).max() < 0.05
    assert out.t_ns == 5_000_000_000 and core.counters()["mode"] == "pd"
    assert core.lidar_frames == 50 and out.lidar is not None
    assert out.truth.obstacle_contacts_total == 0


def test_watchdog_damps_after_50ms_without_commands():
    core = SimCore(None, SimCfg(lidar=LidarCfg(enabled=False)))
    for k in range(100):
        core.step(pd_cmd(k))
    assert core.ll.mode == "pd"
    for _ in range(24):  # 48 ms of silence: still the last command
        core.step(None)
    assert core.ll.mode == "pd"
    core.step(None)
    core.step(None)
    assert core.ll.mode == "watchdog" and core.ll.watchdog_trips == 1
    c = core.counters()  # the trip's onset, stamped: the first tick 50 ms after the last command
    assert c["watchdog_after_ms"] == 50.0
    assert c["watchdog_at_t_s"] - c["last_cmd_t_s"] == pytest.approx(0.050)
    core.step(None)
    d = core.d
    expected = np.clip(-core.cfg.lowlevel.damping_kd * d.qvel[6:], -45.43, 45.43)
    tau = core.ll.torque(core.ll.active(core.t), d.qpos[7:], d.qvel[6:])
    np.testing.assert_allclose(tau, expected)
    assert core.counters()["watchdog_trips"] == 1
    core.step(pd_cmd(200))  # a fresh command ends the damping
    assert core.ll.mode == "pd"


@pytest.mark.parametrize(
    "over, field",
    [
        ({"q": np.full(12, np.nan)}, "q"),
        ({"tau": np.zeros(11)}, "tau"),
        ({"kp": np.full(12, -1.0)}, "kp"),
        ({"kp": np.full(12, 1e4)}, "kp"),
        ({"kd": np.full(12, 1e3)}, "kd"),
        ({"dq": np.array([np.inf] + [0.0] * 11)}, "dq"),
    ],
)
def test_bad_commands_are_rejected_counted_never_applied(over, field):
    core = SimCore(None, SimCfg(lidar=LidarCfg(enabled=False)))
    for k in range(5):
        core.step(pd_cmd(k))
    before = core.ll._targets
    core.step(pd_cmd(5, **over))
    assert core.ll.rejected == 1 and core.ll.accepted == 5
    assert f"low_cmd.{field}" in core.ll.last_reject_reason
    assert core.ll._targets is before


def test_damping_flag_and_startup_mode():
    core = SimCore(None, SimCfg(lidar=LidarCfg(enabled=False)))
    core.step(None)
    assert core.ll.mode == "startup_damping"
    core.step(pd_cmd(1, damping=True))
    assert core.ll.mode == "damping"
    stand = SimCore(None, SimCfg(lidar=LidarCfg(enabled=False), lowlevel=LowLevelCfg(startup="stand")))
    for _ in range(500):
        out = stand.step(None)
    assert stand.ll.mode == "startup_stand" and out.truth.position[2] > 0.24


def _sensor_world(frame, track: PoseTrack):
    p, r = track.at(frame.t0 + frame.time_offsets.astype(float))
    return p + np.einsum("nij,nj->ni", r, frame.points.astype(float))


def test_lidar_points_on_known_cylinder_within_noise(one_cylinder):
    core = SimCore(one_cylinder, SimCfg(kinematic=KinematicCfg(enabled=True)))
    sigma = core.cfg.lidar.range_noise_std
    cyl = core.m.geom("obstacle_0").id
    frame = core.lidar_frame_at(1.0, 1.5, 0.0)
    p, q = core.sensor_pose()
    world = _sensor_world(frame, PoseTrack.static(p, q))
    on = frame.geom_ids == cyl
    assert on.sum() > 30
    radial = np.hypot(world[on, 0] - 2.2, world[on, 1] - 1.5)
    assert np.abs(radial - 0.2).max() < 5 * sigma
    assert np.abs(radial - 0.2).mean() < 1.5 * sigma
    assert world[on, 2].max() <= 1.0 + 5 * sigma and world[on, 2].min() >= -5 * sigma
    off = frame.time_offsets
    assert np.all(np.diff(off) >= 0) and off[0] >= 0 and off[-1] < frame.period
    assert 0.05 <= np.linalg.norm(frame.points, axis=1).min() and np.linalg.norm(frame.points, axis=1).max() <= 30.0


def test_lidar_motion_distortion_is_real_and_no_self_points(one_cylinder):
    """Turning on the spot: points mapped with each point's own pose lie on the cylinder;
    mapped with the frame-start pose they do not (the distortion is in the data)."""
    core = SimCore(one_cylinder, SimCfg(kinematic=KinematicCfg(enabled=True)))
    cyl = core.m.geom("obstacle_0").id
    lab = np.flatnonzero(core.m.geom_group == g.GEOM_GROUP_LAB)
    ts, ps, qs = [0.0], [core.sensor_pose()[0]], [core.sensor_pose()[1]]
    frames = []
    for _ in range(150):
        out = core.step(cmd_vel=(0.0, 0.8))
        p, q = core.sensor_pose()
        ts.append(core.t)
        ps.append(p)
        qs.append(q)
        if out.lidar_frame is not None:
            frames.append(out.lidar_frame)
        assert out.truth.obstacle_contacts == 0
    track = PoseTrack(np.array(ts), np.array(ps), np.array(qs))
    sigma = core.cfg.lidar.range_noise_std
    got = 0
    shifts = []
    for fr in frames:
        assert np.isin(fr.geom_ids, lab).all()
        on = fr.geom_ids == cyl
        if on.sum() < 10:
            continue
        got += 1
        w = _sensor_world(fr, track)
        err = np.abs(np.hypot(w[on, 0] - 2.2, w[on, 1] - 1.5) - 0.2)
        assert err.max() < 5 * sigma + 2e-3
        p0, r0 = track.at(np.array([fr.t0]))
        w0 = p0 + fr.points[on].astype(float) @ r0[0].T
        shifts.append(np.linalg.norm(w0.mean(axis=0) - w[on].mean(axis=0)))
    assert got >= 1
    assert max(shifts) > 0.03  # one pose for the whole frame puts the cylinder centimetres off


def test_lidar_never_sees_the_robot_from_dynamic_stand():
    core = SimCore("lab_gA", SimCfg())
    hx, hy, hz = g.load_params().base_box_half_extents
    for k in range(50):
        out = core.step(pd_cmd(k))
    fr = out.lidar_frame
    lab = np.flatnonzero(core.m.geom_group == g.GEOM_GROUP_LAB)
    assert np.isin(fr.geom_ids, lab).all()
    rb = quats_to_matrices(core.d.qpos[3:7][None])[0]
    local = (fr.points_world - core.d.qpos[0:3]) @ rb
    inside = (np.abs(local[:, 0]) < hx + 0.1) & (np.abs(local[:, 1]) < hy + 0.15) & (local[:, 2] > -0.2)
    assert not inside.any()


def test_kinematic_unicycle_follows_cmd_vel_and_counts_contacts(one_cylinder):
    core = SimCore(one_cylinder, SimCfg(kinematic=KinematicCfg(enabled=True)))
    for _ in range(500):  # 1 s at the saturation 0.4 m/s (asked 1.0)
        out = core.step(cmd_vel=(1.0, 0.0))
    assert out.truth.position[0] == pytest.approx(1.4, abs=1e-6)
    assert out.truth.kinematic and np.allclose(out.low_state.q, g.HOME_JOINT_ANGLES)
    for _ in range(1500):
        out = core.step(cmd_vel=(0.4, 0.0))
    assert out.truth.obstacle_contacts_total > 0
    for _ in range(300):  # stale command (> 0.5 s) -> stand still
        out = core.step()
    x = out.truth.position[0]
    out = core.step()
    assert out.truth.position[0] == x


def test_same_seed_same_digest_and_different_seed_differs():
    def run(seed):
        core = SimCore("short_corridor", SimCfg(seed=seed))
        for k in range(300):
            core.step(pd_cmd(k))
        return core.truth_digest()

    a, b, c = run(3), run(3), run(4)
    assert a == b and a != c


def test_config_is_validated():
    with pytest.raises(SimBridgeError, match="physics_dt"):
        SimCfg(physics_dt=0.002)
    with pytest.raises(SimBridgeError, match="tick_s"):
        SimCfg(tick_s=0.0025)
    with pytest.raises(SimBridgeError, match="lidar.range_min"):
        LidarCfg(range_min=40.0)
    with pytest.raises(SimBridgeError, match="startup"):
        LowLevelCfg(startup="sit")
    assert dataclasses.replace(SimCfg(), seed=2).seed == 2


def test_low_state_imu_is_consistent_at_rest():
    core = SimCore(None, SimCfg(lidar=LidarCfg(enabled=False)))
    for k in range(500):
        out = core.step(pd_cmd(k))
    assert out.low_state.accel[2] == pytest.approx(9.81, abs=0.3)
    assert out.low_state.foot_force.sum() == pytest.approx(g.load_params().total_mass * 9.81, rel=0.05)
    assert np.abs(out.base_state.position - out.truth.position).max() < 0.05
    m = core.m
    assert m.opt.timestep <= 1e-3 and m.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC


def test_lidar_scan_message_frames_are_consistent(one_cylinder):
    """base pose x sensor_in_base x point = the true hit point (up to the range noise)."""
    core = SimCore(one_cylinder, SimCfg(kinematic=KinematicCfg(enabled=True)))
    for _ in range(50):
        out = core.step(cmd_vel=(0.0, 0.0))
    scan, fr = out.lidar, out.lidar_frame
    assert scan is not None and scan.points.dtype == np.float32 and scan.points.shape == (len(fr.points), 3)
    sib = scan.sensor_in_base
    r_bs = quats_to_matrices(sib[3:][None])[0]
    r_wb = quats_to_matrices(out.truth.quat[None])[0]
    world = out.truth.position + (sib[:3] + scan.points.astype(float) @ r_bs.T) @ r_wb.T
    err = np.linalg.norm(world - fr.points_world, axis=1)
    assert err.max() < 5 * core.cfg.lidar.range_noise_std + 1e-4
    assert scan.frame_period == pytest.approx(0.1)
    from shared_msgs import decode, encode
    from shared_msgs.go2 import LidarScan

    back = decode(encode(scan), LidarScan)
    np.testing.assert_array_equal(back.points, scan.points)


def test_kinematic_scripted_path(one_cylinder):
    cfg = SimCfg(
        lidar=LidarCfg(enabled=False), kinematic=KinematicCfg(enabled=True, cmd_schedule="0.5:0.2:0,1.5:0:0.5")
    )
    core = SimCore(one_cylinder, cfg)
    for _ in range(1000):  # 2 s: still 0.5 s, 0.2 m/s for 1 s, then turning in place
        out = core.step(cmd_vel=(0.4, 0.0))  # ignored: the script wins
    assert out.truth.position[0] == pytest.approx(1.0 + 0.2, abs=1e-9)
    assert out.truth.yaw == pytest.approx(0.5 * 0.5, abs=1e-9)
    with pytest.raises(SimBridgeError, match="cmd_schedule"):
        KinematicCfg(cmd_schedule="1:0.2:0,0.5:0:0")


def test_kinematic_base_through_a_cylinder_counts_footprint_overlap(one_cylinder):
    """The kinematic base passes through the cylinder; the footprint overlap is in the truth every tick."""
    core = SimCore(one_cylinder, SimCfg(kinematic=KinematicCfg(enabled=True)))
    first = core.step(cmd_vel=(0.0, 0.0)).truth
    # 1.2 m to the cylinder centre: nose (0.35 m) + radius (0.2 m) leave 0.65 m of clearance ahead
    assert first.footprint_clearance == pytest.approx(0.65, abs=1e-3)
    assert first.footprint_wall_clearance == pytest.approx(1.0 - 0.35, abs=1e-3)  # the tail to the wall x = 0
    overlap_ticks, clearances = 0, []
    for _ in range(2500):  # 5 s at 0.4 m/s: 2 m, through the cylinder
        tr = core.step(cmd_vel=(0.4, 0.0)).truth
        clearances.append(tr.footprint_clearance)
        overlap_ticks += int(tr.footprint_clearance < 0)
    assert min(clearances) < -0.3  # the base centre went through the cylinder
    # the footprint overlaps the disc while the centre is within r + half-length of it, along x: 1.1 m at 0.4 m/s
    assert overlap_ticks == pytest.approx(1.1 / 0.4 * 500, abs=15)
