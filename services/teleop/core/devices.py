"""Joystick and keyboard decoding (pure): raw device events -> a teleop command.

The joystick is read through the Linux joystick API (``/dev/input/js*``): 8-byte events
``struct js_event {u32 time_ms; s16 value; u8 type; u8 number}``. The default mapping is
the DualShock 4 under the hid-sony/hid-playstation driver: left stick vertical (axis 1) is
forward velocity, right stick horizontal (axis 3) is yaw rate, L1 (button 4) is the
deadman, Circle (button 1) the e-stop (latched until Options, button 9).
"""

from __future__ import annotations

import struct
from collections.abc import Mapping
from dataclasses import dataclass, field

from .errors import TeleopError

__all__ = [
    "js_event",
    "JoystickMapping",
    "mapping_from_dict",
    "JoystickState",
    "joystick_command",
    "KeyboardState",
    "JS_EVENT_SIZE",
]

JS_EVENT_SIZE = 8
JS_BUTTON, JS_AXIS, JS_INIT = 0x01, 0x02, 0x80


def js_event(raw: bytes) -> tuple[int, int, int, int]:
    """Decode one event: (time [ms], value, type (without the init flag), number)."""
    if len(raw) != JS_EVENT_SIZE:
        raise TeleopError(f"js_event: expected {JS_EVENT_SIZE} bytes, got {len(raw)}")
    t, value, typ, num = struct.unpack("<IhBB", raw)
    return t, value, typ & ~JS_INIT, num


@dataclass(frozen=True)
class JoystickMapping:
    axis_v: int = 1  # left stick vertical (up is negative on the js API)
    axis_omega: int = 3  # right stick horizontal (left is negative)
    invert_v: bool = True
    invert_omega: bool = True  # stick left -> positive yaw rate (counter-clockwise)
    button_deadman: int = 4  # L1
    button_estop: int = 1  # Circle
    button_reset: int = 9  # Options: releases a latched e-stop
    deadzone: float = 0.08  # fraction of full scale


@dataclass
class JoystickState:
    axes: dict[int, float] = field(default_factory=dict)  # axis number -> position in [-1, 1]
    buttons: dict[int, bool] = field(default_factory=dict)  # button number -> pressed
    estop_latched: bool = False

    def apply(self, value: int, typ: int, num: int, mapping: JoystickMapping) -> None:
        if typ == JS_AXIS:
            self.axes[num] = max(-1.0, min(1.0, value / 32767.0))
        elif typ == JS_BUTTON:
            self.buttons[num] = bool(value)
            if num == mapping.button_estop and value:
                self.estop_latched = True
            if num == mapping.button_reset and value:
                self.estop_latched = False


def mapping_from_dict(d: Mapping[str, object], where: str = "joystick mapping") -> JoystickMapping:
    """A :class:`JoystickMapping` from a TOML table (keys as the dataclass fields; the missing
    ones keep the DualShock 4 default). Unknown keys and wrong types raise :class:`TeleopError`."""
    fields = JoystickMapping.__dataclass_fields__
    kw: dict[str, object] = {}
    for k, v in d.items():
        if k == "name":
            continue
        if k not in fields:
            raise TeleopError(f"{where}: unknown key {k!r} (valid: name, {', '.join(fields)})")
        default = getattr(JoystickMapping(), k)
        if isinstance(default, bool):
            if not isinstance(v, bool):
                raise TeleopError(f"{where}: {k} must be true or false, got {v!r}")
        elif isinstance(default, int):
            if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v <= 255:
                raise TeleopError(f"{where}: {k} must be an axis/button number 0..255, got {v!r}")
        elif isinstance(default, float):
            if isinstance(v, bool) or not isinstance(v, int | float) or not 0.0 <= float(v) < 1.0:
                raise TeleopError(f"{where}: {k} must be a fraction in [0, 1), got {v!r}")
            v = float(v)
        kw[k] = v
    m = JoystickMapping(**kw)  # type: ignore[arg-type]
    if m.axis_v == m.axis_omega:
        raise TeleopError(f"{where}: axis_v and axis_omega are both {m.axis_v}")
    if len({m.button_deadman, m.button_estop, m.button_reset}) != 3:
        raise TeleopError(f"{where}: button_deadman, button_estop and button_reset must differ")
    return m


def _shape(x: float, deadzone: float) -> float:
    if abs(x) < deadzone:
        return 0.0
    return (abs(x) - deadzone) / (1.0 - deadzone) * (1 if x > 0 else -1)


def joystick_command(
    st: JoystickState, mapping: JoystickMapping, v_max: float, omega_max: float
) -> tuple[float, float, bool, bool]:
    """(v [m/s], omega [rad/s], deadman, estop) scaled to the planner's box."""
    v = _shape(st.axes.get(mapping.axis_v, 0.0), mapping.deadzone) * (-1 if mapping.invert_v else 1)
    w = _shape(st.axes.get(mapping.axis_omega, 0.0), mapping.deadzone) * (-1 if mapping.invert_omega else 1)
    deadman = st.buttons.get(mapping.button_deadman, False)
    if not deadman:
        v, w = 0.0, 0.0
    return v * v_max, w * omega_max, deadman, st.estop_latched


@dataclass
class KeyboardState:
    """Keys: w/s forward/back, a/d yaw left/right, x stop, space e-stop (latched), r reset.

    A key press sets the command level (steps of 1/4 of the box); the deadman is held
    while keys keep coming (``hold_s`` after the last key), as a terminal gives no key-up.
    """

    v_max: float = 0.4
    omega_max: float = 0.8
    hold_s: float = 0.6
    v_level: int = 0
    w_level: int = 0
    estop: bool = False
    last_key_t: float = -1e9

    def key(self, ch: str, t: float) -> None:
        """One key press ``ch`` at time t [s]."""
        self.last_key_t = t
        if ch == "w":
            self.v_level = min(4, self.v_level + 1)
        elif ch == "s":
            self.v_level = max(-4, self.v_level - 1)
        elif ch == "a":
            self.w_level = min(4, self.w_level + 1)
        elif ch == "d":
            self.w_level = max(-4, self.w_level - 1)
        elif ch == "x":
            self.v_level = self.w_level = 0
        elif ch == " ":
            self.estop = True
            self.v_level = self.w_level = 0
        elif ch == "r":
            self.estop = False

    def command(self, t: float) -> tuple[float, float, bool, bool]:
        """(v [m/s], omega [rad/s], deadman, estop) at time t [s]."""
        deadman = (t - self.last_key_t) <= self.hold_s and not self.estop
        if not deadman:
            return 0.0, 0.0, False, self.estop
        return self.v_level / 4 * self.v_max, self.w_level / 4 * self.omega_max, True, self.estop
