"""The Go2 remote's ``wireless_remote`` bytes (40, in rt/lowstate) -> an operator command.

Layout (Unitree ``xRockerBtnDataStruct``, little endian): head[2]; a 16-bit button word,
LSB first R1 L1 start select R2 L2 F1 F2 A B X Y up right down left; float32 lx, rx, ry,
L2 (analog), ly; 16 idle bytes. Sticks are in [-1, 1], +ly forward, +rx right.

Mapping to :class:`shared_msgs.teleop.TeleopCommand` (the remote as an operator input):
v = v_max * ly, omega = -omega_max * rx (stick right turns right, i.e. negative yaw rate),
each after a dead band; deadman = the configured button is held; e-stop = every button of
the configured combination is held (default L2 + B, the remote's usual damping combination).
"""

from __future__ import annotations

import math
import struct
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from shared_msgs.errors import TandemError

__all__ = [
    "BUTTONS",
    "RemoteState",
    "RemoteConfig",
    "RemoteError",
    "decode_remote",
    "remote_to_teleop",
    "encode_remote",
]

BUTTONS = ("R1", "L1", "start", "select", "R2", "L2", "F1", "F2", "A", "B", "X", "Y", "up", "right", "down", "left")
_FMT = struct.Struct("<2sH5f16s")


class RemoteError(TandemError, ValueError):
    """wireless_remote bytes that are not a valid remote frame."""


@dataclass(frozen=True)
class RemoteState:
    buttons: frozenset[str]  # names of the pressed buttons
    lx: float
    rx: float
    ry: float
    l2: float
    ly: float

    @property
    def idle(self) -> bool:
        """Nothing pressed and sticks centred (also what an absent remote sends: zeros)."""
        return not self.buttons and max(abs(self.lx), abs(self.rx), abs(self.ry), abs(self.ly)) < 1e-6


@dataclass(frozen=True)
class RemoteConfig:
    v_max: float = 0.5  # forward speed at full stick [m/s]
    omega_max: float = 1.0  # yaw rate at full stick [rad/s]
    dead_band: float = 0.05  # stick dead band [-]
    deadman_button: str = "L1"  # held = operator commanding; "none" = always commanding
    estop_combo: tuple[str, ...] = ("L2", "B")

    def __post_init__(self) -> None:
        for b in (*self.estop_combo, *(() if self.deadman_button == "none" else (self.deadman_button,))):
            if b not in BUTTONS:
                raise RemoteError(f"unknown remote button {b!r}; valid: {', '.join(BUTTONS)}")
        if not self.estop_combo:
            raise RemoteError(f"estop_combo: must name at least one of {', '.join(BUTTONS)}")
        for name in ("v_max", "omega_max"):
            if getattr(self, name) < 0:
                raise RemoteError(f"{name}: {getattr(self, name)!r} must be >= 0")
        if not 0 <= self.dead_band < 1:
            raise RemoteError(f"dead_band: {self.dead_band!r} is outside [0, 1)")


def decode_remote(raw: bytes) -> RemoteState:
    """40 bytes -> :class:`RemoteState`. Raises :class:`RemoteError` if malformed."""
    if len(raw) != 40:
        raise RemoteError(f"wireless_remote: {len(raw)} bytes, expected 40")
    _, word, lx, rx, ry, l2, ly, _ = _FMT.unpack(raw)
    for name, v in (("lx", lx), ("rx", rx), ("ry", ry), ("ly", ly)):
        if not math.isfinite(v) or abs(v) > 1.001:
            raise RemoteError(f"wireless_remote: stick {name} = {v}, expected [-1, 1]")
    if not math.isfinite(l2):
        raise RemoteError("wireless_remote: L2 analog not finite")
    pressed = frozenset(b for i, b in enumerate(BUTTONS) if word >> i & 1)
    return RemoteState(pressed, lx, rx, ry, l2, ly)


def encode_remote(
    buttons: Iterable[str] = (), lx: float = 0.0, rx: float = 0.0, ry: float = 0.0, l2: float = 0.0, ly: float = 0.0
) -> bytes:
    """The inverse of :func:`decode_remote` (for the fake robot and tests)."""
    word = 0
    for b in buttons:
        word |= 1 << BUTTONS.index(b)
    return _FMT.pack(b"\x00\x00", word, lx, rx, ry, l2, ly, bytes(16))


def _band(x: float, db: float) -> float:
    if abs(x) <= db:
        return 0.0
    return math.copysign((abs(x) - db) / (1.0 - db), x)


def remote_to_teleop(r: RemoteState, cfg: RemoteConfig) -> dict[str, Any]:
    """Fields of a TeleopCommand (v, omega, deadman, estop, device) from the remote."""
    deadman = cfg.deadman_button == "none" or cfg.deadman_button in r.buttons
    estop = all(b in r.buttons for b in cfg.estop_combo)
    v = cfg.v_max * _band(max(-1.0, min(1.0, r.ly)), cfg.dead_band)
    omega = -cfg.omega_max * _band(max(-1.0, min(1.0, r.rx)), cfg.dead_band)
    return {"v": v, "omega": omega, "deadman": deadman, "estop": estop, "device": "go2_remote"}
