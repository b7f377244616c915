"""The viewer of a lockstep ``tandem up --foxglove`` run (real router, real processes), read by a
Foxglove WebSocket client that knows only the protocol and the schemas the server advertises."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

from services.common.scenario import load_scenario
from tests.conftest import REPO, env, free_port

from .foxglove_client import Received, collect, decode

pytest.importorskip("websockets")
pytest.importorskip("google.protobuf")

SCENARIO = "short_corridor"


def _latest(rec: Received, topic: str) -> list[object]:
    ch = rec.channels.get(topic)
    return [decode(ch, p) for _, p in rec.messages.get(topic, [])] if ch else []


def _detected(rec: Received) -> list[tuple[float, float, float]]:
    """(x, y, diameter) of the cylinders in the newest detected-obstacles scene update."""
    for upd in reversed(_latest(rec, "/scene/obstacles")):
        for e in upd.entities:
            if e.id == "detected" and len(e.cylinders):
                return [(c.pose.position.x, c.pose.position.y, c.size.x) for c in e.cylinders]
    return []


def _cloud(rec: Received) -> np.ndarray | None:
    for pc in reversed(_latest(rec, "/lidar")):
        names = [f.name for f in pc.fields]
        if names[:3] == ["x", "y", "z"] and len(pc.data) >= 100 * pc.point_stride:
            raw = np.frombuffer(pc.data, dtype="<f4").reshape(-1, pc.point_stride // 4)
            return raw[:, :3]
    return None


def _done(rec: Received) -> bool:
    return len(_detected(rec)) >= 3 and _cloud(rec) is not None and bool(_latest(rec, "/scene/room"))


def test_foxglove_client_sees_the_obstacles_and_the_scan(tmp_path):
    sc = load_scenario(SCENARIO)
    ws_port = free_port()
    up = subprocess.Popen(
        [sys.executable, "-m", "deploy.cli", "up", "--scenario", SCENARIO, "--kinematic", "--duration", "10",
         "--port", str(free_port()), "--run-dir", str(tmp_path / "run"), "--quiet",
         "--foxglove", f"ws://127.0.0.1:{ws_port}"],
        cwd=REPO, env=env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        rec = collect(f"ws://127.0.0.1:{ws_port}", _done, timeout_s=90.0)
    finally:
        out, err = up.communicate(timeout=120)
    viewer_log = (tmp_path / "run" / "logs" / "viewer.log").read_text()
    assert up.returncode == 0, err[-3000:] + viewer_log[-2000:]

    # every channel of the live view is advertised with Foxglove's schema
    ch = rec.channels
    assert ch["/scene/obstacles"]["schemaName"] == "foxglove.SceneUpdate"
    assert ch["/lidar"]["schemaName"] == "foxglove.PointCloud"
    assert ch["/tf"]["schemaName"] == "foxglove.FrameTransforms"
    assert ch["/planner/path"]["schemaName"] == "foxglove.PosesInFrame"
    assert ch["/plot/planner"]["encoding"] == "json"

    # the room: the scenario's cylinders, each with its d_th circle
    room = _latest(rec, "/scene/room")[-1]
    ents = {e.id: e for e in room.entities}
    cyl = sorted((c.pose.position.x, c.pose.position.y, c.size.x) for c in ents["cylinders"].cylinders)
    want = sorted((o.x, o.y, 2 * o.r) for o in sc.world.obstacles)
    assert np.allclose(cyl, want)
    circles = [ln for ln in ents["cylinders"].lines if len(ln.points) == 48]
    for ln, o in zip(circles, sc.world.obstacles, strict=True):
        r = [math.hypot(p.x - o.x, p.y - o.y) for p in ln.points]
        assert np.allclose(r, sc.planner.d_th)

    # the detected obstacles: each within 0.15 m of a scenario cylinder, all three found
    det = _detected(rec)
    assert len(det) >= 3, det
    for x, y, d in det:
        near = min(math.hypot(x - o.x, y - o.y) for o in sc.world.obstacles)
        assert near < 0.15, (x, y, d)
    found = {min(range(3), key=lambda i: math.hypot(x - sc.world.obstacles[i].x, y - sc.world.obstacles[i].y))
             for x, y, _ in det}  # fmt: skip
    assert found == {0, 1, 2}

    # the scan: points in the sensor frame, within the room's reach (a 5 x 3 m room)
    pts = _cloud(rec)
    assert pts is not None and len(pts) >= 100
    rng = np.linalg.norm(pts[:, :2], axis=1)
    assert np.all(np.isfinite(pts)) and rng.max() < math.hypot(*sc.world.size) + 0.5
    # the log time of every message is the stack time of its source (lockstep: at most the run's 10 s)
    assert max(t for _, t_p in rec.messages.items() for t, _ in t_p) <= 10.5e9
