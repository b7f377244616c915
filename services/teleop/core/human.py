"""A human-like simulated operator: the way a person steers a robot to a goal with a stick.

Model (every part seeded, no clocks: the driver counts its own decisions of ``dt`` seconds):

* **Route through a chosen gap.** At the start (and again when the robot ends up more than
  ``replan_distance`` off its route, e.g. pushed aside by the autonomy) the operator picks a
  route on the floor with a grid planner (services/common/gridpath.py) keeping
  ``route_clearance`` [m] from every cylinder's surface and wall, with a mild preference for
  wide gaps; the gap it drives through is the one this route passes.
* **Pursuit with corner cutting.** It steers at the point ``lookahead`` [m] ahead on the
  route (pure pursuit): near an obstacle where the route bends, the chord to that point cuts
  the corner, the longer the lookahead the more. Speed: ``preferred_speed`` on a straight,
  slower in turns (cos of the heading error), turning on the spot beyond 70 deg, slower near
  the goal; yaw rate ``turn_gain`` x heading error. It lets go of the stick at the goal.
  It ignores the goal's yaw (the study's success is the position).
* **Reaction delay.** It acts on the pose it saw ``reaction_delay`` [s] ago (rounded to whole
  decisions of ``dt``).
* **Stick noise and quantisation.** Gaussian jitter of std ``stick_noise`` x full stick on
  both axes, then rounded to ``stick_steps`` positions per half stick.
* **Inattention.** Lapses start at ``inattention_rate`` per second (Poisson) and last
  ``inattention_s``: the stick stays where it was.
* **Deadman releases.** At ``deadman_rate`` per second for ``deadman_s``: deadman off,
  stick at rest.

Parameters are the scenario's ``[operator]`` keys of the same names; their ranges are
``services.common.scenario.RANGES["operator.<key>"]`` and a value outside is rejected with the
range in the message. Calibration: docs/study.md.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, fields

import numpy as np
from numpy.typing import ArrayLike, NDArray

from services.common.geometry import wrap_angle
from services.common.gridpath import grid_path
from services.common.scenario import RANGES

from .command import Command
from .errors import TeleopError

__all__ = ["HumanParams", "HumanLikeDriver"]


@dataclass(frozen=True)
class HumanParams:
    """The human-like operator's parameters (defaults: a typical person); see the module docstring."""

    reaction_delay: float = 0.3  # [s]
    preferred_speed: float = 0.3  # [m/s]
    stick_noise: float = 0.05  # fraction of full stick (std)
    stick_steps: int = 32  # positions per half stick
    inattention_rate: float = 0.05  # [1/s]
    inattention_s: float = 0.8  # [s]
    deadman_rate: float = 0.02  # [1/s]
    deadman_s: float = 1.0  # [s]
    route_clearance: float = 0.25  # [m]
    lookahead: float = 0.8  # [m]
    turn_gain: float = 1.5  # [1/s]

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            key = f"operator.{f.name}"
            if f.name == "stick_steps":
                if isinstance(v, bool) or not isinstance(v, int):
                    raise TeleopError(f"{key}: expected an integer, got {v!r}")
            elif isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise TeleopError(f"{key}: expected a finite number, got {v!r}")
            if v not in RANGES[key]:
                raise TeleopError(f"{key}: {v!r} is out of range {RANGES[key]}")


