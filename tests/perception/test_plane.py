"""The floor plane: accurate on a noisy floor, and the same plane in every process (lockstep runs repeat)."""

from __future__ import annotations

import subprocess
import sys

import numpy as np

from services.perception.core.plane import fit_plane
from tests.conftest import REPO, env


def test_fit_plane_finds_a_tilted_noisy_floor():
    rng = np.random.default_rng(3)
    n_true = np.array([0.05, -0.03, 1.0])
    n_true /= np.linalg.norm(n_true)
    xy = rng.uniform(-4, 4, (3000, 2))
    z = -(n_true[0] * xy[:, 0] + n_true[1] * xy[:, 1] + 0.02) / n_true[2] + rng.normal(0, 0.005, 3000)
    floor = np.column_stack([xy, z])
    clutter = rng.uniform([-4, -4, 0.1], [4, 4, 0.25], (600, 3))
    fit = fit_plane(np.vstack([floor, clutter]), 0.03, 100, seed=0)
    assert fit is not None
    assert np.degrees(np.arccos(min(1.0, float(fit.normal @ n_true)))) < 0.2
    assert abs(fit.offset - 0.02 / n_true[2] * n_true[2]) < 0.005
    assert len(fit.inliers) >= 2900 and fit.normal[2] > 0
    again = fit_plane(np.vstack([floor, clutter]), 0.03, 100, seed=0)
    assert again is not None and again.normal.tobytes() == fit.normal.tobytes()


def test_fit_plane_without_a_plane():
    assert fit_plane(np.zeros((2, 3)), 0.03, 100, seed=0) is None
    assert fit_plane(np.zeros((50, 3)), 0.03, 100, seed=0) is None  # every triple degenerate


SCRIPT = r"""
import hashlib, sys
import numpy as np
from services.common.scenario import load_scenario
from services.perception.core.config import DetectionCfg
from services.perception.core.detection import band_points
from services.sim_bridge.core import SimCfg, SimCore
from services.sim_bridge.core.config import KinematicCfg
core = SimCore(load_scenario("lab_gA"), SimCfg(kinematic=KinematicCfg(enabled=True)))
h = hashlib.sha256()
for x, y, yaw in [(0.8, 1.2, 0.3), (2.0, 2.5, -0.4), (3.5, 1.8, 1.0), (5.0, 3.4, 2.2), (6.5, 2.0, -2.8)]:
    fr = core.lidar_frame_at(x, y, yaw)
    noisy = fr.points_world + np.random.default_rng(1).normal(0, 0.01, fr.points_world.shape)
    band, found = band_points(noisy, DetectionCfg())
    h.update(band.tobytes() + bytes([found]))
print(h.hexdigest())
"""


def test_the_floor_and_band_are_the_same_in_every_process():
    outs = set()
    for seed in range(4):
        e = env()
        e["PYTHONHASHSEED"] = str(seed)
        e["OMP_NUM_THREADS"] = str(1 + seed % 2)
        r = subprocess.run([sys.executable, "-c", SCRIPT], cwd=REPO, env=e, capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, r.stderr[-2000:]
        outs.add(r.stdout.strip().splitlines()[-1])
    assert len(outs) == 1, outs
