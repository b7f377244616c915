"""The SRB NMPC's error: a bad configuration value or input, named with its valid range or choices."""

from __future__ import annotations

from shared_msgs.errors import TandemError

__all__ = ["SRBMPCError"]


class SRBMPCError(TandemError, ValueError):
    """Invalid SRB MPC configuration or input (gait, model, NMPC, planner, plan message)."""
