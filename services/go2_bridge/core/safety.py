"""What the bridge may send to the motors, decided once per 2 ms tick.

Modes (:class:`Mode`):

* ``WAIT``: a precondition does not hold; **nothing is published** on rt/lowcmd.
  Preconditions: the robot is in low-level mode, i.e. sport mode released (the robot's
  motion_switcher service answers CheckMode with no mode, and no DDS writer on
  ``rt/sportmodestate`` exists: see the bridge's ``sport_mode_check``), no other writer on
  ``rt/lowcmd`` exists in the domain, and rt/lowstate has been received fresh
  (< ``state_timeout_ms``) for ``arm_samples`` consecutive ticks, and its samples are not
  failing their CRC persistently (a robot whose CRC differs is refused, and says so).
* ``DAMPING``: kp = 0, kd = ``damping_kd`` on every joint (the Go2's damping): when the
  latest go2/low_cmd is older than ``cmd_timeout_ms`` (50 ms), asks for damping, or was
  rejected, and when rt/lowstate goes stale after arming.
* ``ESTOP``: damping, latched (until restart) by an e-stop from teleop/command or the remote.
* ``ACTIVE``: the latest go2/low_cmd is forwarded.

A command outside the configured gain/torque limits is *rejected*, not clipped: it counts
as a bad command and the bridge damps until a valid one arrives.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

import numpy as np

from shared_msgs.errors import TandemError

from .lowlevel import JointCommand, damping_command

__all__ = [
    "Mode",
    "SafetyConfig",
    "SafetyConfigError",
    "Preconditions",
    "Decision",
    "SafetySupervisor",
    "CommandRejected",
    "check_command",
]


class Mode(str, enum.Enum):
    WAIT = "wait_preconditions"
    DAMPING = "damping"
    ESTOP = "estop"
    ACTIVE = "active"


class CommandRejected(TandemError, ValueError):
    """A go2/low_cmd outside the safety limits."""


class SafetyConfigError(TandemError, ValueError):
    """A bad safety setting; the message names the value and its valid range."""


@dataclass(frozen=True)
class SafetyConfig:
    cmd_timeout_ms: float = 50.0  # go2/low_cmd older than this -> damping [ms]
    state_timeout_ms: float = 50.0  # rt/lowstate older than this -> not fresh [ms]
    arm_samples: int = 100  # consecutive fresh ticks of rt/lowstate before leaving WAIT
    damping_kd: float = 2.0  # damping gain [N*m*s/rad]
    kp_max: float = 100.0  # [N*m/rad]
    kd_max: float = 10.0  # [N*m*s/rad]
    tau_max: float = 45.0  # |feed-forward torque| limit [N*m] (Go2 knee peak ~45)
    estop_latch: bool = True  # e-stop holds until restart

    def __post_init__(self) -> None:
        for name in ("cmd_timeout_ms", "state_timeout_ms"):
            if getattr(self, name) <= 0:
                raise SafetyConfigError(f"{name}: {getattr(self, name)!r} ms must be > 0")
        if self.arm_samples < 1:
            raise SafetyConfigError(f"arm_samples: {self.arm_samples!r} must be >= 1")
        if not self.damping_kd > 0:
            raise SafetyConfigError(f"damping_kd: {self.damping_kd!r} must be > 0 (damping is kp = 0, kd > 0)")


@dataclass(frozen=True)
class Preconditions:
    state_fresh: bool
    sport_mode_released: bool  # motion_switcher reports no mode and/or no rt/sportmodestate writer
    no_other_lowcmd_writer: bool
    sport_detail: str = ""  # why sport mode counts as active
    state_crc_ok: bool = True  # rt/lowstate is not failing its CRC persistently
    crc_detail: str = ""  # the CRC failures, if any

    def reasons(self) -> list[str]:
        out = []
        if not self.state_crc_ok:
            out.append(f"rt/lowstate fails its CRC ({self.crc_detail or 'persistently'}): refusing to arm")
        if not self.sport_mode_released:
            out.append(f"sport mode not released ({self.sport_detail or 'active'}): release it first")
        if not self.no_other_lowcmd_writer:
            out.append("another writer on rt/lowcmd exists")
        if not self.state_fresh:
            out.append("rt/lowstate not fresh")
        return out


@dataclass(frozen=True)
class Decision:
    mode: Mode
    command: JointCommand | None  # None: publish nothing
    reason: str


def check_command(cmd: JointCommand, cfg: SafetyConfig) -> None:
    """Raise :class:`CommandRejected` if a command breaks the gain or torque limits."""
    for name, a, lo, hi in (
        ("kp", cmd.kp, 0.0, cfg.kp_max),
        ("kd", cmd.kd, 0.0, cfg.kd_max),
        ("tau", cmd.tau, -cfg.tau_max, cfg.tau_max),
    ):
        a = np.asarray(a)
        if a.shape != (12,) or not np.isfinite(a).all() or (a < lo).any() or (a > hi).any():
            raise CommandRejected(f"low_cmd.{name} outside [{lo}, {hi}]: {np.round(a, 3).tolist()}")
    for name, a in (("q", cmd.q), ("dq", cmd.dq)):
        if np.asarray(a).shape != (12,) or not np.isfinite(a).all():
            raise CommandRejected(f"low_cmd.{name}: expected 12 finite values")


@dataclass
class SafetySupervisor:
    cfg: SafetyConfig = field(default_factory=SafetyConfig)
    fresh_run: int = 0
    armed: bool = False
    estop_latched: bool = False
    counts: dict[str, int] = field(default_factory=lambda: {m.value: 0 for m in Mode})

    def __post_init__(self) -> None:
        self._damp = damping_command(self.cfg.damping_kd)

    def decide(
        self,
        pre: Preconditions,
        cmd: JointCommand | None,
        cmd_age_ms: float | None,
        cmd_asks_damping: bool,
        estop: bool,
    ) -> Decision:
        """One tick. ``cmd`` is the latest *valid* low_cmd (None if none), ``cmd_age_ms`` its age."""
        d = self._decide(pre, cmd, cmd_age_ms, cmd_asks_damping, estop)
        self.counts[d.mode.value] += 1
        return d

    def _decide(
        self,
        pre: Preconditions,
        cmd: JointCommand | None,
        cmd_age_ms: float | None,
        cmd_asks_damping: bool,
        estop: bool,
    ) -> Decision:
        if estop:
            self.estop_latched = True
        elif not self.cfg.estop_latch:
            self.estop_latched = False
        self.fresh_run = self.fresh_run + 1 if pre.state_fresh else 0
        if not (pre.sport_mode_released and pre.no_other_lowcmd_writer):
            self.armed = False
            return Decision(Mode.WAIT, None, "; ".join(pre.reasons()))
        if not self.armed:
            if not pre.state_crc_ok:
                return Decision(Mode.WAIT, None, "; ".join(pre.reasons()))
            if self.fresh_run < self.cfg.arm_samples:
                return Decision(Mode.WAIT, None, f"rt/lowstate fresh for {self.fresh_run}/{self.cfg.arm_samples} ticks")
            self.armed = True
        if self.estop_latched:
            return Decision(Mode.ESTOP, self._damp, "e-stop (latched)" if self.cfg.estop_latch else "e-stop")
        if not pre.state_fresh:
            return Decision(Mode.DAMPING, self._damp, "rt/lowstate stale")
        if cmd is None or cmd_age_ms is None:
            return Decision(Mode.DAMPING, self._damp, "no go2/low_cmd yet")
        if cmd_age_ms > self.cfg.cmd_timeout_ms:
            return Decision(Mode.DAMPING, self._damp, f"go2/low_cmd stale ({cmd_age_ms:.0f} ms)")
        if cmd_asks_damping:
            return Decision(Mode.DAMPING, self._damp, "go2/low_cmd asks for damping")
        return Decision(Mode.ACTIVE, cmd, "forwarding go2/low_cmd")
