"""The plan types: the SRB NMPC's solution and the plan the WBC follows (``LocoPlan`` content).

Light on purpose (numpy and the gait only): the WBC reads plans without loading CasADi.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from services.common.solution import Solution

from . import gait as G

__all__ = ["SRBSolution", "PlanData"]

FloatArray = npt.NDArray[np.float64]


@dataclass(kw_only=True)
class SRBSolution(Solution):
    """One NMPC solve: state trajectory x (N+1, 12) and forces u (N, 12) (see srb_model for the layout)."""

    x: FloatArray
    u: FloatArray  # [N], world, FR FL RR RL
    cost: float = float("nan")  # NLP objective of (x, u)


@dataclass
class PlanData:
    """Content of one LocoPlan (see shared_msgs.loco)."""

    t0: float  # stack time of knot 0 [s]
    dt: float  # knot spacing [s]
    base_pos: FloatArray  # (N+1, 3) base origin in world [m]
    base_rpy: FloatArray  # (N+1, 3) [rad]
    base_vel: FloatArray  # (N+1, 3) [m/s], world
    base_omega: FloatArray  # (N+1, 3) [rad/s], world
    grf: FloatArray  # (N, 12) [N], world
    contact: npt.NDArray[np.uint8]  # (N, 4), 1 = stance
    footholds: FloatArray  # (4, 3) next touchdowns in world [m]
    gait: G.GaitState
    gait_cfg: G.GaitConfig
    cmd_v: float  # velocity command tracked [m/s]
    cmd_omega: float  # [rad/s]
    height_ref: float  # base height reference [m]
    solution: SRBSolution
