"""Simulated operators: the paper's noisily rational Boltzmann human and scripted drivers.

Every driver is ``act(x, goal, obstacles) -> Command`` with x = (p_x, p_y, alpha) the robot
pose the operator sees, goal g = (x, y, yaw) and obstacles an (n, 3) array of (x, y, r);
the operator knows both, as the paper assumes (Sec. II-A). Commands lie in the planner's
box (|v| <= v_max, |omega| <= omega_max).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike

from services.common.geometry import wrap_angle

from .command import Command
from .errors import TeleopError

__all__ = [
    "Command",
    "Driver",
    "BoltzmannDriver",
    "StraightDriver",
    "CarLikeDriver",
    "AdversarialDriver",
    "make_driver",
    "OPERATORS",
]

OPERATORS = ("boltzmann", "human", "straight", "car_like", "adversarial", "none")


class Driver(Protocol):
    """A simulated operator: the command for pose x (p_x [m], p_y [m], alpha [rad]), goal and obstacles."""

    def act(self, x: Sequence[float], goal: Sequence[float], obstacles: ArrayLike) -> Command: ...


def _clip(v: float, lim: float) -> float:
    return max(-lim, min(lim, v))


def _goal_bearing(x: Sequence[float], goal: Sequence[float]) -> tuple[float, float]:
    """(distance to the goal [m], bearing of the goal relative to the heading [rad])."""
    dx, dy = goal[0] - x[0], goal[1] - x[1]
    return math.hypot(dx, dy), wrap_angle(math.atan2(dy, dx) - x[2])


@dataclass
class BoltzmannDriver:
    """u^H ~ P(u^H | x, theta) of eq. (4), by the planner's exact sampler (BoltzmannOperator)."""

    theta: tuple[float, float, float, float] = (4.0, 1.0, 0.5, 0.05)
    beta: float = 100.0
    seed: int = 0
    v_max: float = 0.4
    omega_max: float = 0.8
    goal_tolerance: float = 0.25  # [m] the operator lets go inside it

    def __post_init__(self) -> None:
        from services.planner.core.models import BoltzmannOperator

        t1_xy, t1_yaw, t2, t3 = self.theta
        self._op = BoltzmannOperator(
            theta=(t1_xy, t1_yaw, t2, t3), beta=self.beta, seed=self.seed, v_max=self.v_max, omega_max=self.omega_max
        )

    def act(self, x: Sequence[float], goal: Sequence[float], obstacles: ArrayLike) -> Command:
        if math.hypot(goal[0] - x[0], goal[1] - x[1]) < self.goal_tolerance:
            return Command(0.0, 0.0, False)
        v, w = self._op.act(np.asarray(x, float), np.asarray(goal, float), np.asarray(obstacles, float).reshape(-1, 3))
        return Command(float(v), float(w), True)


@dataclass
class StraightDriver:
    """Heads for the goal on a straight line, ignoring obstacles (the naive operator)."""

    v_max: float = 0.4
    omega_max: float = 0.8
    k_heading: float = 1.5  # yaw-rate gain [1/s]
    goal_tolerance: float = 0.25

    def act(self, x: Sequence[float], goal: Sequence[float], obstacles: ArrayLike) -> Command:
        dist, err = _goal_bearing(x, goal)
        if dist < self.goal_tolerance:
            return Command(0.0, 0.0, False)
        v = self.v_max * max(0.0, math.cos(err)) * min(1.0, dist / 0.5)
        return Command(v, _clip(self.k_heading * err, self.omega_max), True)


@dataclass
class CarLikeDriver:
    """The novice of Sec. V-C who drives like a car: never turns in place.

    Yaw rate is allowed only while moving, |omega| <= v / r_min (minimum turning radius),
    and forward speed never drops below v_min while steering.
    """

    v_max: float = 0.4
    omega_max: float = 0.8
    v_min: float = 0.15  # [m/s]
    r_min: float = 0.5  # [m] minimum turning radius
    k_heading: float = 1.5
    goal_tolerance: float = 0.25

    def act(self, x: Sequence[float], goal: Sequence[float], obstacles: ArrayLike) -> Command:
        dist, err = _goal_bearing(x, goal)
        if dist < self.goal_tolerance:
            return Command(0.0, 0.0, False)
        v = max(self.v_min, self.v_max * (0.5 + 0.5 * math.cos(err)) * min(1.0, dist / 0.5))
        w = _clip(self.k_heading * err, min(self.omega_max, v / self.r_min))
        return Command(v, w, True)


@dataclass
class AdversarialDriver:
    """Steers at the nearest obstacle ahead at full speed (tests the safety layers)."""

    v_max: float = 0.4
    omega_max: float = 0.8
    k_heading: float = 2.0

    def act(self, x: Sequence[float], goal: Sequence[float], obstacles: ArrayLike) -> Command:
        obs = np.asarray(obstacles, float).reshape(-1, 3)
        if obs.shape[0] == 0:
            return Command(self.v_max, 0.0, True)
        d = np.hypot(obs[:, 0] - x[0], obs[:, 1] - x[1])
        bearing = np.arctan2(obs[:, 1] - x[1], obs[:, 0] - x[0]) - x[2]
        ahead = np.cos(bearing) > 0.0
        i = int(np.argmin(np.where(ahead, d, d + 100.0)))
        err = wrap_angle(float(bearing[i]))
        return Command(self.v_max, _clip(self.k_heading * err, self.omega_max), True)


class _Idle:
    def act(self, x: Sequence[float], goal: Sequence[float], obstacles: ArrayLike) -> Command:
        return Command(0.0, 0.0, False)


def make_driver(
    model: str,
    theta: Sequence[float] = (4.0, 1.0, 0.5, 0.05),
    beta: float = 100.0,
    seed: int = 0,
    v_max: float = 0.4,
    omega_max: float = 0.8,
    human: object | None = None,
    dt: float = 0.1,
    room: tuple[float, float] | None = None,
    goal_tolerance: float = 0.25,
) -> Driver:
    """A driver by name: boltzmann | human | straight | car_like | adversarial | none.

    ``human``: the human-like operator's parameters (a HumanParams, or an object with its
    fields such as the scenario's OperatorCfg); ``dt`` the decision period [s], ``room`` the
    lab's floor (walls) for its route.
    """
    if model == "human":
        from dataclasses import fields

        from .human import HumanLikeDriver, HumanParams

        if human is None or isinstance(human, HumanParams):
            hp = human or HumanParams()
        else:
            hp = HumanParams(**{f.name: getattr(human, f.name) for f in fields(HumanParams)})
        return HumanLikeDriver(hp, seed, dt, v_max, omega_max, room, goal_tolerance)
    if model == "boltzmann":
        t1_xy, t1_yaw, t2, t3 = theta
        return BoltzmannDriver((t1_xy, t1_yaw, t2, t3), beta, seed, v_max, omega_max)
    if model == "straight":
        return StraightDriver(v_max, omega_max)
    if model == "car_like":
        return CarLikeDriver(v_max, omega_max)
    if model == "adversarial":
        return AdversarialDriver(v_max, omega_max)
    if model == "none":
        return _Idle()
    raise TeleopError.choice("operator model", model, OPERATORS)
