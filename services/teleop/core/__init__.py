"""Pure teleop logic: operator models and device decoding (no I/O, no clocks)."""

from .devices import JoystickMapping, JoystickState, KeyboardState, joystick_command, js_event, mapping_from_dict
from .errors import TeleopError
from .hud import HudState, hud_line, intervention
from .operators import (
    OPERATORS,
    AdversarialDriver,
    BoltzmannDriver,
    CarLikeDriver,
    Command,
    Driver,
    StraightDriver,
    make_driver,
)

__all__ = [
    "TeleopError",
    "JoystickMapping",
    "JoystickState",
    "KeyboardState",
    "js_event",
    "mapping_from_dict",
    "HudState",
    "hud_line",
    "intervention",
    "joystick_command",
    "OPERATORS",
    "AdversarialDriver",
    "BoltzmannDriver",
    "CarLikeDriver",
    "Command",
    "Driver",
    "StraightDriver",
    "make_driver",
]
