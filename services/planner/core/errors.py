"""The planner's errors: every one a :class:`shared_msgs.errors.TandemError`."""

from __future__ import annotations

from shared_msgs.errors import TandemError

__all__ = ["PlannerError", "PlannerConfigError", "PlannerInputError", "PlannerBuildError"]


class PlannerError(TandemError):
    """Root of the planner's errors."""


class PlannerConfigError(PlannerError, ValueError):
    """An impossible planner configuration; the message names the field, the value and the valid range."""


class PlannerInputError(PlannerError, ValueError):
    """An input the planner cannot use (obstacles, walls, a state); the message names it and what is valid."""


class PlannerBuildError(PlannerError, RuntimeError):
    """The native solver could not be built or loaded (gcc failed, the C and Python layouts differ)."""
