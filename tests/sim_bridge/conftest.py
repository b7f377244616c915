from __future__ import annotations

import numpy as np
import pytest

import services.go2_model as g
from services.common.scenario import parse_scenario
from shared_msgs.codec import Header
from shared_msgs.go2 import LowCmd


def pd_cmd(k: int, kp: float = 60.0, kd: float = 5.0, **over) -> LowCmd:
    """A plain joint PD to the home pose, as written in the tests (not the WBC)."""
    c = LowCmd(
        header=Header(stamp_ns=k * 2_000_000, seq=k, source="test"),
        q=g.HOME_JOINT_ANGLES.copy(),
        dq=np.zeros(12),
        kp=np.full(12, kp),
        kd=np.full(12, kd),
        tau=np.zeros(12),
    )
    for name, v in over.items():
        setattr(c, name, v)
    return c


@pytest.fixture
def one_cylinder():
    """A 4 x 3 m room, one cylinder 1.2 m ahead of the robot."""
    return parse_scenario(
        {
            "name": "one-cylinder",
            "world": {"size": [4.0, 3.0], "walls": True, "obstacles": [[2.2, 1.5, 0.2]]},
            "robot": {"start": [1.0, 1.5, 0.0]},
            "goal": {"pose": [3.5, 1.5, 0.0]},
        }
    )
