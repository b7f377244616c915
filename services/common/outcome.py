"""A run's outcome from the simulation's ground truth, tick by tick.

The sim bridge feeds it every tick it publishes and writes it into the run directory (every
second and at its stop), so ``tandem up`` has the outcome even when the router or the
recorder is gone: whether and when the goal was reached, contact episodes and ticks with
obstacles and walls, falls, the closest approach to an obstacle. It counts as the recorder's
summary does from the recorded ``sim/truth`` (an episode is a run of ticks with a contact),
and ``tandem up`` reports where the two disagree.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

__all__ = ["RunOutcome", "OUTCOME_KEYS"]

# the keys of :meth:`RunOutcome.as_dict` (what a run summary takes from the truth)
OUTCOME_KEYS = (
    "reached",
    "contacts",
    "min_clearance_m",
    "min_wall_clearance_m",
    "time_to_goal_s",
    "final_goal_distance_m",
    "min_obstacle_distance_m",
    "collisions",
    "contact_ticks",
    "wall_collisions",
    "wall_contact_ticks",
    "fell",
    "stack_time_s",
    "truth_samples",
)


@dataclass
class RunOutcome:
    """Accumulates the truth of one run; :meth:`as_dict` gives the outcome so far."""

    goal: tuple[float, float] | tuple[float, float, float]  # (x, y[, yaw]) [m, m, rad]
    tolerance: float = 0.25  # reached within this distance of the goal [m]
    samples: int = 0
    t_last: float = -math.inf  # stack time of the last sample [s]
    time_to_goal: float | None = None  # [s]
    final_distance: float | None = None  # [m]
    min_obstacle_distance: float = math.inf  # [m]
    collisions: int = 0  # obstacle contact episodes (runs of ticks with a contact)
    contact_ticks: int = 0
    wall_collisions: int = 0
    wall_contact_ticks: int = 0
    fell: bool = False
    contacts: int = 0  # ticks with the Go2's footprint overlapping a cylinder or a wall
    min_clearance: float = math.inf  # smallest signed footprint-to-cylinder distance [m]
    min_wall_clearance: float = math.inf  # smallest signed footprint-to-wall distance [m]
    _in_contact: bool = field(default=False, repr=False)
    _in_wall: bool = field(default=False, repr=False)

    def add(
        self,
        t_s: float,
        x: float,
        y: float,
        min_obstacle_distance: float,
        obstacle_contacts: int,
        wall_contacts: int,
        fell: bool,
        footprint_clearance: float = math.inf,
        footprint_wall_clearance: float = math.inf,
    ) -> bool:
        """One tick's truth at stack time ``t_s`` [s]; False (ignored) unless it is later than the last."""
        if not t_s > self.t_last:
            return False
        self.samples += 1
        self.t_last = t_s
        d = math.hypot(x - self.goal[0], y - self.goal[1])
        self.final_distance = d
        if self.time_to_goal is None and d <= self.tolerance:
            self.time_to_goal = t_s
        self.min_obstacle_distance = min(self.min_obstacle_distance, min_obstacle_distance)
        c = obstacle_contacts > 0
        self.contact_ticks += int(c)
        self.collisions += int(c and not self._in_contact)
        self._in_contact = c
        w = wall_contacts > 0
        self.wall_contact_ticks += int(w)
        self.wall_collisions += int(w and not self._in_wall)
        self._in_wall = w
        self.fell = self.fell or bool(fell)
        self.contacts += int(footprint_clearance < 0.0 or footprint_wall_clearance < 0.0)
        self.min_clearance = min(self.min_clearance, footprint_clearance)
        self.min_wall_clearance = min(self.min_wall_clearance, footprint_wall_clearance)
        return True

    def as_dict(self) -> dict[str, Any]:
        """The outcome (``OUTCOME_KEYS``); without a sample every figure but the count is None."""
        if not self.samples:
            return {k: None for k in OUTCOME_KEYS} | {"reached": False, "truth_samples": 0, "stack_time_s": 0.0}
        return {
            "reached": self.time_to_goal is not None,
            "contacts": self.contacts,
            # 1e6 in sim/truth: nothing to be near (no obstacles, no walls)
            "min_clearance_m": self.min_clearance if self.min_clearance < 1e6 else None,
            "min_wall_clearance_m": self.min_wall_clearance if self.min_wall_clearance < 1e6 else None,
            "time_to_goal_s": self.time_to_goal,
            "final_goal_distance_m": self.final_distance,
            "min_obstacle_distance_m": self.min_obstacle_distance,
            "collisions": self.collisions,
            "contact_ticks": self.contact_ticks,
            "wall_collisions": self.wall_collisions,
            "wall_contact_ticks": self.wall_contact_ticks,
            "fell": self.fell,
            "stack_time_s": self.t_last,
            "truth_samples": self.samples,
        }
