import numpy as np
import pytest

from services.common.scenario import load_scenario
from services.planner.core.config import PlannerConfig


@pytest.fixture(scope="session")
def lab():
    return load_scenario("lab_gA")


@pytest.fixture
def rng():
    return np.random.default_rng(0)


@pytest.fixture
def theta():
    return np.array([4.0, 1.0, 0.5, 0.05])


@pytest.fixture(scope="session")
def paper_cfg():
    return PlannerConfig()


def _random_case(rng, lab):
    x = np.array([rng.uniform(0.5, 7.5), rng.uniform(0.5, 4.9), rng.uniform(-np.pi, np.pi)])
    u = np.array([rng.uniform(-0.4, 0.4), rng.uniform(-0.8, 0.8)])
    return x, u, np.array(lab.goal.pose), lab.obstacles_array()


@pytest.fixture
def random_case():
    """random_case(rng, lab) -> (x, u, goal, obstacles) inside the lab."""
    return _random_case
