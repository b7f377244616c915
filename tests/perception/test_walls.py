"""Wall runs are continuous surfaces: a wall spot and a cylinder in front of it are not a wall."""

from __future__ import annotations

import numpy as np
import pytest

from services.perception.core import DetectionCfg, MapCfg, ObstacleMap
from services.perception.core.config import ConfigError
from services.perception.core.detection import CircleDetection, detect_in_band
from services.perception.core.walls import extract_wall_runs, run_coverage


def _runs(p2: np.ndarray, cfg: DetectionCfg) -> np.ndarray:
    segs, _ = extract_wall_runs(
        p2,
        cfg.wall_inlier_distance,
        cfg.wall_min_inliers,
        cfg.wall_min_length,
        cfg.wall_max_gap,
        cfg.wall_max_lines,
        cfg.wall_iterations,
        np.random.default_rng(0),
        cfg.wall_min_coverage,
        max_gap_fraction=cfg.wall_max_gap_fraction,
    )
    return segs


def _wall_spot_and_cylinder(seed: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """A wall seen through a narrow gap (one spot, all its heights projected onto it) and a
    cylinder (r 0.125) 0.56 m in front of it, seen from the side: together 0.7 m of "line"."""
    rng = np.random.default_rng(seed)
    spot = np.c_[1.45 + 0.04 * rng.uniform(-1, 1, 20), 0.01 * rng.standard_normal(20)]
    a = np.radians(np.linspace(110, 250, 12))
    arc = np.c_[1.55 + 0.125 * np.cos(a), 0.56 + 0.125 * np.sin(a)]
    return spot, arc


def test_run_coverage():
    assert run_coverage(np.array([]), 0.1) == 0.0
    assert run_coverage(np.array([0.0, 0.05]), 0.1) == 1.0  # shorter than a bin
    assert run_coverage(np.linspace(0.0, 1.0, 50), 0.1) == 1.0
    assert run_coverage(np.array([0.0, 0.01, 0.02, 0.95, 1.0]), 0.1) == pytest.approx(0.2)


def test_a_wall_spot_and_a_cylinder_in_front_are_not_a_wall():
    spot, arc = _wall_spot_and_cylinder()
    p2 = np.vstack([spot, arc])
    assert len(_runs(p2, DetectionCfg())) == 0
    # the tests off: the old behaviour (a "wall" from the spot through the cylinder's side)
    off = _runs(p2, DetectionCfg(wall_min_coverage=0.0, wall_max_gap_fraction=1.0))
    assert len(off) == 1 and abs(off[0, 3] - off[0, 1]) > 0.6


def test_stacked_heights_alone_do_not_make_a_wall():
    """One spot with many points and a few scattered along a line: coverage, not count."""
    rng = np.random.default_rng(2)
    spot = np.c_[0.01 * rng.standard_normal(30), 0.01 * rng.standard_normal(30)]
    sparse = np.c_[np.zeros(3), [0.3, 0.55, 0.8]]
    p2 = np.vstack([spot, sparse])
    assert len(_runs(p2, DetectionCfg(wall_max_gap_fraction=1.0))) == 0
    assert len(_runs(p2, DetectionCfg(wall_min_coverage=0.0, wall_max_gap_fraction=1.0))) == 1


@pytest.mark.parametrize("n", [30, 60, 200])
def test_a_real_wall_is_still_found(n):
    """Sparse or dense, a straight wall 2 m long with a 0.3 m shadow in it stays one wall run."""
    rng = np.random.default_rng(n)
    t = rng.uniform(0.0, 2.0, n)
    t = t[(t < 0.8) | (t > 1.1)]  # the shadow of a cylinder in front
    p2 = np.c_[t, 3.0 + 0.01 * rng.standard_normal(len(t))]
    segs = _runs(p2, DetectionCfg())
    assert len(segs) >= 1
    length = np.hypot(segs[:, 2] - segs[:, 0], segs[:, 3] - segs[:, 1]).sum()
    assert length > 1.6
    assert np.all(np.abs(segs[:, [1, 3]] - 3.0) < 0.03)


def test_the_cylinder_in_front_of_a_wall_spot_stays_in_the_map():
    """Through the detection and the map: the cylinder is detected and not dropped as lying on a wall."""
    spot, arc = _wall_spot_and_cylinder()
    rng = np.random.default_rng(5)
    arc = arc + 0.003 * rng.standard_normal(arc.shape)
    pts = np.vstack([np.c_[spot, rng.uniform(0.1, 1.5, len(spot))], np.c_[arc, rng.uniform(0.1, 0.9, len(arc))]])
    sensor = np.array([0.3, 0.56])
    cfg = DetectionCfg()
    m = ObstacleMap(MapCfg(), cfg)
    for _ in range(3):
        det = detect_in_band(pts, np.ones(len(pts), dtype=bool), sensor, cfg, m.walls.segments())
        assert len(det.walls) == 0
        m.update(det.circles, det.walls, sensor, det.band_points)
    pub = m.published()
    assert min(np.hypot(*(t.centre - [1.55, 0.56])) for t in pub) < 0.03
    # and with the tests off the wall run is found and the map drops the cylinder
    old = DetectionCfg(wall_min_coverage=0.0, wall_max_gap_fraction=1.0)
    m_old = ObstacleMap(MapCfg(), old)
    det = detect_in_band(pts, np.ones(len(pts), dtype=bool), sensor, old, None)
    assert len(det.walls) == 1
    m_old.update([CircleDetection(np.array([1.55, 0.56]), 0.125, 0.0, arc)], det.walls, sensor, det.band_points)
    assert m_old.published() == []


@pytest.mark.parametrize("field,value", [("wall_min_coverage", 1.5), ("wall_max_gap_fraction", 0.0)])
def test_config_rejects_out_of_range(field, value):
    with pytest.raises(ConfigError, match=field):
        DetectionCfg(**{field: value})


def test_a_narrow_first_detection_waits_for_a_second():
    """Too narrow for the line-vs-circle test (a wall piece or a cylinder's edge): published
    once a second frame detects it; a wide one at once; ``confirm_min_span = 0``: at once."""
    arc = np.c_[np.cos(np.linspace(-0.3, 0.3, 5)), np.sin(np.linspace(-0.3, 0.3, 5))] * 0.125 + [2.0, 1.0]
    narrow = CircleDetection(np.array([2.0, 1.0]), 0.125, 0.005, arc, span=0.05)
    wide = CircleDetection(np.array([3.0, 2.0]), 0.125, 0.005, arc + [1.0, 1.0], span=0.15)
    sensor = np.array([0.5, 1.0])
    m = ObstacleMap(MapCfg(), DetectionCfg())
    m.update([narrow, wide], np.zeros((0, 4)), sensor, np.zeros((0, 2)))
    assert [tuple(t.centre) for t in m.published()] == [(3.0, 2.0)]
    m.update([narrow], np.zeros((0, 4)), sensor, np.zeros((0, 2)))
    assert len(m.published()) == 2
    old = ObstacleMap(MapCfg(confirm_min_span=0.0), DetectionCfg())
    old.update([narrow, wide], np.zeros((0, 4)), sensor, np.zeros((0, 2)))
    assert len(old.published()) == 2
