"""Outer loop: the PGD adaptive law (14)-(19) for theta-hat."""

from __future__ import annotations

from dataclasses import dataclass
from typing import cast

import numpy as np
from numpy.typing import ArrayLike

from .models import FloatArray, Vector, human_residual_jacobians

__all__ = ["AdaptationStep", "pgd_cost", "pgd_gradient", "pgd_update", "project_theta", "is_commanding"]


@dataclass(frozen=True)
class AdaptationStep:
    theta: FloatArray  # theta-hat(t+1)
    gradient: FloatArray  # dJ/dtheta-hat (18)
    cost: float  # J (14) at theta-hat(t)
    du_dtheta: FloatArray  # (2, 4) du^H_{t|t}/dtheta-hat from (17)


def pgd_cost(u_pred: ArrayLike, u_meas: ArrayLike, gain: ArrayLike) -> float:
    """J(theta-hat) = 1/2 (u^H_{t|t} - u^H(t))^T Gamma (u^H_{t|t} - u^H(t)), eq. (14)."""
    e = np.asarray(u_pred, float) - np.asarray(u_meas, float)
    return 0.5 * float(e @ (np.asarray(gain, float) * e))


def pgd_gradient(
    x: Vector,
    u_pred: Vector,
    u_meas: ArrayLike,
    theta: Vector,
    goal: Vector,
    obstacles: ArrayLike,
    ts: float,
    gain: ArrayLike,
) -> tuple[FloatArray, FloatArray]:
    """dJ/dtheta-hat of (18) and du^H/dtheta-hat of (17) at (x(t), u^H_{t|t}, theta-hat).

    (17): dphi/du du/dtheta + dphi/dtheta = 0 => du/dtheta = -(dphi/du)^-1 dphi/dtheta.
    """
    j_u, j_th = human_residual_jacobians(x, u_pred, theta, goal, obstacles, ts)
    du_dth = cast(FloatArray, -np.linalg.solve(j_u, j_th))
    e = np.asarray(u_pred, float) - np.asarray(u_meas, float)
    grad: FloatArray = (np.asarray(gain, float) * e) @ du_dth
    return grad, du_dth


def project_theta(eta: ArrayLike, theta_min: ArrayLike, theta_max: ArrayLike) -> FloatArray:
    """Pi_Theta of (19) for the box Theta = [theta_min, theta_max] (Euclidean projection = clip)."""
    out: FloatArray = np.clip(np.asarray(eta, float), theta_min, theta_max)
    return out


def pgd_update(
    x: Vector,
    u_pred: Vector,
    u_meas: ArrayLike,
    theta: Vector,
    goal: Vector,
    obstacles: ArrayLike,
    ts: float,
    gain: ArrayLike,
    mu: float,
    theta_min: ArrayLike,
    theta_max: ArrayLike,
) -> AdaptationStep:
    """eta(t+1) = theta-hat - mu dJ/dtheta-hat; theta-hat(t+1) = Pi_Theta(eta), eq. (19)."""
    grad, du = pgd_gradient(x, u_pred, u_meas, theta, goal, obstacles, ts, gain)
    eta = np.asarray(theta, float) - mu * grad
    return AdaptationStep(project_theta(eta, theta_min, theta_max), grad, pgd_cost(u_pred, u_meas, gain), du)


def is_commanding(u_meas: Vector, deadman: bool, threshold: float) -> bool:
    """The operator really commands: deadman held and |v| + |omega| above ``threshold``."""
    return bool(deadman) and float(abs(u_meas[0]) + abs(u_meas[1])) > threshold
