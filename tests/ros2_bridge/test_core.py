# cyclonedds types its IDL members in its own type language (t.sequence, t.array), which mypy
# reads as those classes, not as the lists they hold: the checks below cannot apply to them.
# mypy: disable-error-code="arg-type, attr-defined, index, call-overload, misc"
"""The bridge's pure core: ROS inputs refused with a message naming the field, teleop's deadman and
staleness rules on /cmd_vel and /joy, the conversions out, and the stack option that turns it on."""

from __future__ import annotations

import argparse
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from deploy.ros2_opts import add_ros2_args, ros2_error, ros2_options, ros2_placeholders
from deploy.stack import StackError, load_stack
from services.ros2_bridge.core import (
    RosInputError,
    RosOperator,
    cloud_points,
    goal_from_pose,
    joy_to_state,
    lidar_to_cloud,
    obstacles_to_markers,
    odometry_to_ros,
    path_to_ros,
    status_to_ros,
    twist_to_command,
)
from services.ros2_bridge.core import ros_types as R
from shared_msgs import Header, LidarScan, Obstacles, Odometry, PlannerStatus


def tw(vx=0.0, vy=0.0, vz=0.0, wx=0.0, wy=0.0, wz=0.0):
    return R.Twist_(linear=R.Vector3_(x=vx, y=vy, z=vz), angular=R.Vector3_(x=wx, y=wy, z=wz))


def test_twist_in_the_box_is_the_unicycle_command():
    assert twist_to_command(tw(0.3, wz=-0.8), 0.4, 0.8) == (0.3, -0.8)
    assert twist_to_command(tw(-0.4), 0.4, 0.8) == (-0.4, 0.0)


@pytest.mark.parametrize(
    "bad, words",
    [
        (tw(float("nan")), "linear.x = nan is not finite"),
        (tw(wz=float("inf")), "angular.z = inf is not finite"),
        (tw(0.1, wy=float("-inf")), "angular.y = -inf is not finite"),
        (tw(0.1, vy=0.05), "linear.y = 0.05: the robot takes a unicycle command"),
        (tw(wx=0.01), "angular.x = 0.01"),
        (tw(0.41), "linear.x = 0.41 m/s is outside the command box |v| <= 0.4"),
        (tw(wz=-0.9), "angular.z = -0.9 rad/s is outside the command box |omega| <= 0.8"),
    ],
)
def test_twist_refused_names_the_field(bad, words):
    with pytest.raises(RosInputError) as e:
        twist_to_command(bad, 0.4, 0.8)
    assert words in str(e.value) and str(e.value).startswith("/cmd_vel: ")


def test_joy_checked():
    assert joy_to_state(R.Joy_(axes=[0.5, -1.0, 1.0], buttons=[0, 1])) == ([0.5, -1.0, 1.0], [False, True])
    for j, words in (
        (R.Joy_(axes=[float("nan")]), "axes[0] = nan is not finite"),
        (R.Joy_(axes=[0.0, 1.5]), "axes[1] = 1.5 is outside [-1, 1]"),
        (R.Joy_(buttons=[0, 0, 2]), "buttons[2] = 2 is not 0 or 1"),
        (R.Joy_(axes=[0.0] * 65), "at most 64"),
    ):
        with pytest.raises(RosInputError, match=None) as e:
            joy_to_state(j)
        assert words in str(e.value)


def pose(x=3.0, y=1.5, yaw=0.0, frame="odom", q=None):
    qq = q or (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))
    return R.PoseStamped_(
        header=R.Header_(frame_id=frame),
        pose=R.Pose_(position=R.Point_(x=x, y=y), orientation=R.Quaternion_(x=qq[0], y=qq[1], z=qq[2], w=qq[3])),
    )


def test_goal_pose_checked():
    x, y, yaw = goal_from_pose(pose(3.0, 1.5, 2.5), bounds=(5.0, 3.0))
    assert (x, y) == (3.0, 1.5) and math.isclose(yaw, 2.5, abs_tol=1e-12)
    for p, words in (
        (pose(frame="map"), "header.frame_id 'map': the goal must be in 'odom'"),
        (pose(x=float("nan")), "pose.position.x = nan is not finite"),
        (pose(q=(0.0, 0.0, 0.0, 0.5)), "norm 0.5, not a unit quaternion"),
        (pose(q=(math.sin(0.1), 0.0, 0.0, math.cos(0.1))), "tilted 0.200 rad"),
        (pose(x=6.0), "goal (6.000, 1.500) lies outside the floor [0, 5.0] x [0, 3.0]"),
    ):
        with pytest.raises(RosInputError) as e:
            goal_from_pose(p, bounds=(5.0, 3.0))
        assert words in str(e.value)


