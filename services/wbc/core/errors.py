"""The WBC's error: a bad configuration value, named with its valid range."""

from __future__ import annotations

from shared_msgs.errors import TandemError

__all__ = ["WBCError"]


class WBCError(TandemError, ValueError):
    """Invalid whole-body controller configuration or input."""
