"""Go2 messages -> Pinocchio state, foot positions by forward kinematics, hip offsets.

What the controllers (SRB NMPC, WBC) read off the robot: the floating-base state of a
``LowState`` + ``BaseState`` pair in Pinocchio's convention (see :mod:`.model`), the world
positions of the foot-sphere centres, and the hip positions in the base frame.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from services.common.geometry import quat_to_matrix
from shared_msgs.go2 import BaseState, LowState

from .params import Go2Params, load_params

__all__ = ["pin_state", "foot_positions", "hip_offsets"]

FloatArray = npt.NDArray[np.float64]


def pin_state(low: LowState, base: BaseState) -> tuple[FloatArray, FloatArray]:
    """(LowState, BaseState) -> Pinocchio q (19,) = (p [m], qx qy qz qw, joints [rad]),
    v (18,) = (v_base [m/s] in the base frame, omega_base [rad/s], dq [rad/s])."""
    quat = np.asarray(base.quat, dtype=float)
    q = np.concatenate([base.position, quat[1:4], quat[0:1], low.q])
    R = quat_to_matrix(quat)
    v = np.concatenate([R.T @ np.asarray(base.lin_vel, dtype=float), base.ang_vel, low.dq])
    return q, v


def foot_positions(model: Any, data: Any, q: FloatArray, foot_ids: Sequence[int]) -> FloatArray:
    """World positions (4, 3) [m] of the foot-sphere centres at q (Pinocchio forward kinematics).

    ``model``/``data``: a ``pinocchio.Model`` (from :func:`.model.load_pinocchio_model`) and its Data;
    ``foot_ids``: frame ids of the feet, FR FL RR RL.
    """
    import pinocchio as pin

    pin.framesForwardKinematics(model, data, q)
    return np.array([data.oMf[i].translation for i in foot_ids])


def hip_offsets(params: Go2Params | None = None) -> tuple[tuple[float, float], ...]:
    """Hip (x, y) [m] in the base frame including the thigh's lateral offset, FR FL RR RL."""
    p = params or load_params()
    return tuple((leg.hip.pos[0], leg.hip.pos[1] + leg.thigh.pos[1]) for leg in p.legs)
