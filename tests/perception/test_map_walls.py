"""Known walls (the scenario's room given to perception) and the frame-motion deskew.

With the room's walls known, points on or beyond them are wall, a compact cluster off them
is an obstacle (no line-vs-circle test, no minimum span), and a track on or behind one is
dropped; ``use_map_walls = False`` (or no walls given) is the map-free detection.
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from services.common.geometry import pose_to_matrix
from services.perception.core import BasePrior, DetectionCfg, MapCfg, ObstacleMap, OdometryCfg, PerceptionCore
from services.perception.core.config import ConfigError, PerceptionConfig
from services.perception.core.detection import CircleDetection, detect_in_band, detect_obstacles
from services.perception.core.odometry import LidarOdometry
from services.perception.core.walls import beyond_walls, room_walls
from services.perception.synthetic import LabScene, simulate_frame, unicycle_trajectory
from tests.conftest import REPO, env

ROOM = room_walls((8.1, 5.4))
SENSOR = np.array([1.0, 2.0])


def _two_columns(seed: int, centre=(3.5, 2.0), r=0.125) -> np.ndarray:
    """Two azimuths' returns on a cylinder (4 heights each, 1 cm range noise): the L1's typical
    far glimpse, which a line explains about as well as a circle."""
    rng = np.random.default_rng(seed)
    a = np.pi + np.repeat([-0.4, 0.4], 4)
    xy = np.asarray(centre) + r * np.c_[np.cos(a), np.sin(a)]
    u = (xy - SENSOR) / np.linalg.norm(xy - SENSOR, axis=1)[:, None]
    xy = xy + u * rng.normal(0, 0.01, 8)[:, None]
    return np.c_[xy, np.tile([0.2, 0.4, 0.6, 0.8], 2)]


@pytest.mark.parametrize("seed", range(4))
def test_a_far_glimpse_of_a_cylinder_is_an_obstacle_with_known_walls(seed):
    pts = _two_columns(seed)
    cur = np.ones(len(pts), dtype=bool)
    free = detect_in_band(pts, cur, SENSOR, DetectionCfg())
    assert free.circles == [] and free.rejected == {"flat": 1}  # map-free: taken for a wall piece
    known = detect_in_band(pts, cur, SENSOR, DetectionCfg(), map_walls=ROOM)
    assert len(known.circles) == 1
    assert np.linalg.norm(known.circles[0].centre - [3.5, 2.0]) < 0.05
    off = detect_in_band(pts, cur, SENSOR, DetectionCfg(use_map_walls=False), map_walls=ROOM)
    assert off.circles == [] and off.rejected == {"flat": 1}  # the switch gives the map-free result


def test_a_compact_column_off_the_walls_is_an_obstacle_of_the_prior_radius():
    # one azimuth, five heights: too narrow to fit a circle
    near = np.array([3.375, 2.0])
    pts = np.c_[np.repeat(near[None], 5, axis=0) + [[0.002 * k, 0.0] for k in range(5)], np.linspace(0.1, 0.9, 5)]
    cur = np.ones(5, dtype=bool)
    free = detect_in_band(pts, cur, SENSOR, DetectionCfg())
    assert free.circles == [] and free.rejected == {"small": 1}
    cfg = DetectionCfg()
    known = detect_in_band(pts, cur, SENSOR, cfg, map_walls=ROOM)
    assert len(known.circles) == 1
    c = known.circles[0]
    assert c.radius == cfg.radius_prior
    # behind its nearest point along the line of sight
    assert np.allclose(c.centre, [near[0] + cfg.radius_prior, 2.0], atol=1e-9)


def test_points_on_or_beyond_a_known_wall_are_never_an_obstacle():
    rng = np.random.default_rng(1)
    # a blob hugging the wall x = 0 (within the clearance) and one beyond it (a LiDAR ghost)
    on = np.c_[rng.uniform(0.0, 0.08, 12), rng.uniform(2.9, 3.1, 12), rng.uniform(0.1, 1.0, 12)]
    beyond = np.c_[rng.uniform(-0.4, -0.2, 12), rng.uniform(1.0, 1.2, 12), rng.uniform(0.1, 1.0, 12)]
    pts = np.vstack([on, beyond])
    det = detect_in_band(pts, np.ones(len(pts), dtype=bool), SENSOR, DetectionCfg(), map_walls=ROOM)
    assert det.circles == []
    assert beyond_walls(beyond[:, :2], ROOM, SENSOR).all()
    assert not beyond_walls(on[:, :2], ROOM, SENSOR).any()


def test_a_track_behind_a_known_wall_is_dropped():
    d = CircleDetection(np.array([-0.14, 3.0]), 0.15, 0.0, np.array([[0.0, 3.0], [0.0, 3.05]]))
    for walls, expected in ((None, 1), (ROOM, 0)):
        m = ObstacleMap(MapCfg(), DetectionCfg(), walls)
        m.update([d], np.zeros((0, 4)), SENSOR, np.zeros((0, 2)))
        assert len(m.published()) == expected


def test_known_walls_need_no_confirmation_of_a_narrow_first_detection():
    d = CircleDetection(np.array([3.5, 2.0]), 0.15, 0.0, np.array([[3.375, 2.0], [3.38, 2.01]]), span=0.02)
    for walls, expected in ((None, 0), (ROOM, 1)):
        m = ObstacleMap(MapCfg(), DetectionCfg(), walls)
        m.update([d], np.zeros((0, 4)), SENSOR, np.zeros((0, 2)))
        assert len(m.published()) == expected


def test_an_empty_room_gives_no_obstacle_with_known_walls():
    """Frames from a robot standing near each wall and corner of an empty room: nothing."""
    empty = LabScene(size=(8.1, 5.4))
    for xy, yaw in (((0.6, 2.7), 0.0), ((0.6, 0.6), 0.8), ((7.5, 4.8), -2.4), ((4.0, 0.6), 1.57)):
        traj = unicycle_trajectory(lambda t, s: (0.0, 0.0), 1.2, start=(*xy, yaw))
        m = ObstacleMap(MapCfg(), DetectionCfg(), ROOM)
        for k in range(10):
            f = simulate_frame(empty, traj, k, noise=0.01)
            T = f.truth @ pose_to_matrix(f.sensor_in_base)
            pw = f.points.astype(float) @ T[:3, :3].T + T[:3, 3]
            sensor = T[:2, 3]
            det = detect_obstacles(pw, sensor, DetectionCfg(), m.walls.segments(), map_walls=ROOM)
            assert det.circles == [], (xy, k, [c.centre for c in det.circles])
            m.update(det.circles, det.walls, sensor, det.band_points)
        assert m.published() == []


def test_map_walls_are_validated():
    with pytest.raises(ConfigError, match="map_walls"):
        PerceptionCore(PerceptionConfig(), np.array([[0.0, 0.0, np.nan, 0.0]]))
    with pytest.raises(ConfigError, match="map_walls"):
        PerceptionCore(PerceptionConfig(), np.zeros((3, 3)))
    assert PerceptionCore(PerceptionConfig(), ROOM).map_walls is not None
    off = PerceptionConfig()
    off.detection.use_map_walls = False
    assert PerceptionCore(off, ROOM).map_walls is None
    with pytest.raises(ConfigError, match="map_dbscan_min_points"):
        DetectionCfg(map_dbscan_min_points=0)
    with pytest.raises(ConfigError, match="deskew_twist"):
        OdometryCfg(deskew_twist="end")


def _prior(yaw: float, omega: float) -> BasePrior:
    q = np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])
    return BasePrior(np.array([1.0, 2.0, 0.3]), q, np.zeros(3), np.array([0.0, 0.0, omega]))


def test_deskew_uses_the_motion_over_the_frame_not_the_end_velocity():
    # the turn rate stepped from 0.1 to 0.8 rad/s just before the frame end: over the frame
    # the base turned 0.01 rad, so the frame's mean rate is 0.1 rad/s
    for mode, expected in (("frame_motion", 0.1), ("velocity", 0.8)):
        odo = LidarOdometry(OdometryCfg(deskew_twist=mode))
        odo.skip(_prior(0.0, 0.1), "test")  # the previous frame's base_state
        tw = odo.deskew_twist(_prior(0.01, 0.8), 0.1)
        assert tw is not None
        assert tw[5] == pytest.approx(expected, abs=1e-6)
        assert np.allclose(tw[:5], 0.0, atol=1e-9)


DETERMINISM = r"""
import hashlib
import numpy as np
from bench._perception_sim import plan_loop, sim_source
from services.common.scenario import random_lab
from services.perception.core import OdometryCfg, PerceptionConfig, PerceptionCore
from services.perception.core.walls import room_walls
sc = random_lab(300)
core = PerceptionCore(PerceptionConfig(odometry=OdometryCfg(start=sc.robot.start)), room_walls(sc.world.size))
ref, frames, _ = sim_source(sc, 1.5, 0.35, seed=0, waypoints=plan_loop(sc))
core.set_reference(ref)
h = hashlib.sha256()
for pts, toff, sib, period, prior, _truth in frames:
    res = core.process(pts, toff, sib, period, prior)
    h.update(res.odometry.pose.tobytes())
    for t in res.obstacles:
        h.update(t.centre.tobytes() + np.float64(t.radius).tobytes() + bytes([t.id]))
