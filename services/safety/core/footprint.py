"""The robot's footprint in the base frame: the project's one Go2 footprint.

``services/go2_model/footprint.py`` (FOOTPRINT) is what every contact and clearance figure
uses: Unitree's published standing size, 0.70 m x 0.31 m, centred on the base origin. The
safety stage keeps its margin from the same rectangle (covered by circles, ``core/cbf.py``),
so its keep-out and the contacts the sim counts speak of one body.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from services.go2_model.footprint import FOOTPRINT

from .errors import SafetyConfigError

__all__ = ["Footprint", "go2_footprint"]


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


def go2_footprint(length: float = FOOTPRINT.length, width: float = FOOTPRINT.width) -> Footprint:
    """The Go2's rectangle (default: go2_model's FOOTPRINT, 0.70 x 0.31 m) centred on the base origin."""
    return Footprint(-length / 2.0, length / 2.0, width / 2.0)
