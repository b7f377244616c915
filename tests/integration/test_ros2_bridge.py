"""A ROS 2 node drives the robot: `tandem up --ros2 --operator ros2` in lockstep (kinematic base,
the real router and every process of the sim stack), and a second DDS participant in this
test process playing a ROS 2 node with types generated from rosbags' ROS 2 definitions
(tests/ros2_bridge/ros_peer.py, nothing of the bridge imported).

The node publishes /cmd_vel (geometry_msgs/Twist) at 20 Hz of wall time by a script in the
stack time it reads back from /odom (nav_msgs/Odometry): still, then forward at 0.3 m/s, then
turning in place at 0.5 rad/s, then one NaN Twist and silence. It also sends a /goal_pose in a
wrong frame (refused) and one in odom (forwarded to mission/goal), and forged bytes on
/cmd_vel (0x07 throughout: a Twist of 8.3e-275 in every component, refused as lateral). Cyclone DDS
itself refuses to send a payload shorter than a Twist. Asserted: the speeds /odom
reports over each phase's inner window are the commanded ones; under a stream of NaN Twists
the bridge's teleop/command holds no deadman and the robot stands still; mission/goal
carries the goal; the bridge's health counts the refused inputs.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
import zenoh
from cyclonedds._clayer import ddspy_write

import shared_msgs as m
from services.runtime import RuntimeConfig, zenoh_config
from tests.conftest import REPO, env, free_port

pytest.importorskip("rosbags")
from tests.ros2_bridge.ros_peer import BEST_EFFORT, RosPeer, ros_type  # noqa: E402

DOMAIN = 42  # this test's ROS domain (tests use 40-49)
V_CMD, W_CMD = 0.3, 0.5
T_FWD, T_TURN, T_NAN, T_END = 1.0, 4.0, 6.5, 10.0  # phase starts [s of stack time]


def _stack(tmp_path):
    """The shipped sim stack with the bridge's DDS on loopback (unicast discovery on 127.0.0.1)."""
    src = (REPO / "deploy" / "stacks" / "sim.toml").read_text()
    old = '"--operator-input", "{ros2_operator}"]'
    assert old in src
    p = tmp_path / "sim_loopback.toml"
    p.write_text(src.replace(old, '"--operator-input", "{ros2_operator}", "--loopback", "true"]'))
    return p


