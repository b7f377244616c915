"""The viewer's pure core: stack messages in, Foxglove messages out (no Zenoh, no server)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import shared_msgs
from services.common.scenario import load_scenario
from services.viewer.core import CHANNELS, JSON_SCHEMAS, ViewerCore, ViewerCoreConfig, ViewerInputError
from services.viewer.layout import classic_layout, sdk_layout
from services.viewer.node import ViewerConfigError, parse_ws_url
from shared_msgs import Header
from tests.conftest import REPO


def _pb(msg: object) -> object:
    """A foxglove-sdk message, encoded and read back with its own schema (protobuf)."""
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    schema = type(msg).get_schema()  # type: ignore[attr-defined]
    pool = descriptor_pool.DescriptorPool()
    for fd in descriptor_pb2.FileDescriptorSet.FromString(schema.data).file:
        pool.Add(fd)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name)).FromString(msg.encode())  # type: ignore[attr-defined]


def _by(outs: list) -> dict:
    return {o.channel: (o.message if isinstance(o.message, dict) else _pb(o.message)) for o in outs}


def _h(t_ns: int) -> Header:
    return Header(stamp_ns=t_ns, seq=0, source="test")


def test_room_holds_the_scenarios_cylinders_d_th_circles_walls_and_goal():
    sc = load_scenario("lab_gA")
    by = _by(ViewerCore(sc).room(0))
    ents = {e.id: e for e in by["/scene/room"].entities}
    cyl = ents["cylinders"]
    assert len(cyl.cylinders) == len(sc.world.obstacles)
    for c, o in zip(cyl.cylinders, sc.world.obstacles, strict=True):
        assert (c.pose.position.x, c.pose.position.y, c.size.x, c.size.z) == (
            o.x,
            o.y,
            2 * o.r,
            sc.world.obstacle_height,
        )
    circles = cyl.lines[1:]
    for ln, o in zip(circles, sc.world.obstacles, strict=True):
        r = [math.hypot(p.x - o.x, p.y - o.y) for p in ln.points]
        assert np.allclose(r, sc.planner.d_th)
    assert len(ents["walls"].cubes) == 4
    gx, gy, _ = sc.goal.pose
    assert (ents["goal"].arrows[0].pose.position.x, ents["goal"].arrows[0].pose.position.y) == (gx, gy)
    assert by["/tf"].transforms[0].child_frame_id == "odom"


def test_odometry_gives_the_tf_and_the_footprint():
    core = ViewerCore()
    outs = core.feed("perception/odometry", shared_msgs.Odometry(header=_h(100_000_000), x=1.0, y=2.0, yaw=0.5))
    assert {o.channel: o.log_time_ns for o in outs}["/tf"] == 100_000_000
    by = _by(outs)
    base = next(t for t in by["/tf"].transforms if t.child_frame_id == "base")
    assert (base.parent_frame_id, base.translation.x, base.translation.y) == ("odom", 1.0, 2.0)
    assert math.isclose(2 * math.atan2(base.rotation.z, base.rotation.w), 0.5)
    box = by["/scene/robot"].entities[0].cubes[0]
    assert math.isclose(box.size.x, 0.70) and math.isclose(box.size.y, 0.31)  # the Go2's footprint


def test_scans_are_thinned_by_stack_time_and_keep_their_points():
    core = ViewerCore(cfg=ViewerCoreConfig(lidar_hz=5.0))
    pts = np.arange(30, dtype="<f4").reshape(10, 3)
    kept = []
    for k in range(10):  # 10 Hz scans for 1 s
        scan = shared_msgs.LidarScan(
            header=_h(k * 100_000_000), points=pts, time_offsets=np.zeros(10, "<f4"), intensity=np.ones(10, "<f4"),
            sensor_in_base=np.array([0.1, 0, 0.2, 1, 0, 0, 0.0]),
        )  # fmt: skip
        kept += core.feed("go2/lidar", scan)
    assert [o.log_time_ns for o in kept] == [0, 200_000_000, 400_000_000, 600_000_000, 800_000_000]
    pc = _pb(kept[0].message)
    assert pc.point_stride == 16 and [f.name for f in pc.fields] == ["x", "y", "z", "intensity"]
    assert np.array_equal(np.frombuffer(pc.data, "<f4").reshape(-1, 4)[:, :3], pts)
    # every scan when thinning is off (the export)
    core = ViewerCore(cfg=ViewerCoreConfig(lidar_hz=0.0))
    assert all(core.feed("go2/lidar", scan) for _ in range(3))


def test_planner_status_gives_both_paths_and_the_plot():
    core = ViewerCore()
    core.feed("perception/odometry", shared_msgs.Odometry(header=_h(0), x=0.0, y=0.0, yaw=0.0))
    path = np.column_stack([np.linspace(0, 1, 11), np.zeros(11), np.zeros(11)])
    st = shared_msgs.PlannerStatus(
        header=_h(30_000_000), theta_hat=np.array([1.0, 2, 3, 4]), u_h_pred=np.array([0.5, 0.0]),
        predicted_path=path, lam=0.35, solve_ms=4.5,
    )  # fmt: skip
    by = _by(core.feed("planner/status", st))
    assert [p.position.x for p in by["/planner/path"].poses] == list(path[:, 0])
    human = by["/planner/human_path"].poses
    assert len(human) == len(path) and math.isclose(human[-1].position.x, 0.5 * 0.1 * 10)  # u_h held 10 steps
    assert by["/plot/planner"]["theta_hat"] == [1.0, 2.0, 3.0, 4.0] and by["/plot/planner"]["lambda"] == 0.35
    json.dumps(by["/plot/planner"])  # plain JSON


def test_commands_arrows_and_words():
    core = ViewerCore(cfg=ViewerCoreConfig(commands_hz=0.0))
    core.feed("teleop/command", shared_msgs.TeleopCommand(header=_h(0), v=0.4, omega=0.2, deadman=True))
    outs = core.feed("planner/cmd_vel", shared_msgs.CmdVel(header=_h(0), v=-0.2, omega=0.0, mode="shared"))
    by = _by(outs)
    ent = by["/scene/commands"].entities[0]
    op, bl = ent.arrows
    assert math.isclose(op.shaft_length, 0.4) and math.isclose(bl.shaft_length, 0.2)
    # the blended command backs up: its arrow points backwards
    assert math.isclose(abs(2 * math.atan2(bl.pose.orientation.z, bl.pose.orientation.w)), math.pi)
    assert "mode shared" in ent.texts[0].text and by["/plot/commands"]["operator_v"] == 0.4


def test_unknown_topics_are_ignored_and_impossible_values_refused():
    core = ViewerCore()
    assert core.feed("go2/base_state", shared_msgs.BaseState(header=_h(0))) == []
    bad = shared_msgs.Obstacles(header=_h(0), centres=np.array([[np.nan, 0.0]]), radii=np.array([0.1]),
                                ids=np.array([1]), confidence=np.array([1.0]), walls=np.zeros((0, 4)))  # fmt: skip
    with pytest.raises(ViewerInputError, match="perception/obstacles: centres: not finite"):
        core.feed("perception/obstacles", bad)
    assert core.rejected == {"perception/obstacles": 1}


def test_every_channel_has_a_schema_and_the_misses_sum():
    for name, schema in CHANNELS.items():
        assert schema == "json" and name in JSON_SCHEMAS or schema != "json"
    core = ViewerCore()
    core.feed("health/wbc", shared_msgs.Health(header=_h(0), service="wbc", deadline_misses=3))
    (out,) = core.feed("health/planner", shared_msgs.Health(header=_h(0), service="planner", deadline_misses=2))
    assert out.message == {"total": 5, "planner": 2, "wbc": 3}
    assert core.feed("health/planner", shared_msgs.Health(header=_h(0), service="planner", deadline_misses=2)) == []


def test_listen_urls():
    assert parse_ws_url("ws://127.0.0.1:8765") == ("127.0.0.1", 8765)
    assert parse_ws_url("ws://0.0.0.0:8799/") == ("0.0.0.0", 8799)
    for bad in (
        "http://127.0.0.1:8765",
        "ws://127.0.0.1",
        "ws://:8765",
        "127.0.0.1:8765",
        "ws://h:99999",
        "ws://h:1/x",
    ):
        with pytest.raises(ViewerConfigError, match="is not ws://HOST:PORT"):
            parse_ws_url(bad)


def test_the_committed_layouts_are_the_generated_ones():
    layout = json.loads((REPO / "docs" / "foxglove_layout.json").read_text())
    assert layout == classic_layout()
    assert (REPO / "docs" / "foxglove_layout.sdk.json").read_text() == sdk_layout()
    topics = layout["configById"]["3D!tandem"]["topics"]
    assert set(topics) <= set(CHANNELS)
    for cfg in layout["configById"].values():
        for p in cfg.get("paths", []):
            assert p["value"].split(".")[0] in CHANNELS, p


def test_tandem_up_refuses_a_bad_foxglove_url_and_the_robot_profile_at_once():
    import subprocess
    import sys

    from tests.conftest import env

    for args, want in (
        (["--foxglove", "http://127.0.0.1:8765"], "--foxglove: 'http://127.0.0.1:8765' is not ws://HOST:PORT"),
        (["--foxglove", "--profile", "robot"], "--foxglove starts the viewer on the workstation side"),
    ):
        r = subprocess.run(
            [sys.executable, "-m", "deploy.cli", "up", *args], cwd=REPO, env=env(), capture_output=True, text=True,
            timeout=120,
        )  # fmt: skip
        assert r.returncode == 2 and want in r.stderr and "Traceback" not in r.stderr, r.stderr


def _compose(tfs: dict, frame: str) -> np.ndarray:
    """The 4x4 pose of ``frame`` in ``body`` by chaining the FrameTransforms up to ``body``."""
    out = np.eye(4)
    while frame != "body":
        tf = tfs[frame]
        qx, qy, qz, qw = tf.rotation.x, tf.rotation.y, tf.rotation.z, tf.rotation.w
        r = np.array(
            [
                [1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qz * qw), 2 * (qx * qz + qy * qw)],
                [2 * (qx * qy + qz * qw), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qx * qw)],
                [2 * (qx * qz - qy * qw), 2 * (qy * qz + qx * qw), 1 - 2 * (qx * qx + qy * qy)],
            ]
        )
        h = np.eye(4)
        h[:3, :3] = r
        h[:3, 3] = [tf.translation.x, tf.translation.y, tf.translation.z]
        out = h @ out
        frame = tf.parent_frame_id
    return out


def test_legs_tf_puts_the_feet_where_pinocchio_does():
    """The legs' TF from go2/low_state against Pinocchio's forward kinematics of the same model."""
    import pinocchio as pin

    from services.go2_model.model import load_pinocchio_model

    core = ViewerCore(None)
    rng = np.random.default_rng(3)
    q = np.tile([0.1, 0.8, -1.6], 4) + rng.uniform(-0.3, 0.3, 12)
    outs = core.feed("go2/low_state", shared_msgs.LowState(header=Header(stamp_ns=10**9), q=q, dq=np.zeros(12)))
    assert [o.channel for o in outs] == ["/tf/legs"]
    tfs = {t.child_frame_id: t for t in _by(outs)["/tf/legs"].transforms}
    assert tfs["body"].parent_frame_id == "base" and len(tfs) == 1 + 12 + 4
    model, feet = load_pinocchio_model()
    data = model.createData()
    qp = np.concatenate([[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0], q])  # base at the origin, upright
    pin.framesForwardKinematics(model, data, qp)
    for name in feet:
        want = data.oMf[model.getFrameId(name)].translation
        np.testing.assert_allclose(_compose(tfs, name)[:3, 3], want, atol=1e-9)
    # thinned to legs_hz of stack time, and impossible angles refused
    assert core.feed("go2/low_state", shared_msgs.LowState(header=Header(stamp_ns=10**9 + 2_000_000), q=q)) == []
    bad = q.copy()
    bad[4] = np.nan
    with pytest.raises(ViewerInputError, match="low_state.q"):
        core.feed("go2/low_state", shared_msgs.LowState(header=Header(stamp_ns=2 * 10**9), q=bad))
