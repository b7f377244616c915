"""Odometry quality: registration correspondences and wall drift, and when a frame is degraded."""

from __future__ import annotations

import numpy as np
import pytest

from services.perception.core.config import ConfigError
from services.perception.core.quality import QualityCfg, Registration, judge, registration_quality, wall_drift

ROOM = np.array([[0, 0, 8, 0], [8, 0, 8, 5], [8, 5, 0, 5], [0, 5, 0, 0]], float)


def _room_cloud(rng, n=4000):
    """Points on the four walls of ROOM, 0-1.5 m high."""
    k = rng.integers(0, 4, n)
    t = rng.uniform(0, 1, n)
    a, b = ROOM[k, :2], ROOM[k, 2:]
    xy = a + t[:, None] * (b - a)
    return np.column_stack([xy, rng.uniform(0, 1.5, n)])


def test_a_good_registration_has_correspondences_a_bad_one_does_not():
    rng = np.random.default_rng(0)
    world = _room_cloud(rng)
    pose = np.eye(4)
    pose[:3, 3] = [3.0, 2.0, 0.3]
    src = world[:800] - pose[:3, 3] + rng.normal(0, 0.01, (800, 3))  # the same walls, seen from the pose
    good = registration_quality(world[800:], src, pose, 0.08)
    assert good.fitness > 0.9 and good.correspondences > 700
    off = pose.copy()
    off[:3, 3] += [0.6, 0.6, 0.0]  # registered 0.85 m off
    bad = registration_quality(world[800:], src, off, 0.08)
    assert bad.fitness < 0.3
    assert registration_quality(np.zeros((0, 3)), src, pose, 0.08).correspondences == 0


def test_wall_drift_measures_the_shift_of_the_seen_walls():
    cfg = QualityCfg()
    seen = ROOM[[0, 1]] + np.array([0.0, 0.2, 0.0, 0.2])  # two walls seen 0.2 m up
    seen[1] = [8.0, 1.0, 8.0, 4.0]  # the east wall seen in place
    d = wall_drift(seen, ROOM, cfg)
    assert d == pytest.approx(np.sqrt((2 * 0.2**2 + 2 * 0.0) / 4))
    interior = np.array([[3.0, 2.5, 5.0, 2.5]])  # a structure in the middle, seen with the east wall in place
    assert wall_drift(np.vstack([interior, [[8.0, 1.0, 8.0, 4.0]]]), ROOM, cfg) == pytest.approx(0.0)
    diagonal = np.array([[1.0, 1.0, 3.0, 3.0]])  # along no map wall
    assert wall_drift(diagonal, ROOM, cfg) == -1.0
    assert wall_drift(np.zeros((0, 4)), ROOM, cfg) == -1.0
    far = ROOM[[0, 1]] + np.array([[0.0, 1.5, 0.0, 1.5], [-2.0, 0.0, -2.0, 0.0]])  # walked 1.5-2 m off
    assert wall_drift(far, ROOM, cfg) == pytest.approx(1.5)
    assert judge(Registration(500, 0.95), wall_drift(far, ROOM, cfg), cfg) == "wall_drift"


def test_judge_names_the_reason():
    cfg = QualityCfg(min_fitness=0.5, min_correspondences=60, max_wall_drift=0.15)
    assert judge(Registration(500, 0.95), 0.03, cfg) == ""
    assert judge(Registration(500, 0.4), 0.03, cfg) == "low_fitness"
    assert judge(Registration(30, 0.9), 0.03, cfg) == "few_correspondences"
    assert judge(Registration(500, 0.95), 0.4, cfg) == "wall_drift"
    assert judge(Registration(), -1.0, cfg) == ""  # no ICP, no walls: nothing to judge


def test_bad_quality_config_is_named():
    with pytest.raises(ConfigError, match="min_fitness"):
        QualityCfg(min_fitness=1.5)
    with pytest.raises(ConfigError, match="max_wall_drift"):
        QualityCfg(max_wall_drift=0.0)
