"""The teleop service's error."""

from __future__ import annotations

from shared_msgs.errors import TandemError

__all__ = ["TeleopError"]


class TeleopError(TandemError, ValueError):
    """A bad teleop setting or device input; the message names the value and the valid choices."""
