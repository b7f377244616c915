"""Shared factories: synthetic labs and paths (services/perception/synthetic.py)."""

from __future__ import annotations

import numpy as np
import pytest

from services.perception.core import OdometryCfg, PerceptionConfig
from services.perception.synthetic import LabScene, unicycle_trajectory

CYLINDERS = np.array([[2.0, 1.3, 0.125], [3.0, 2.6, 0.125], [2.1, 3.9, 0.2], [4.3, 1.6, 0.1], [4.4, 3.5, 0.125]])


@pytest.fixture
def scene() -> LabScene:
    return LabScene(size=(8.1, 5.4), cylinders=CYLINDERS.copy())


@pytest.fixture
def straight():
    return unicycle_trajectory(lambda t, s: (0.35, 0.0), 6.5, start=(0.8, 2.0, 0.0))


@pytest.fixture
def turning():
    return unicycle_trajectory(lambda t, s: (0.3, 0.4), 6.5, start=(3.2, 1.2, 0.3))


def make_cfg(start) -> PerceptionConfig:
    return PerceptionConfig(odometry=OdometryCfg(start=tuple(float(v) for v in start)))