class HumanLikeDriver:
    """``act(x, goal, obstacles) -> Command`` once every ``dt`` seconds, like every simulated driver."""

    replan_distance = 0.8  # [m] off the route: pick a new one
    proximity_weight = 0.002  # the route's preference for wide gaps (services/common/gridpath.py)
    turn_in_place = math.radians(70.0)  # heading error beyond which it turns on the spot

    def __init__(
        self,
        params: HumanParams | None = None,
        seed: int = 0,
        dt: float = 0.1,
        v_max: float = 0.4,
        omega_max: float = 0.8,
        room: tuple[float, float] | None = None,
        goal_tolerance: float = 0.25,
    ) -> None:
        if not dt > 0:
            raise TeleopError(f"dt: must be positive, got {dt!r}")
        self.p = params or HumanParams()
        self.dt, self.v_max, self.omega_max = dt, v_max, omega_max
        self.room = room
        self.goal_tolerance = goal_tolerance
        self.rng = np.random.default_rng(seed)
        self.delay_steps = int(round(self.p.reaction_delay / dt))
        self._seen: deque[tuple[float, float, float]] = deque(maxlen=self.delay_steps + 1)
        self._k = 0
        self._lapse_until = -1
        self._release_until = -1
        self._last = Command(0.0, 0.0, True)
        self.route: NDArray[np.float64] | None = None
        self._route_goal: tuple[float, float] | None = None
        self._idx = 0
        self.replans = 0

    # --- the pieces, each testable -----------------------------------------------------
    def quantise(self, v: float, lim: float) -> float:
        """The stick's position: clipped to the box, rounded to ``stick_steps`` per half stick."""
        q = lim / self.p.stick_steps
        return float(max(-lim, min(lim, round(v / q) * q)))

    def _event(self, rate: float, length_s: float) -> int:
        """-1, or the decision index until which an event that starts now lasts."""
        if rate > 0 and length_s > 0 and self.rng.random() < rate * self.dt:
            return self._k + max(1, int(round(length_s / self.dt)))
        return -1

    def _plan(self, x: Sequence[float], goal: Sequence[float], obstacles: NDArray[np.float64]) -> None:
        self.replans += 1
        self._route_goal, self._idx = (float(goal[0]), float(goal[1])), 0
        off = np.zeros(2)
        room, walls = self.room, True
        if room is None:  # no walls: a floor around start, goal and obstacles with 2 m to spare
            pts = np.vstack([obstacles[:, :2], [x[:2]], [goal[:2]]])
            off = pts.min(axis=0) - 2.0
            hi = pts.max(axis=0) - off + 2.0
            room, walls = (float(hi[0]), float(hi[1])), False
        obs = obstacles.copy()
        obs[:, :2] -= off
        s, g = np.asarray(x[:2], float) - off, np.asarray(goal[:2], float) - off
        c = self.p.route_clearance
        for clearance in (c, c / 2, 0.0):  # a tighter route if none keeps the preferred clearance
            r = grid_path(s, g, obs, room, clearance, walls=walls, proximity_weight=self.proximity_weight)
            if r is not None:
                self.route = r + off
                return
        self.route = np.array([x[:2], goal[:2]], float)

    def _target(self, x: Sequence[float]) -> tuple[float, float]:
        """The pursuit point ``lookahead`` ahead of the route point nearest x (progress never goes back)."""
        r = self.route
        assert r is not None
        window = r[self._idx : self._idx + 60]
        i = self._idx + int(np.argmin(np.hypot(window[:, 0] - x[0], window[:, 1] - x[1])))
        self._idx = i
        left = self.p.lookahead
        j = i
        while j + 1 < len(r):
            seg = float(math.hypot(*(r[j + 1] - r[j])))
            if seg >= left:
                a = left / seg if seg > 0 else 0.0
                p = r[j] + a * (r[j + 1] - r[j])
                return float(p[0]), float(p[1])
            left -= seg
            j += 1
        return float(r[-1][0]), float(r[-1][1])

    def off_route(self, x: Sequence[float]) -> float:
        """Distance of x from the route [m] (inf: no route)."""
        if self.route is None:
            return math.inf
        return float(np.min(np.hypot(self.route[:, 0] - x[0], self.route[:, 1] - x[1])))

    # --- the driver ------------------------------------------------------------------------
    def act(self, x: Sequence[float], goal: Sequence[float], obstacles: ArrayLike) -> Command:
        self._k += 1
        self._seen.append((float(x[0]), float(x[1]), float(x[2])))
        seen = self._seen[0]  # what it saw reaction_delay ago (the oldest kept)
        if self._k < self._release_until:
            return Command(0.0, 0.0, False)
        if (until := self._event(self.p.deadman_rate, self.p.deadman_s)) >= 0:
            self._release_until = until
            return Command(0.0, 0.0, False)
        if self._k < self._lapse_until:
            return self._last
        if (until := self._event(self.p.inattention_rate, self.p.inattention_s)) >= 0:
            self._lapse_until = until
            return self._last
        dist = math.hypot(goal[0] - seen[0], goal[1] - seen[1])
        if dist < 0.6 * self.goal_tolerance:  # there: let go
            self._last = Command(0.0, 0.0, False)
            return self._last
        obs = np.asarray(obstacles, float).reshape(-1, 3)
        if (
            self.route is None
            or self._route_goal != (float(goal[0]), float(goal[1]))
            or self.off_route(seen) > self.replan_distance
        ):
            self._plan(seen, goal, obs)
        tx, ty = self._target(seen)
        err = wrap_angle(math.atan2(ty - seen[1], tx - seen[0]) - seen[2])
        v = self.p.preferred_speed * max(0.0, math.cos(err)) * min(1.0, dist / 0.6)
        if abs(err) > self.turn_in_place:
            v = 0.0
        w = self.p.turn_gain * err
        v += float(self.rng.normal(0.0, self.p.stick_noise * self.v_max))
        w += float(self.rng.normal(0.0, self.p.stick_noise * self.omega_max))
        self._last = Command(self.quantise(v, self.v_max), self.quantise(w, self.omega_max), True)
        return self._last