# ---- the operator rules ------------------------------------------------------------------------


def test_twist_holds_the_deadman_while_it_keeps_coming_then_lets_go():
    op = RosOperator(0.4, 0.8, hold_s=0.5)
    assert op.command(0.0) == (0.0, 0.0, False, False, "ros2")
    op.on_twist(0.3, 0.1, 10.0)
    assert op.command(10.2) == (0.3, 0.1, True, False, "ros2:cmd_vel")
    assert op.command(10.5) == (0.3, 0.1, True, False, "ros2:cmd_vel")
    assert op.command(10.51) == (0.0, 0.0, False, False, "ros2")  # stale: let go
    op.on_twist(0.3, 0.1, 11.0)
    op.drop_twist()  # a refused Twist after it: released at once, not after hold_s
    assert op.command(11.01) == (0.0, 0.0, False, False, "ros2")


def joy(v=0.0, w=0.0, deadman=False, estop=False, reset=False):
    b = [False] * 12
    b[4], b[1], b[9] = deadman, estop, reset
    return [0.0, v, 0.0, w, 0.0, 0.0], b


def test_joy_needs_the_deadman_latches_the_estop_and_wins_over_twist():
    op = RosOperator(0.4, 0.8, hold_s=0.5)
    op.on_twist(0.2, 0.0, 0.0)
    op.on_joy(*joy(v=1.0, w=0.5), t=0.0)  # sticks without the deadman: zero, and the Joy wins
    assert op.command(0.1) == (0.0, 0.0, False, False, "ros2:joy")
    op.on_joy(*joy(v=1.0, w=-0.5, deadman=True), t=0.2)
    v, w, dm, es, dev = op.command(0.3)
    assert dm and not es and dev == "ros2:joy" and v == pytest.approx(0.4) and w < 0  # teleop's scaling
    op.on_joy(*joy(v=1.0, deadman=True, estop=True), t=0.4)
    op.on_joy(*joy(v=1.0, deadman=True), t=0.5)  # the e-stop button released: still latched
    assert op.command(0.6) == (0.0, 0.0, False, True, "ros2:joy")
    assert op.command(5.0)[3] and not op.command(5.0)[2]  # even once the Joy is stale
    op.on_twist(0.3, 0.0, 5.0)
    assert op.command(5.1)[:4] == (0.0, 0.0, False, True)  # a Twist cannot override a latched e-stop
    op.on_joy(*joy(reset=True), t=6.0)
    assert op.command(6.1) == (0.0, 0.0, False, False, "ros2:joy")
    assert op.command(6.7) == (0.0, 0.0, False, False, "ros2")


# ---- out -----------------------------------------------------------------------------------------


def test_cloud_round_trip_and_fields():
    rng = np.random.default_rng(1)
    pts = rng.normal(size=(500, 3)).astype("<f4")
    scan = LidarScan(header=Header(stamp_ns=3_100_000_000), points=pts, time_offsets=np.zeros(500, "<f4"))
    c = lidar_to_cloud(scan)
    assert [f.name for f in c.fields] == ["x", "y", "z", "t"]  # no intensity field without intensities
    assert (c.header.stamp.sec, c.header.stamp.nanosec, c.header.frame_id) == (3, 100_000_000, "lidar")
    assert np.array_equal(cloud_points(R.PointCloud2_.deserialize(c.serialize())), pts)
    empty = lidar_to_cloud(LidarScan(header=Header(), points=np.zeros((0, 3), "<f4")))
    assert empty.width == 0 and len(bytes(empty.data)) == 0


def test_odometry_twist_is_the_body_frame_finite_difference():
    c = np.eye(3) * 1e-4
    a = Odometry(header=Header(stamp_ns=1_000_000_000), x=1.0, y=1.0, yaw=math.pi / 2, covariance=c)
    b = Odometry(header=Header(stamp_ns=1_100_000_000), x=1.0, y=1.03, yaw=math.pi / 2 + 0.02, covariance=c)
    o = odometry_to_ros(b, a)
    assert o.twist.twist.linear.x == pytest.approx(0.3, rel=1e-3) and abs(o.twist.twist.linear.y) < 1e-2
    assert o.twist.twist.angular.z == pytest.approx(0.2)
    assert o.twist.covariance[0] == pytest.approx(2e-4 / 0.01) and o.twist.covariance[35] == pytest.approx(2e-2)
    first = odometry_to_ros(a, None)
    assert first.twist.twist.linear.x == 0.0 and first.twist.covariance[0] >= 1e6  # unknown, not zero
    assert first.pose.covariance[14] >= 1e6 and first.pose.covariance[35] == 1e-4  # z unknown, yaw ours


