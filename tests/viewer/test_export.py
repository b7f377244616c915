"""tandem export --to rosbag2 | foxglove of a recorded lockstep run, read back with independent
readers (rosbags' AnyReader; the mcap package with Google's protobuf runtime) and compared with
the recording itself (services/recorder read_run)."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from services.common.scenario import load_scenario
from services.recorder.core.mcap_io import read_run
from tests.conftest import REPO, env, free_port

pytest.importorskip("rosbags")
pytest.importorskip("google.protobuf")

SCENARIO = "short_corridor"


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("export") / "run"
    r = subprocess.run(
        [sys.executable, "-m", "deploy.cli", "up", "--scenario", SCENARIO, "--kinematic", "--duration", "4",
         "--port", str(free_port()), "--run-dir", str(d), "--quiet"],
        cwd=REPO, env=env(), capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr[-3000:]
    return d


def _export(run: Path, to: str, out: Path) -> None:
    r = subprocess.run(
        [sys.executable, "-m", "deploy.cli", "export", str(run), "--to", to, "--out", str(out)],
        cwd=REPO, env=env(), capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr[-3000:]
    assert "tandem export:" in r.stderr


def _recorded(run: Path) -> dict[str, list[Any]]:
    out: dict[str, list[Any]] = {}
    for name, msg in read_run(run / "run.mcap"):
        out.setdefault(name, []).append(msg)
    return out


def _yaw(q: Any) -> float:
    return math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z))


def test_rosbag2_reads_back_with_rosbags(run: Path, tmp_path: Path) -> None:
    from rosbags.highlevel import AnyReader

    bag = tmp_path / "bag"
    _export(run, "rosbag2", bag)
    meta = (bag / "metadata.yaml").read_text()
    assert "storage_identifier: mcap" in meta and "serialization_format: cdr" in meta
    rec = _recorded(run)
    got: dict[str, list[tuple[int, Any]]] = {}
    with AnyReader([bag]) as reader:  # the types come from the bag's own ros2msg definitions
        types = {c.topic: c.msgtype for c in reader.connections}
        for conn, t, raw in reader.messages():
            got.setdefault(conn.topic, []).append((t, reader.deserialize(raw, conn.msgtype)))
    assert types["/cmd_vel"] == "geometry_msgs/msg/Twist"
    assert types["/odom"] == "nav_msgs/msg/Odometry"
    assert types["/scan"] == "sensor_msgs/msg/PointCloud2"
    assert types["/tf"] == "tf2_msgs/msg/TFMessage"
    assert types["/planner/path"] == "nav_msgs/msg/Path"
    assert types["/joy"] == "sensor_msgs/msg/Joy"

    # every command the base followed, in order, at its stack time
    safe = rec["safety/cmd_vel"]
    assert len(got["/cmd_vel"]) == len(safe) > 100
    for (t, tw), m in zip(got["/cmd_vel"], safe, strict=True):
        assert t == m.header.stamp_ns
        assert (tw.linear.x, tw.angular.z) == (m.v, m.omega)
        assert tw.linear.y == tw.linear.z == tw.angular.x == tw.angular.y == 0.0
    blended = rec["planner/cmd_vel"]
    assert [(tw.linear.x, tw.angular.z) for _, tw in got["/planner/cmd_vel"]] == [(m.v, m.omega) for m in blended]
    # odometry poses
    odo = rec["perception/odometry"]
    assert len(got["/odom"]) == len(odo) > 20
    for (t, o), m in zip(got["/odom"], odo, strict=True):
        assert o.header.stamp.sec * 10**9 + o.header.stamp.nanosec == t == m.header.stamp_ns
        p = o.pose.pose
        assert (p.position.x, p.position.y) == (m.x, m.y)
        assert abs(_yaw(p.orientation) - m.yaw) < 1e-9
        cov = np.asarray(o.pose.covariance).reshape(6, 6)
        assert np.allclose(cov[np.ix_((0, 1, 5), (0, 1, 5))], m.covariance)
        assert (o.header.frame_id, o.child_frame_id) == ("odom", "base")
    # scans: the point count and the points themselves
    scans = rec["go2/lidar"]
    assert len(got["/scan"]) == len(scans) > 20
    for (_, pc), m in zip(got["/scan"], scans, strict=True):
        assert pc.width * pc.height == len(m.points) > 100
        pts = np.frombuffer(bytes(pc.data), dtype="<f4").reshape(-1, pc.point_step // 4)[:, :3]
        assert np.array_equal(pts, m.points)
    # the operator
    tele = rec["teleop/command"]
    assert [(float(j.axes[0]), float(j.axes[1]), int(j.buttons[0])) for _, j in got["/joy"]] == [
        (float(np.float32(m.v)), float(np.float32(m.omega)), int(m.deadman)) for m in tele
    ]
    # the plans
    st = rec["planner/status"]
    assert len(got["/planner/path"]) == len(st)
    for (_, path), m in zip(got["/planner/path"], st, strict=True):
        xy = np.array([[ps.pose.position.x, ps.pose.position.y] for ps in path.poses])
        assert np.array_equal(xy, np.asarray(m.predicted_path)[:, :2])
    # the TF tree: odom -> base of every odometry, base -> lidar once
    odom_base = [tf for _, msg in got["/tf"] for tf in msg.transforms if tf.child_frame_id == "base"]
    assert len(odom_base) == len(odo)
    assert [tf.header.frame_id for _, msg in got["/tf_static"] for tf in msg.transforms] == ["base"]


def _mcap_messages(path: Path) -> dict[str, list[tuple[int, Any]]]:
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
    from mcap.reader import make_reader

    classes: dict[int, Any] = {}
    out: dict[str, list[tuple[int, Any]]] = {}
    with open(path, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages(log_time_order=True):
            if channel.message_encoding == "json":
                assert schema is not None and schema.encoding == "jsonschema"
                val: Any = json.loads(message.data)
            else:
                assert channel.message_encoding == "protobuf" and schema is not None and schema.encoding == "protobuf"
                if schema.id not in classes:
                    pool = descriptor_pool.DescriptorPool()
                    for fd in descriptor_pb2.FileDescriptorSet.FromString(schema.data).file:
                        pool.Add(fd)
                    classes[schema.id] = message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name))
                val = classes[schema.id].FromString(message.data)
            out.setdefault(channel.topic, []).append((message.log_time, val))
    return out


def test_foxglove_mcap_reads_back_with_the_mcap_reader(run: Path, tmp_path: Path) -> None:
    out = tmp_path / "fg.mcap"
    _export(run, "foxglove", out)
    got = _mcap_messages(out)
    rec = _recorded(run)
    sc = load_scenario(SCENARIO)
    # the same channels as the live view
    from services.viewer.core import CHANNELS

    assert set(got) == set(CHANNELS)
    # every scan, with its points
    scans = rec["go2/lidar"]
    assert len(got["/lidar"]) == len(scans)
    for (t, pc), m in zip(got["/lidar"], scans, strict=True):
        assert t == m.header.stamp_ns and pc.frame_id == "base"
        pts = np.frombuffer(pc.data, dtype="<f4").reshape(-1, pc.point_stride // 4)[:, :3]
        assert np.array_equal(pts, m.points)
        assert np.allclose([pc.pose.position.x, pc.pose.position.y, pc.pose.position.z], m.sensor_in_base[:3])
    # every obstacle list: the detected cylinders at the recorded centres and radii
    obs = rec["perception/obstacles"]
    assert len(got["/scene/obstacles"]) == len(obs)
    for (_, upd), m in zip(got["/scene/obstacles"], obs, strict=True):
        (ent,) = upd.entities
        c = np.array([[q.pose.position.x, q.pose.position.y, q.size.x / 2] for q in ent.cylinders]).reshape(-1, 3)
        assert np.allclose(c, np.column_stack([m.centres, m.radii]).reshape(-1, 3))
    # the room: the scenario's cylinders
    room = {e.id: e for e in got["/scene/room"][0][1].entities}
    assert np.allclose(
        sorted((q.pose.position.x, q.pose.position.y, q.size.x) for q in room["cylinders"].cylinders),
        sorted((o.x, o.y, 2 * o.r) for o in sc.world.obstacles),
    )
    # plans and the time series of the planner
    st = rec["planner/status"]
    assert len(got["/planner/path"]) == len(got["/plot/planner"]) == len(st)
    for (_, path), (_, plot), m in zip(got["/planner/path"], got["/plot/planner"], st, strict=True):
        assert np.array_equal([[p.position.x, p.position.y] for p in path.poses], np.asarray(m.predicted_path)[:, :2])
        assert plot["theta_hat"] == list(m.theta_hat) and plot["lambda"] == m.lam and plot["solve_ms"] == m.solve_ms
    # the TF tree: odom -> base at every odometry
    odo = rec["perception/odometry"]
    bases = [(t, tf) for t, m in got["/tf"] for tf in m.transforms if tf.child_frame_id == "base"]
    assert len(bases) == len(odo)
    for (t, tf), m in zip(bases, odo, strict=True):
        assert t == m.header.stamp_ns and (tf.translation.x, tf.translation.y) == (m.x, m.y)


def test_export_is_a_pure_function_of_the_recording(run: Path, tmp_path: Path) -> None:
    _export(run, "foxglove", tmp_path / "a.mcap")
    _export(run, "foxglove", tmp_path / "b.mcap")
    assert (tmp_path / "a.mcap").read_bytes() == (tmp_path / "b.mcap").read_bytes()
    # a rosbag2 is a new directory: an existing one is refused, and nothing in it is touched
    (tmp_path / "taken").mkdir()
    (tmp_path / "taken" / "keep").write_text("x")
    r = subprocess.run(
        [sys.executable, "-m", "deploy.cli", "export", str(run), "--to", "rosbag2", "--out", str(tmp_path / "taken")],
        cwd=REPO, env=env(), capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert r.returncode == 1 and "exists" in r.stderr and "Traceback" not in r.stderr
    assert (tmp_path / "taken" / "keep").read_text() == "x"


def test_a_recording_cut_by_a_kill_exports_as_far_as_it_goes(run: Path, tmp_path: Path) -> None:
    data = (run / "run.mcap").read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.6)])  # no footer, a chunk cut in the middle
    out = tmp_path / "cut_fg.mcap"
    r = subprocess.run(
        [sys.executable, "-m", "deploy.cli", "export", str(cut), "--to", "foxglove", "--out", str(out),
         "--scenario", SCENARIO, "--quiet"],
        cwd=REPO, env=env(), capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr[-2000:]
    assert "cut:" in r.stderr  # the read report says the file was cut
    n_cut = len(_mcap_messages(out)["/lidar"])
    n_all = len(_recorded(run)["go2/lidar"])
    assert 0 < n_cut < n_all
