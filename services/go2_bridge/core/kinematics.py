"""Leg kinematics for the estimator, from the project's Go2 model (services.go2_model).

For a joint vector q and rates dq (stack/wire order) it returns, per foot (FR FL RR RL),
in the **base frame** with the base held fixed:

* ``p_foot``: foot sphere centre [m]
* ``v_foot``: linear velocity of the centre due to the joints [m/s]
* ``w_foot``: angular velocity of the calf due to the joints [rad/s]

so the estimator can take the material point of the sphere that touches the ground
(centre - r * down) and its velocity (``v_foot + w_foot x offset``) instead of the centre,
which moves while a stance foot rolls.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = ["LegKinematics", "FootKinematics"]


class FootKinematics(NamedTuple):
    p_foot: np.ndarray  # (4, 3)
    v_foot: np.ndarray  # (4, 3)
    w_foot: np.ndarray  # (4, 3)


class LegKinematics:
    """Pinocchio forward kinematics of the four feet relative to the base."""

    def __init__(self) -> None:
        import pinocchio as pin

        from services.go2_model import WIRE_TO_MODEL, load_params, load_pinocchio_model

        self._pin = pin
        self.model, feet = load_pinocchio_model()
        self.data = self.model.createData()
        self.frame_ids = [self.model.getFrameId(f) for f in feet]
        self.foot_radius = float(load_params().foot_radius)  # [m]
        self._w2m = np.asarray(WIRE_TO_MODEL)
        self._q = pin.neutral(self.model)
        self._v = np.zeros(self.model.nv)

    def __call__(self, q: np.ndarray, dq: np.ndarray) -> FootKinematics:
        pin = self._pin
        self._q[7:] = np.asarray(q)[self._w2m]
        self._v[6:] = np.asarray(dq)[self._w2m]
        pin.forwardKinematics(self.model, self.data, self._q, self._v)
        p = np.empty((4, 3))
        v = np.empty((4, 3))
        w = np.empty((4, 3))
        for i, fid in enumerate(self.frame_ids):
            pin.updateFramePlacement(self.model, self.data, fid)
            p[i] = self.data.oMf[fid].translation
            nu = pin.getFrameVelocity(self.model, self.data, fid, pin.LOCAL_WORLD_ALIGNED)
            v[i] = nu.linear
            w[i] = nu.angular
        return FootKinematics(p, v, w)
