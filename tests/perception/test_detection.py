"""Synthetic clouds of known cylinders and walls are recovered (within the range noise)."""

import numpy as np

from services.perception.core import DetectionCfg, MapCfg, ObstacleMap, detect_obstacles, fit_circle
from services.perception.synthetic import LabScene, simulate_frame, unicycle_trajectory


def test_circle_fit_recovers_a_known_arc():
    rng = np.random.default_rng(0)
    a = rng.uniform(-1.3, 1.3, 40)
    p = np.c_[2 + 0.125 * np.cos(a), 1 + 0.125 * np.sin(a)] + 0.003 * rng.standard_normal((40, 2))
    fit = fit_circle(p, np.array([5.0, 1.0]))
    assert fit.ok
    assert np.linalg.norm(fit.centre - [2, 1]) < 0.01
    assert abs(fit.radius - 0.125) < 0.01


def _static_cloud(scene, xy=(1.0, 2.7), frames=20, noise=0.01):
    """World-frame points of a standing robot, several frames (truth pose, no odometry)."""
    traj = unicycle_trajectory(lambda t, s: (0.0, 0.0), frames * 0.1 + 0.2, start=(*xy, 0.0))
    out = []
    for k in range(frames):
        f = simulate_frame(scene, traj, k, noise=noise)
        from services.common.geometry import pose_to_matrix

        T = f.truth @ pose_to_matrix(f.sensor_in_base)
        out.append(f.points.astype(float) @ T[:3, :3].T + T[:3, 3])
    return out, np.array([xy[0] + 0.28 * 1.0, xy[1]])


def test_single_frame_detects_near_cylinders(scene):
    frames, sensor = _static_cloud(scene, frames=1)
    det = detect_obstacles(frames[0], sensor, DetectionCfg())
    assert det.ground_found
    near = [c for c in scene.cylinders if np.hypot(c[0] - sensor[0], c[1] - sensor[1]) < 3.0]
    for cx, cy, _r in near:
        d = [np.hypot(ci.centre[0] - cx, ci.centre[1] - cy) for ci in det.circles]
        assert min(d) < 0.08, (cx, cy, d)  # one frame, a few points: detection, not accuracy
    for ci in det.circles:  # nothing that is not a cylinder
        assert np.min(np.hypot(scene.cylinders[:, 0] - ci.centre[0], scene.cylinders[:, 1] - ci.centre[1])) < 0.1


def test_map_recovers_centres_and_radii_within_noise(scene):
    frames, sensor = _static_cloud(scene, frames=25)
    m = ObstacleMap(MapCfg(), DetectionCfg())
    for pw in frames:
        det = detect_obstacles(pw, sensor, DetectionCfg(), m.walls.segments())
        m.update(det.circles, det.walls, sensor, det.band_points)
    pub = m.published()
    for cx, cy, r in scene.cylinders:
        if np.hypot(cx - sensor[0], cy - sensor[1]) > 4.0:
            continue
        t = min(pub, key=lambda t: np.hypot(t.centre[0] - cx, t.centre[1] - cy))
        assert np.hypot(t.centre[0] - cx, t.centre[1] - cy) < 0.02
        assert abs(t.radius - r) < 0.015
    assert len(pub) == len(scene.cylinders)


def test_walls_are_segments_not_cylinders():
    empty = LabScene(size=(6.0, 4.0))
    frames, sensor = _static_cloud(empty, xy=(2.5, 2.0), frames=10)
    m = ObstacleMap(MapCfg(), DetectionCfg())
    for pw in frames:
        det = detect_obstacles(pw, sensor, DetectionCfg(), m.walls.segments())
        assert det.circles == []
        m.update(det.circles, det.walls, sensor, det.band_points)
    assert m.published() == []
    segs = m.walls.segments()
    assert 3 <= len(segs) <= 6
    # every segment lies on one of the four walls
    for x0, y0, x1, y1 in segs:
        on = [max(abs(x0), abs(x1)) < 0.05, min(x0, x1) > 5.95, max(abs(y0), abs(y1)) < 0.05, min(y0, y1) > 3.95]
        assert any(on), (x0, y0, x1, y1)


def test_removed_obstacle_is_forgotten(scene):
    frames, sensor = _static_cloud(scene, frames=5)
    m = ObstacleMap(MapCfg(), DetectionCfg())
    for pw in frames:
        det = detect_obstacles(pw, sensor, DetectionCfg(), m.walls.segments())
        m.update(det.circles, det.walls, sensor, det.band_points)
    n0 = len(m.published())
    gone = LabScene(size=scene.size, cylinders=scene.cylinders[1:])  # (2.0, 1.3) removed
    frames, _ = _static_cloud(gone, frames=10)
    for pw in frames:
        det = detect_obstacles(pw, sensor, DetectionCfg(), m.walls.segments())
        m.update(det.circles, det.walls, sensor, det.band_points)
    pub = m.published()
    assert len(pub) == n0 - 1
    assert min(np.hypot(t.centre[0] - 2.0, t.centre[1] - 1.3) for t in pub) > 0.5
