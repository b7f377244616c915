"""Single-rigid-body (SRB) dynamics of the Go2 torso under ground reaction forces (paper Sec. IV, ref. [14]).

State x (12): position p [m] (world), roll-pitch-yaw Theta [rad] (ZYX, world <- body),
linear velocity v [m/s] (world), angular velocity w [rad/s] (world).
Input u (12): GRFs f_i [N] (world) of the feet FR FL RR RL.
Parameter r (12): foot positions r_i [m] (world).

    p'     = v
    Theta' = E(Theta)^-1 w
    v'     = (1/m) sum_i f_i + g
    w'     = I_w^-1 ( sum_i (r_i - p) x f_i - w x I_w w ),   I_w = R I_b R^T

discretised with one explicit-midpoint (RK2) step of ``dt`` per knot (zero-order hold on f and r).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
import numpy.typing as npt

from .errors import SRBMPCError

__all__ = [
    "SRBParams",
    "srb_params_from_pinocchio",
    "srb_continuous",
    "srb_step_function",
    "NX",
    "NU",
]

NX = 12
NU = 12
FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class SRBParams:
    """Lumped body of the whole robot (defaults: Go2, total mass of the TOML, composite inertia at the stand)."""

    mass: float = 15.205  # [kg]
    inertia: tuple[float, ...] = (0.107, 0.0, 0.0, 0.0, 0.265, 0.0, 0.0, 0.0, 0.285)  # body frame, row-major [kg m^2]
    gravity: float = 9.81  # [m/s^2]

    def __post_init__(self) -> None:
        if self.mass <= 0.0:
            raise SRBMPCError(f"mass: {self.mass!r} kg must be > 0")
        i = np.asarray(self.inertia, dtype=float)
        if i.shape != (9,):
            raise SRBMPCError(f"inertia: needs 9 row-major values [kg m^2], got shape {i.shape}")
        if np.any(np.linalg.eigvalsh(0.5 * (i.reshape(3, 3) + i.reshape(3, 3).T)) <= 0.0):
            raise SRBMPCError(f"inertia: {tuple(self.inertia)} is not positive definite")

    @property
    def inertia_matrix(self) -> FloatArray:
        """(3, 3) body-frame inertia [kg m^2]."""
        return np.asarray(self.inertia, dtype=float).reshape(3, 3)


def _rot_ca(rpy: ca.SX) -> ca.SX:
    """ZYX rotation matrix (world <- body) of roll-pitch-yaw, symbolic."""
    r, p, y = rpy[0], rpy[1], rpy[2]
    cr, sr, cp, sp, cy, sy = ca.cos(r), ca.sin(r), ca.cos(p), ca.sin(p), ca.cos(y), ca.sin(y)
    return ca.vertcat(
        ca.horzcat(cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr),
        ca.horzcat(sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr),
        ca.horzcat(-sp, cp * sr, cp * cr),
    )


def srb_continuous(params: SRBParams) -> ca.Function:
    """CasADi function xdot = f(x, u, r) of the SRB equations in the module docstring."""
    x = ca.SX.sym("x", NX)
    u = ca.SX.sym("u", NU)
    r = ca.SX.sym("r", 12)
    p, rpy, v, w = x[0:3], x[3:6], x[6:9], x[9:12]
    R = _rot_ca(rpy)
    i_w = R @ ca.DM(params.inertia_matrix) @ R.T
    i_w_inv = R @ ca.DM(np.linalg.inv(params.inertia_matrix)) @ R.T
    _roll, pitch, yaw = rpy[0], rpy[1], rpy[2]
    cy, sy, cp, sp = ca.cos(yaw), ca.sin(yaw), ca.cos(pitch), ca.sin(pitch)
    a = (cy * w[0] + sy * w[1]) / cp
    rpy_dot = ca.vertcat(a, -sy * w[0] + cy * w[1], w[2] + sp * a)
    f_sum = ca.SX.zeros(3)
    tau = ca.SX.zeros(3)
    for i in range(4):
        fi = u[3 * i : 3 * i + 3]
        f_sum += fi
        tau += ca.cross(r[3 * i : 3 * i + 3] - p, fi)
    v_dot = f_sum / params.mass + ca.DM([0.0, 0.0, -params.gravity])
    w_dot = i_w_inv @ (tau - ca.cross(w, i_w @ w))
    return ca.Function("srb_f", [x, u, r], [ca.vertcat(v, rpy_dot, v_dot, w_dot)], ["x", "u", "r"], ["xdot"])


def srb_step_function(params: SRBParams, dt: float) -> ca.Function:
    """CasADi function x_next = F(x, u, r): one explicit-midpoint (RK2) step of dt [s] (zero-order hold on u, r).

    RK2 is exact for a free fall (constant acceleration) and cheap to differentiate.
    """
    if dt <= 0.0:
        raise SRBMPCError(f"dt: {dt!r} s must be > 0")
    f = srb_continuous(params)
    x = ca.SX.sym("x", NX)
    u = ca.SX.sym("u", NU)
    r = ca.SX.sym("r", 12)
    k1 = f(x, u, r)
    k2 = f(x + 0.5 * dt * k1, u, r)
    xn = x + dt * k2
    return ca.Function("srb_F", [x, u, r], [xn], ["x", "u", "r"], ["x_next"])


def srb_params_from_pinocchio(model: Any, q: FloatArray) -> tuple[SRBParams, FloatArray]:
    """Lumped SRB of a Pinocchio model at configuration q: (params, CoM offset in the base frame [m]).

    Mass = total mass; inertia = the composite (centroidal) inertia at q, rotated into the base frame.
    """
    import pinocchio as pin

    data = model.createData()
    pin.ccrba(model, data, q, np.zeros(model.nv))
    com = pin.centerOfMass(model, data, q)
    R = pin.Quaternion(np.asarray(q[3:7])).toRotationMatrix()
    Ig = np.asarray(data.Ig.inertia)
    inertia = R.T @ Ig @ R
    inertia = 0.5 * (inertia + inertia.T)
    c_b = R.T @ (com - np.asarray(q[0:3]))
    return SRBParams(mass=float(data.Ig.mass), inertia=tuple(inertia.reshape(-1))), c_b
