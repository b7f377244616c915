"""The WBC's answer for one tick: the Go2 joint command, and its wire form ``LowCmd``."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from services.common.solution import Solution
from shared_msgs import Header, LowCmd

__all__ = ["JointCommand", "NO_PLAN", "BAD_STATE", "to_low_cmd"]

FloatArray = npt.NDArray[np.float64]

NO_PLAN = "no_plan"  # status of the fallback when no (fresh) plan is there; no QP was solved
BAD_STATE = "bad_state"  # status of the fallback for a non-finite state; no QP was solved


@dataclass(kw_only=True)
class JointCommand(Solution):
    """LowCmd content, wire order, (12,) each, and how the tick's whole-body QP ended.

    ``found``: the command is the QP's answer; otherwise it is the fallback (decayed torques,
    damped stand hold) and ``status`` says why (the QP's status, :data:`NO_PLAN` or
    :data:`BAD_STATE`). ``iterations`` and ``solve_ms`` are the QP's (0 when none was solved).
    """

    q: FloatArray  # position targets [rad]
    dq: FloatArray  # velocity targets [rad/s]
    kp: FloatArray  # [N*m/rad]
    kd: FloatArray  # [N*m*s/rad]
    tau: FloatArray  # feed-forward torques [N*m]
    contact: tuple[bool, ...] = (True, True, True, True)  # stance feet the QP assumed, FR FL RR RL
    forces: FloatArray | None = None  # (4, 3) QP contact forces [N], world


def to_low_cmd(cmd: JointCommand) -> LowCmd:
    """JointCommand -> LowCmd (never NaN: the controller guarantees finite values; encode() re-checks)."""

    def f(a: FloatArray) -> FloatArray:
        return np.ascontiguousarray(a, dtype="<f8")

    return LowCmd(header=Header(), q=f(cmd.q), dq=f(cmd.dq), kp=f(cmd.kp), kd=f(cmd.kd), tau=f(cmd.tau), damping=False)