def test_ros2_node_drives_by_cmd_vel_and_reads_odom(tmp_path):
    port = free_port()
    peer = RosPeer(DOMAIN)
    Twist, Vec = ros_type("geometry_msgs/msg/Twist"), ros_type("geometry_msgs/msg/Vector3")
    Pose, Hdr = ros_type("geometry_msgs/msg/PoseStamped"), ros_type("std_msgs/msg/Header")
    Odom, Cloud = ros_type("nav_msgs/msg/Odometry"), ros_type("sensor_msgs/msg/PointCloud2")
    cmd = peer.publisher("/cmd_vel", "geometry_msgs/msg/Twist")
    goal = peer.publisher("/goal_pose", "geometry_msgs/msg/PoseStamped")
    odom = peer.subscription("/odom", "nav_msgs/msg/Odometry")
    scan = peer.subscription("/scan", "sensor_msgs/msg/PointCloud2", BEST_EFFORT)
    run_dir = tmp_path / "run"
    up = subprocess.Popen(
        [sys.executable, "-m", "deploy.cli", "up", "--stack", str(_stack(tmp_path)), "--ros2", "--operator", "ros2",
         "--ros-domain-id", str(DOMAIN), "--kinematic", "--mode", "baseline", "--scenario", "short_corridor",
         "--duration", str(T_END), "--port", str(port), "--run-dir", str(run_dir), "--json", "--quiet"],
        cwd=REPO, env=env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        _drive(up, run_dir, port, cmd, goal, odom, scan, Twist, Vec, Pose, Hdr, Odom, Cloud)
    finally:
        if up.poll() is None:
            up.kill()
            up.wait(timeout=30)


def _drive(up, run_dir, port, cmd, goal, odom, scan, Twist, Vec, Pose, Hdr, Odom, Cloud):
    out: dict = {}

    def collect() -> None:
        out["stdout"], out["stderr"] = up.communicate()

    threading.Thread(target=collect, daemon=True).start()
    poses: list[tuple[float, float, float, float]] = []  # (t [s], x, y, yaw) from /odom
    clouds = 0
    goals: list = []
    health: list = []
    teleop: list = []
    sess = None
    goal_sent = garbage_sent = False
    nan_sent = 0
    t_wall_end = time.monotonic() + 300
    while up.poll() is None and time.monotonic() < t_wall_end:
        for s in odom.take(N=100):
            if not isinstance(s, Odom):  # a sample without data (the writer went away)
                continue
            q = s.pose.pose.orientation
            poses.append((s.header.stamp.sec + s.header.stamp.nanosec * 1e-9, s.pose.pose.position.x,
                          s.pose.pose.position.y, 2 * math.atan2(q.z, q.w)))  # fmt: skip
        clouds += sum(isinstance(c, Cloud) for c in scan.take(N=100))
        t = poses[-1][0] if poses else -1.0
        if sess is None and poses:  # the router is up: watch the stack's side too
            sess = zenoh.open(zenoh_config(RuntimeConfig(connect=[f"tcp/127.0.0.1:{port}"])))
            sess.declare_subscriber("tandem/go2/mission/goal", lambda smp: goals.append(
                m.decode(smp.payload.to_bytes(), m.MissionGoal)))  # fmt: skip
            sess.declare_subscriber("tandem/go2/health/ros2_bridge", lambda smp: health.append(
                m.decode(smp.payload.to_bytes(), m.Health)))  # fmt: skip
            sess.declare_subscriber("tandem/go2/teleop/command", lambda smp: teleop.append(
                m.decode(smp.payload.to_bytes(), m.TeleopCommand)))  # fmt: skip
        if health and not goal_sent and t >= 0.3:  # health seen: the subscriptions are in place
            wrong = Pose(header=Hdr(frame_id="map"))
            wrong.pose.position.x, wrong.pose.position.y = 4.0, 1.5
            goal.write(wrong)
            right = Pose(header=Hdr(frame_id="odom"))
            right.pose.position.x, right.pose.position.y = 4.0, 2.0
            right.pose.orientation.z, right.pose.orientation.w = math.sin(0.25), math.cos(0.25)  # yaw 0.5
            goal.write(right)
            goal_sent = True
        if not garbage_sent and t >= T_NAN:  # forged bytes, 12 more than a Twist (with the NaNs)
            assert ddspy_write(cmd._ref, b"\x00\x01\x00\x00" + b"\x07" * 60) == 0
            garbage_sent = True
        if T_FWD <= t < T_TURN:
            cmd.write(Twist(linear=Vec(x=V_CMD), angular=Vec()))
        elif T_TURN <= t < T_NAN:
            cmd.write(Twist(linear=Vec(), angular=Vec(z=W_CMD)))
        elif t >= T_NAN:  # NaN Twists, as often as the valid ones: refused, never a held deadman
            cmd.write(Twist(linear=Vec(x=float("nan")), angular=Vec()))
            nan_sent += 1
        time.sleep(0.05)
    if up.poll() is None:
        up.kill()
        pytest.fail("tandem up did not end in 300 s")
    time.sleep(0.5)
    if sess is not None:
        sess.close()
    assert up.returncode == 0, out.get("stderr", "")[-3000:]
    summary = json.loads(out["stdout"])
    assert "teleop" not in summary["exit_codes"] and summary["exit_codes"]["ros2_bridge"] == 0
    assert summary["failures"] == []

    a = np.array(poses)
    assert a.shape[0] >= 0.8 * T_END * 10, f"{a.shape[0]} odometry frames over {T_END} s at 10 Hz"
    assert clouds > 0, "no /scan PointCloud2 received"

    def window(t0, t1):
        w = a[(a[:, 0] >= t0) & (a[:, 0] <= t1)]
        assert w.shape[0] >= 5, f"too few /odom frames in [{t0}, {t1}] s"
        dt = w[-1, 0] - w[0, 0]
        return np.hypot(w[-1, 1] - w[0, 1], w[-1, 2] - w[0, 2]) / dt, np.unwrap(w[:, 3])[-1] - np.unwrap(w[:, 3])[0], dt

    still_v, still_w, _ = window(0.0, T_FWD)
    fwd_v, fwd_dyaw, fwd_dt = window(T_FWD + 1.0, T_TURN)  # after the lag of this loop and the ramp
    turn_v, turn_dyaw, turn_dt = window(T_TURN + 1.0, T_NAN)
    stop_v, stop_dyaw, stop_dt = window(T_NAN + 1.5, T_END)
    print(f"speeds: still {still_v:.3f} m/s; forward {fwd_v:.3f} m/s (cmd {V_CMD}), yaw rate {fwd_dyaw / fwd_dt:.3f}; "
          f"turn {turn_dyaw / turn_dt:.3f} rad/s (cmd {W_CMD}), {turn_v:.3f} m/s; after the NaN {stop_v:.3f} m/s, "
          f"{stop_dyaw / stop_dt:.3f} rad/s")  # fmt: skip
    assert still_v < 0.03
    assert abs(fwd_v - V_CMD) < 0.1 * V_CMD and abs(fwd_dyaw / fwd_dt) < 0.05
    assert abs(turn_dyaw / turn_dt - W_CMD) < 0.1 * W_CMD and turn_v < 0.05
    assert stop_v < 0.03 and abs(stop_dyaw / stop_dt) < 0.03

    # /goal_pose in odom became the mission goal; the one in "map" did not
    assert [(g.x, g.y) for g in goals] == [(4.0, 2.0)], goals
    assert math.isclose(goals[0].yaw, 0.5, abs_tol=1e-9) and goals[0].header.source == "ros2_bridge"
    # the bridge drove teleop/command (as ros2:cmd_vel), and under the stream of NaNs let go
    assert any(c.deadman and c.device == "ros2:cmd_vel" and c.v == V_CMD for c in teleop)
    late = [c for c in teleop if c.header.stamp_ns > (T_NAN + 1.0) * 1e9]
    assert late and not any(c.deadman or c.v or c.omega for c in late), late[:3]
    # health counts both refused inputs and names them
    last = health[-1]
    detail = json.loads(last.detail_json)
    assert nan_sent >= 5
    assert 2 <= detail["rejected"]["/cmd_vel"] <= nan_sent + 1 and detail["rejected"]["/goal_pose"] == 1, detail
    assert last.bad_messages == detail["rejected"]["/cmd_vel"] + 1
    assert summary["bad_messages"]["ros2_bridge"] >= last.bad_messages
    assert detail["accepted"]["/goal_pose"] == 1 and detail["accepted"]["/cmd_vel"] > 20
    log = (run_dir / "logs" / "ros2_bridge.log").read_text()
    assert "/cmd_vel: linear.x = nan is not finite" in log
    assert "/cmd_vel: linear.y = 8.3138" in log  # the forged bytes
    assert "/goal_pose: header.frame_id 'map'" in log


def test_kill_9_of_the_ros2_node_while_it_drives_stops_the_robot(tmp_path):
    """kill -9 of the ROS 2 node (its own process) once it has driven the robot at 0.2 m/s for 1 s by
    /cmd_vel (wall clock, kinematic): no more Twists, the bridge lets go after its hold time, and the
    robot comes to rest while the stack runs on; the run then ends normally (Ctrl-C)."""
    import os
    import signal

    port = free_port()
    driver = subprocess.Popen(
        [sys.executable, "-m", "tests.ros2_bridge.ros_driver", str(DOMAIN + 1), "0.2", "0.0"],
        cwd=REPO, env=env(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )  # fmt: skip
    up = subprocess.Popen(
        [sys.executable, "-m", "deploy.cli", "up", "--stack", str(_stack(tmp_path)), "--ros2", "--operator", "ros2",
         "--ros-domain-id", str(DOMAIN + 1), "--kinematic", "--realtime", "--mode", "baseline", "--scenario",
         "short_corridor", "--duration", "60", "--port", str(port), "--run-dir", str(tmp_path / "run"), "--json",
         "--quiet"],
        cwd=REPO, env=env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    truth: list[tuple[float, float]] = []  # (stack time [s], planar speed [m/s])
    now = [0.0]  # the stack time of the newest 10 Hz clock (light: never behind, unlike 500 Hz sim/truth)
    sess = None
    t_kill = None
    try:
        t_wall_end = time.monotonic() + 240
        while time.monotonic() < t_wall_end and up.poll() is None:
            if sess is None:
                try:
                    sess = zenoh.open(zenoh_config(RuntimeConfig(connect=[f"tcp/127.0.0.1:{port}"])))
                except zenoh.ZError:
                    time.sleep(0.5)
                    continue
                sess.declare_subscriber("tandem/go2/sim/truth", lambda smp: truth.append(_speed(smp)))
                sess.declare_subscriber("tandem/go2/clock/hz/10", lambda smp: now.__setitem__(0, _tick_s(smp)))
            recent = [v for tt, v in truth[-2000:] if tt >= now[0] - 1.0]
            if t_kill is None and now[0] >= 2.0 and recent and np.median(recent) > 0.15:  # driving for 1 s
                os.kill(driver.pid, signal.SIGKILL)
                t_kill = now[0]
            if t_kill is not None and now[0] >= t_kill + 5.0:
                break
            time.sleep(0.05)
        up.send_signal(signal.SIGINT)  # the end of the run, as Ctrl-C
        stdout, stderr = up.communicate(timeout=120)
    finally:
        for p in (up, driver):
            if p.poll() is None:
                p.kill()
                p.wait(timeout=30)
        if sess is not None:
            sess.close()
    assert t_kill is not None, "the ROS 2 node never got the robot moving at 0.2 m/s"
    assert up.returncode == 0, stderr[-3000:]
    a = np.array(truth)
    rest = a[a[:, 0] >= t_kill + 1.5]
    moving_until = a[(a[:, 0] >= t_kill - 1.0) & (a[:, 0] < t_kill)]
    print(f"killed at {t_kill:.2f} s at {np.median(moving_until[:, 1]):.3f} m/s; max speed from 1.5 s after the "
          f"kill to the end ({a[-1, 0]:.1f} s): {rest[:, 1].max():.4f} m/s")  # fmt: skip
    after = a[a[:, 0] >= t_kill]
    t_rest = after[np.argmax(after[:, 1] < 0.01), 0]
    print(f"at rest (< 0.01 m/s) {t_rest - t_kill:.3f} s after the kill")
    assert np.median(moving_until[:, 1]) > 0.15
    assert rest.shape[0] > 500 and rest[:, 1].max() < 0.01
    assert json.loads(stdout)["failures"] == []


def _tick_s(smp) -> float:
    c = m.decode(smp.payload.to_bytes(), m.Clock)
    return c.tick * c.period_ns / 1e9


def _speed(smp) -> tuple[float, float]:
    tr = m.decode(smp.payload.to_bytes(), m.SimTruth)
    return tr.header.stamp_ns / 1e9, float(np.hypot(tr.lin_vel[0], tr.lin_vel[1]))
