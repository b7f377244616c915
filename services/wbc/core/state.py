"""Go2 messages <-> Pinocchio state and the WBC command (wire order = model order, see go2_model)."""

from __future__ import annotations

import numpy as np

from services.common.geometry import quat_to_matrix
from shared_msgs import Header, LowCmd

__all__ = ["pin_state", "to_low_cmd", "foot_positions"]


def pin_state(low, base) -> tuple[np.ndarray, np.ndarray]:
    """(LowState, BaseState) -> Pinocchio q (19,) = (p, qx qy qz qw, joints), v (18,) = (v_base, omega_base, dq)."""
    quat = np.asarray(base.quat, dtype=float)
    q = np.concatenate([base.position, quat[1:4], quat[0:1], low.q])
    R = quat_to_matrix(quat)
    v = np.concatenate([R.T @ np.asarray(base.lin_vel, dtype=float), base.ang_vel, low.dq])
    return q, v


def to_low_cmd(cmd) -> LowCmd:
    """JointCommand -> LowCmd (never NaN: the controller guarantees finite values; encode() re-checks)."""
    f = lambda a: np.ascontiguousarray(a, dtype="<f8")  # noqa: E731
    return LowCmd(header=Header(), q=f(cmd.q), dq=f(cmd.dq), kp=f(cmd.kp), kd=f(cmd.kd), tau=f(cmd.tau), damping=False)


def foot_positions(model, data, q: np.ndarray, foot_ids) -> np.ndarray:
    """World positions (4, 3) of the foot-sphere centres at q (Pinocchio forward kinematics)."""
    import pinocchio as pin

    pin.framesForwardKinematics(model, data, q)
    return np.array([data.oMf[i].translation for i in foot_ids])
