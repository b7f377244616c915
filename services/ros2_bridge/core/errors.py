"""The ROS 2 bridge's error."""

from __future__ import annotations

from shared_msgs.errors import TandemError

__all__ = ["RosInputError"]


class RosInputError(TandemError, ValueError):
    """A ROS 2 message the bridge refuses (non-finite, out of range, wrong frame, malformed).

    The message names the topic, the field and the value; the node counts it in health.
    """
