"""The human operator's command."""

from __future__ import annotations

from .codec import Header, f64, flag, message, text

__all__ = ["TeleopCommand"]


@message("TeleopCommand")
class TeleopCommand:
    """Joystick command u^H (teleop -> planner), 50 Hz."""

    header: Header
    v: float = f64(0.0, "m/s", "forward velocity command")
    omega: float = f64(0.0, "rad/s", "yaw-rate command")
    deadman: bool = flag(False, "deadman button held: the operator is commanding")
    estop: bool = flag(False, "emergency stop pressed: stand or damp, whatever the planner says")
    device: str = text("sim", "joystick | keyboard | sim | scripted:<name> | go2_remote")
