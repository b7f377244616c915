"""The safety stage's errors: every one a :class:`shared_msgs.errors.TandemError`."""

from __future__ import annotations

from shared_msgs.errors import TandemError

__all__ = ["SafetyError", "SafetyConfigError", "SafetyInputError"]


class SafetyError(TandemError):
    """Root of the safety stage's errors."""


class SafetyConfigError(SafetyError, ValueError):
    """An impossible safety configuration; the message names the field, the value and the valid range."""


class SafetyInputError(SafetyError, ValueError):
    """An input the filter cannot use (a pose, obstacles, walls); the message names it and what is valid."""
