"""The Go2's footprint on the ground: one model for every contact and clearance figure.

An oriented rectangle of 0.70 m x 0.31 m (Unitree's published standing size of the Go2,
length x width, legs and head included) centred on the base frame's origin and turned by
its yaw. Clearances are signed planar distances [m], negative inside:

* to a cylinder (x, y, r): the distance from the rectangle to the cylinder's disc;
* to the room's walls (the rectangle [0, sx] x [0, sy]): the smallest distance from a corner
  of the footprint to a wall (for a convex polygon the nearest point to a line is a vertex).

A tick is a contact when a clearance is below zero; the kinematic base, which may pass
through obstacles, is counted the same way.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["FOOTPRINT", "Footprint", "FootprintClearance"]


@dataclass(frozen=True)
class FootprintClearance:
    """Signed clearances of one pose [m] (negative: overlap)."""

    obstacle: float  # to the nearest cylinder surface (inf: no obstacles)
    wall: float  # to the nearest wall (inf: no walls)
    nearest: int  # index of the nearest cylinder (-1: none)

    @property
    def obstacle_contact(self) -> bool:
        return self.obstacle < 0.0

    @property
    def wall_contact(self) -> bool:
        return self.wall < 0.0


@dataclass(frozen=True)
class Footprint:
    length: float = 0.70  # [m] along the base x axis (Unitree: Go2 standing 0.70 x 0.31 x 0.40 m)
    width: float = 0.31  # [m] along the base y axis

    def corners(self, x: float, y: float, yaw: float) -> NDArray[np.float64]:
        """(4, 2) world corners of the footprint at pose (x, y, yaw)."""
        c, s = math.cos(yaw), math.sin(yaw)
        hl, hw = self.length / 2, self.width / 2
        local = np.array([[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw]])
        return np.column_stack([x + c * local[:, 0] - s * local[:, 1], y + s * local[:, 0] + c * local[:, 1]])

    def obstacle_clearances(self, x: float, y: float, yaw: float, obstacles: ArrayLike) -> NDArray[np.float64]:
        """Signed distance [m] from the footprint to each cylinder (n, 3) = (x, y, r)."""
        o = np.asarray(obstacles, float).reshape(-1, 3)
        c, s = math.cos(yaw), math.sin(yaw)
        dx, dy = o[:, 0] - x, o[:, 1] - y
        # cylinder centres in the base frame, folded into the first quadrant
        px = np.abs(c * dx + s * dy) - self.length / 2
        py = np.abs(-s * dx + c * dy) - self.width / 2
        outside = np.hypot(np.maximum(px, 0.0), np.maximum(py, 0.0))
        inside = np.minimum(np.maximum(px, py), 0.0)
        out: NDArray[np.float64] = outside + inside - o[:, 2]
        return out

    def wall_clearance(self, x: float, y: float, yaw: float, room: tuple[float, float]) -> float:
        """Signed distance [m] from the footprint to the nearest wall of the room [0, sx] x [0, sy]."""
        # the extreme corner along each axis lies half the footprint's projected extent from the centre
        c, s = abs(math.cos(yaw)), abs(math.sin(yaw))
        ex = c * self.length / 2 + s * self.width / 2
        ey = s * self.length / 2 + c * self.width / 2
        sx, sy = room
        return min(x - ex, sx - x - ex, y - ey, sy - y - ey)

    def clearance(
        self, x: float, y: float, yaw: float, obstacles: ArrayLike, room: tuple[float, float] | None
    ) -> FootprintClearance:
        """Both clearances of pose (x, y, yaw); ``room`` None: no walls (scalar code: the sim calls it at 500 Hz)."""
        c, s = math.cos(yaw), math.sin(yaw)
        hl, hw = self.length / 2, self.width / 2
        best, nearest = math.inf, -1
        # a list of (x, y, r) is used as it is (the sim converts its cylinders once, at start-up)
        rows = obstacles if isinstance(obstacles, list) else np.asarray(obstacles, float).reshape(-1, 3).tolist()
        for i, (ox, oy, r) in enumerate(rows):
            dx, dy = ox - x, oy - y
            px = abs(c * dx + s * dy) - hl
            py = abs(-s * dx + c * dy) - hw
            d = math.hypot(max(px, 0.0), max(py, 0.0)) + min(max(px, py), 0.0) - r
            if d < best:
                best, nearest = d, i
        return FootprintClearance(
            obstacle=best,
            wall=self.wall_clearance(x, y, yaw, room) if room is not None else math.inf,
            nearest=nearest,
        )


FOOTPRINT = Footprint()