print(h.hexdigest())
"""


def test_detection_with_known_walls_is_the_same_in_every_process():
    outs = set()
    for seed in range(2):
        e = env()
        e["PYTHONHASHSEED"] = str(seed)
        e["OMP_NUM_THREADS"] = str(1 + seed % 2)
        r = subprocess.run(
            [sys.executable, "-c", DETERMINISM], cwd=REPO, env=e, capture_output=True, text=True, timeout=300
        )
        assert r.returncode == 0, r.stderr[-2000:]
        outs.add(r.stdout.strip())
    assert len(outs) == 1, outs


def _foot_glimpse(heights: list[float], centre=(3.5, 2.0), r=0.125) -> np.ndarray:
    """Returns on a cylinder's near side at the given heights, about 5 cm apart across it."""
    a = np.pi + np.linspace(-0.4, 0.4, len(heights))
    xy = np.asarray(centre) + r * np.c_[np.cos(a), np.sin(a)]
    return np.c_[xy, heights]


def test_a_return_just_above_the_floor_only_counts_toward_a_cluster_beside_band_returns():
    cfg = DetectionCfg()  # with known walls: 3 points make a cluster, at most 1 of them a support return
    cur = np.ones(3, dtype=bool)
    two_and_foot = _foot_glimpse([0.3, 0.044, 0.5])
    det = detect_in_band(two_and_foot, cur, SENSOR, cfg, map_walls=ROOM)
    assert len(det.circles) == 1 and np.linalg.norm(det.circles[0].centre - [3.5, 2.0]) < 0.1
    assert len(det.circles[0].points) == 2  # the shape comes from the band returns alone
    off = DetectionCfg(support_max_points=0)  # the switch: the band alone, as before
    assert detect_in_band(two_and_foot, cur, SENSOR, off, map_walls=ROOM).circles == []
    one_and_two_feet = _foot_glimpse([0.04, 0.3, 0.045])
    det = detect_in_band(one_and_two_feet, cur, SENSOR, cfg, map_walls=ROOM)
    assert det.circles == [] and det.rejected == {"support": 1}
    floor_noise = _foot_glimpse([0.04, 0.05, 0.045])  # the floor's own noise reaches this high
    det = detect_in_band(floor_noise, cur, SENSOR, cfg, map_walls=ROOM)
    assert det.circles == [] and det.rejected == {"support": 1}
    with pytest.raises(ConfigError, match="support_min"):
        DetectionCfg(support_min=0.08)
