"""The footprint's signed clearances against a brute-force check and at 1 cm of overlap."""

import math

import numpy as np
import pytest

from services.go2_model.footprint import FOOTPRINT, Footprint


def _brute(fp, x, y, yaw, cx, cy, r, n=400):
    """Distance from a dense sampling of the footprint's area to the disc (positive part only)."""
    u, v = np.meshgrid(np.linspace(-fp.length / 2, fp.length / 2, n), np.linspace(-fp.width / 2, fp.width / 2, n))
    c, s = math.cos(yaw), math.sin(yaw)
    wx, wy = x + c * u - s * v, y + s * u + c * v
    return float(np.min(np.hypot(wx - cx, wy - cy))) - r


def test_clearance_matches_brute_force_outside():
    rng = np.random.default_rng(0)
    for _ in range(60):
        x, y, yaw = rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-math.pi, math.pi)
        cx, cy, r = rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(0.05, 0.3)
        d = FOOTPRINT.obstacle_clearances(x, y, yaw, [[cx, cy, r]])[0]
        b = _brute(FOOTPRINT, x, y, yaw, cx, cy, r)
        if b > 0.01:
            assert d == pytest.approx(b, abs=2e-3)
        else:
            assert d < 0.01


def test_one_centimetre_into_a_cylinder_is_a_contact():
    r = 0.125
    # ahead of the nose (x), beside the flank (y), at a corner (diagonal), for a turned robot too
    for yaw in (0.0, 0.7, -2.0):
        c, s = math.cos(yaw), math.sin(yaw)
        for lx, ly in ((0.35 + r - 0.01, 0.0), (0.0, 0.155 + r - 0.01)):
            cx, cy = 1.0 + c * lx - s * ly, 2.0 + s * lx + c * ly
            cl = FOOTPRINT.clearance(1.0, 2.0, yaw, [[5.0, 5.0, r], [cx, cy, r]], None)
            assert cl.obstacle == pytest.approx(-0.01, abs=1e-12) and cl.obstacle_contact and cl.nearest == 1
            cl = FOOTPRINT.clearance(
                1.0,
                2.0,
                yaw,
                [[cx + 0.02 * c, cy + 0.02 * s, r]] if ly == 0 else [[cx - 0.02 * s, cy + 0.02 * c, r]],
                None,
            )
            assert cl.obstacle == pytest.approx(0.01, abs=1e-12) and not cl.obstacle_contact
    # the centre distance at which the footprint touches depends on the side: 0.475 m ahead, 0.28 m beside
    assert FOOTPRINT.obstacle_clearances(0, 0, 0, [[0.475, 0, 0.125]])[0] == pytest.approx(0.0, abs=1e-12)
    assert FOOTPRINT.obstacle_clearances(0, 0, 0, [[0, 0.28, 0.125]])[0] == pytest.approx(0.0, abs=1e-12)


def test_inside_is_negative():
    d = FOOTPRINT.obstacle_clearances(0.0, 0.0, 0.3, [[0.05, 0.0, 0.1]])[0]
    assert d < -0.1


def test_one_centimetre_into_a_wall_is_a_contact():
    room = (8.0, 5.0)
    cl = FOOTPRINT.clearance(8.0 - 0.35 + 0.01, 2.5, 0.0, np.zeros((0, 3)), room)
    assert cl.wall == pytest.approx(-0.01, abs=1e-12) and cl.wall_contact and cl.obstacle == math.inf
    cl = FOOTPRINT.clearance(4.0, 0.155 - 0.01, 0.0, np.zeros((0, 3)), room)
    assert cl.wall == pytest.approx(-0.01, abs=1e-12)
    # turned 90 degrees the long side faces the bottom wall
    cl = FOOTPRINT.clearance(4.0, 0.34, math.pi / 2, np.zeros((0, 3)), room)
    assert cl.wall == pytest.approx(-0.01, abs=1e-12)
    # turned 45 degrees a corner leads: half the diagonal's projection
    h = (0.35 + 0.155) / math.sqrt(2)
    assert FOOTPRINT.wall_clearance(4.0, h + 0.02, math.pi / 4, room) == pytest.approx(0.02, abs=1e-12)


def test_other_sizes():
    fp = Footprint(length=1.0, width=0.5)
    assert fp.obstacle_clearances(0, 0, 0, [[1.0, 0, 0.0]])[0] == pytest.approx(0.5)


def test_scalar_and_vector_paths_agree():
    rng = np.random.default_rng(1)
    for _ in range(50):
        o = np.column_stack([rng.uniform(0, 8, 6), rng.uniform(0, 5, 6), rng.uniform(0.05, 0.3, 6)])
        x, y, yaw = rng.uniform(0, 8), rng.uniform(0, 5), rng.uniform(-4, 4)
        cl = FOOTPRINT.clearance(x, y, yaw, o, (8.0, 5.0))
        d = FOOTPRINT.obstacle_clearances(x, y, yaw, o)
        assert cl.obstacle == pytest.approx(d.min(), abs=1e-12) and cl.nearest == int(np.argmin(d))
        k = FOOTPRINT.corners(x, y, yaw)
        walls = np.min(np.minimum(np.minimum(k[:, 0], 8.0 - k[:, 0]), np.minimum(k[:, 1], 5.0 - k[:, 1])))
        assert cl.wall == pytest.approx(walls, abs=1e-12)