def test_markers_path_and_status():
    ob = Obstacles(
        header=Header(stamp_ns=5),
        centres=np.array([[1.0, 2.0], [3.0, 1.0]]),
        radii=np.array([0.1, 0.2]),
        ids=np.array([7, 8]),
        confidence=np.array([1.0, 0.5]),
        walls=np.zeros((0, 4)),
    )
    mk = obstacles_to_markers(ob).markers
    assert mk[0].action == 3 and [m.id for m in mk[1:]] == [7, 8] and mk[2].scale.x == pytest.approx(0.4)
    stt = PlannerStatus(header=Header(stamp_ns=7), predicted_path=np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.1]]))
    assert len(path_to_ros(stt).poses) == 2
    assert status_to_ros(stt).level == 0
    fb = status_to_ros(PlannerStatus(header=Header(), mode="fallback"))
    assert fb.level == 1 and fb.message.startswith("mode fallback")
    assert status_to_ros(stt, odom_quality="low_fitness").level == 1


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=200))
def test_random_payloads_raise_but_never_crash(raw):
    for typ in (R.Twist_, R.Joy_, R.PoseStamped_):
        try:
            typ.deserialize(raw)
        except Exception:
            pass  # the node counts it as a refused input


# ---- the stack option ------------------------------------------------------------------------------


def _args(*argv):
    p = argparse.ArgumentParser()
    p.add_argument("--operator", default="sim")
    add_ros2_args(p)
    return p.parse_args(argv)


def test_ros2_flags(monkeypatch):
    monkeypatch.delenv("ROS_DOMAIN_ID", raising=False)
    assert ros2_options(_args()) == frozenset() and ros2_error(_args()) == ""
    a = _args("--ros2", "--operator", "ros2", "--ros-domain-id", "42")
    assert ros2_options(a) == {"ros2", "ros2_operator"} and ros2_placeholders(a) == {
        "ros_domain_id": "42",
        "ros2_operator": "true",
    }
    monkeypatch.setenv("ROS_DOMAIN_ID", "7")
    assert ros2_placeholders(_args("--ros2"))["ros_domain_id"] == "7"
    assert "needs --ros2" in ros2_error(_args("--operator", "ros2"))
    assert "0-232" in ros2_error(_args("--ros2", "--ros-domain-id", "233"))
    monkeypatch.setenv("ROS_DOMAIN_ID", "abc")
    assert "not a number" in ros2_error(_args("--ros2"))
    assert ros2_error(_args()) == ""  # without --ros2 the variable is none of tandem up's business
    assert "needs --ros2" in ros2_error(_args("--ros-domain-id", "3"))


def test_stack_option_gates_the_bridge_and_teleop(tmp_path):
    for name in ("sim", "go2"):
        s = load_stack(name)
        off = [x.name for x in s.for_profile("sim", True)]
        on = [x.name for x in s.for_profile("sim", True, frozenset({"ros2"}))]
        op = [x.name for x in s.for_profile("sim", True, frozenset({"ros2", "ros2_operator"}))]
        assert "ros2_bridge" not in off and "teleop" in off
        assert "ros2_bridge" in on and "teleop" in on
        assert "ros2_bridge" in op and "teleop" not in op
    bad = tmp_path / "bad.toml"
    bad.write_text('[[service]]\nname = "a"\nmodule = "services.teleop"\nonly_with = "foxes"\n')
    with pytest.raises(StackError, match="only_with: 'foxes' is not '' or one of ros2, ros2_operator"):
        load_stack(bad)


def test_qos_profiles_are_ros2s():
    from cyclonedds.core import Policy
    from cyclonedds.util import duration

    from services.ros2_bridge.dds import IN_TOPICS, OUT_TOPICS, QOS

    rel = Policy.Reliability.Reliable(duration(milliseconds=100))
    xcdr1 = Policy.DataRepresentation(use_cdrv0_representation=True)

    def has(profile, *policies):
        q = list(QOS[profile])
        return all(p in q for p in policies)

    assert has("default", rel, Policy.History.KeepLast(10), Policy.Durability.Volatile, xcdr1)
    assert has("sensor", Policy.Reliability.BestEffort, Policy.History.KeepLast(5), Policy.Durability.Volatile)
    assert has("clock", Policy.Reliability.BestEffort, Policy.History.KeepLast(1))
    assert has("static", rel, Policy.History.KeepLast(1), Policy.Durability.TransientLocal)
    assert has("input", Policy.Reliability.BestEffort, Policy.History.KeepLast(10))
    assert {n: p for n, (_, p) in OUT_TOPICS.items() if p != "default"} == {
        "/scan": "sensor",
        "/clock": "clock",
        "/tf_static": "static",
    }
    assert {p for _, p in IN_TOPICS.values()} == {"input"}
