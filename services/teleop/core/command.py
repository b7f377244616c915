"""A simulated operator's stick command."""

from __future__ import annotations

from typing import NamedTuple

__all__ = ["Command"]


class Command(NamedTuple):
    v: float  # [m/s]
    omega: float  # [rad/s]
    deadman: bool = True
