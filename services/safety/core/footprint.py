"""The robot's footprint: a rectangle in the base frame, from the project's Go2 model.

The rectangle is the planar bounding box of every collision geom of ``services/go2_model``'s
MuJoCo model in the standing (home) pose: x in [-0.355, 0.258] m (rear knees to the head
box), |y| <= 0.164 m (the feet). The model's head box stops at 0.258 m while the real head
and the L1 under the chin reach further (the LiDAR mount alone sits at x = 0.289 m), so the
box is extended at the front to Unitree's published length (0.70 m standing) and widened,
if needed, to Unitree's width (0.31 m; the model's feet already give 0.328 m). Result:
x in [-0.355, 0.345] m, |y| <= 0.164 m.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from .errors import SafetyConfigError

__all__ = ["Footprint", "go2_footprint", "model_box"]


@dataclass(frozen=True)
class Footprint:
    """Axis-aligned rectangle in the base frame: x in [rear, front], |y| <= half_width [m]."""

    rear: float  # x of the rear edge (negative: behind the base origin) [m]
    front: float  # x of the front edge [m]
    half_width: float  # [m]

    def __post_init__(self) -> None:
        if not (self.rear < self.front and self.half_width > 0):
            raise SafetyConfigError(
                f"footprint: need rear < front and half_width > 0, got rear {self.rear!r}, "
                f"front {self.front!r}, half_width {self.half_width!r}"
            )

    @property
    def length(self) -> float:
        return self.front - self.rear

    @property
    def width(self) -> float:
        return 2.0 * self.half_width

    def corners(self) -> NDArray[np.float64]:
        """(4, 2) corners in the base frame: front-left, front-right, rear-right, rear-left."""
        f, r, w = self.front, self.rear, self.half_width
        return np.array([[f, w], [f, -w], [r, -w], [r, w]], dtype=float)

    def reach(self) -> float:
        """The largest distance of a footprint point from the base origin [m]."""
        return float(np.hypot(max(abs(self.front), abs(self.rear)), self.half_width))


@lru_cache(maxsize=1)
def model_box() -> tuple[float, float, float]:
    """(rear, front, half_width) [m] of the Go2 model's collision geoms, standing (key ``home``)."""
    import mujoco

    from services.go2_model import GEOM_GROUP_ROBOT, load_mujoco_model

    m = load_mujoco_model()
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    mujoco.mj_kinematics(m, d)
    base = d.qpos[:2].copy()
    lo = np.full(2, np.inf)
    hi = np.full(2, -np.inf)
    for g in range(m.ngeom):
        if int(m.geom_bodyid[g]) == 0 or int(m.geom_group[g]) != GEOM_GROUP_ROBOT:
            continue
        R = d.geom_xmat[g].reshape(3, 3)
        centre = d.geom_xpos[g] + R @ m.geom_aabb[g, :3]
        half = np.abs(R) @ m.geom_aabb[g, 3:]
        lo = np.minimum(lo, centre[:2] - half[:2] - base)
        hi = np.maximum(hi, centre[:2] + half[:2] - base)
    if not (np.isfinite(lo).all() and np.isfinite(hi).all()):
        raise SafetyConfigError("footprint: the Go2 model has no robot collision geoms (geom group 1)")
    return float(lo[0]), float(hi[0]), float(max(hi[1], -lo[1]))


def go2_footprint(length: float = 0.70, width: float = 0.31) -> Footprint:
    """The model's collision box, extended at the front to ``length`` and widened to ``width`` [m]."""
    rear, front, half_width = model_box()
    front = max(front, rear + length)
    return Footprint(rear, front, max(half_width, width / 2.0))
