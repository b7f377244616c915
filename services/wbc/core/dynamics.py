"""Full floating-base rigid-body terms of the Go2 (Pinocchio) needed by the whole-body QP.

Conventions (Pinocchio, see services/go2_model): q = (p, qx qy qz qw, joints), v = (v_base in
the base frame, omega in the base frame, dq); joints in wire order FR FL RR RL x (hip, thigh,
calf). Task Jacobians are LOCAL_WORLD_ALIGNED (world axes at the frame origin).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
import pinocchio as pin

__all__ = ["RobotTerms", "Go2Dynamics"]

FloatArray = npt.NDArray[np.float64]


@dataclass
class RobotTerms:
    """M qdd + h = S^T tau + J_c^T f at one (q, v)."""

    M: FloatArray  # (18, 18) joint-space inertia
    h: FloatArray  # (18,) Coriolis, centrifugal and gravity
    base_pos: FloatArray  # (3,) base origin in world [m]
    base_rot: FloatArray  # (3, 3) world <- base
    base_vel: FloatArray  # (6,) [v; omega] of the base, world axes
    J_base: FloatArray  # (6, 18)
    drift_base: FloatArray  # (6,) Jdot v (classical)
    foot_pos: FloatArray  # (4, 3) foot-sphere centres in world [m]
    foot_vel: FloatArray  # (4, 3)
    J_feet: FloatArray  # (12, 18) foot linear Jacobians, FR FL RR RL
    drift_feet: FloatArray  # (12,)


class Go2Dynamics:
    """Evaluates :class:`RobotTerms` with Pinocchio; one instance per controller (owns its Data)."""

    def __init__(self, model: Any, foot_frames: tuple[str, ...], base_frame: str = "base"):
        """``model``: a ``pinocchio.Model`` (untyped library); frames by name, feet FR FL RR RL."""
        self.model = model
        self.data = model.createData()
        self.foot_ids = [model.getFrameId(f) for f in foot_frames]
        self.base_id = model.getFrameId(base_frame)
        self._zero = np.zeros(model.nv)
        self.tau_limit = np.asarray(model.effortLimit[6:], dtype=float).copy()

    def terms(self, q: FloatArray, v: FloatArray) -> RobotTerms:
        m, d = self.model, self.data
        pin.computeAllTerms(m, d, q, v)
        pin.forwardKinematics(m, d, q, v, self._zero)
        pin.updateFramePlacements(m, d)
        lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        Jb = pin.getFrameJacobian(m, d, self.base_id, lwa)
        ab = pin.getFrameClassicalAcceleration(m, d, self.base_id, lwa)
        vb = pin.getFrameVelocity(m, d, self.base_id, lwa)
        Jf = np.empty((12, m.nv))
        df = np.empty(12)
        fp = np.empty((4, 3))
        fv = np.empty((4, 3))
        for i, fid in enumerate(self.foot_ids):
            Jf[3 * i : 3 * i + 3] = pin.getFrameJacobian(m, d, fid, lwa)[:3]
            df[3 * i : 3 * i + 3] = pin.getFrameClassicalAcceleration(m, d, fid, lwa).linear
            fp[i] = d.oMf[fid].translation
            fv[i] = pin.getFrameVelocity(m, d, fid, lwa).linear
        M = d.M.copy()  # computeAllTerms fills the whole (symmetric) matrix
        ob = d.oMf[self.base_id]
        return RobotTerms(
            M=M,
            h=d.nle.copy(),
            base_pos=ob.translation.copy(),
            base_rot=ob.rotation.copy(),
            base_vel=np.concatenate([vb.linear, vb.angular]),
            J_base=Jb.copy(),
            drift_base=np.concatenate([ab.linear, ab.angular]),
            foot_pos=fp,
            foot_vel=fv,
            J_feet=Jf,
            drift_feet=df,
        )
