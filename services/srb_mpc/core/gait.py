"""Trot scheduler, contact schedule over a horizon, Raibert footholds and swing trajectories.

Shared by the SRB NMPC (contact schedule and lever arms over the horizon) and the WBC
(swing-foot tracking at 500 Hz), so both evaluate exactly the same schedule from the gait
state that travels in ``LocoPlan``.

Leg order everywhere: FR, FL, RR, RL (Unitree's order).

Gait model: one phase ``phase`` in [0, 1) that advances at 1/period while walking. Leg i is
in stance while ``(phase + offset_i) mod 1 < duty``. Coming to a stand (command zero for
``stand_delay`` seconds): every leg in stance is *locked* in stance; a leg in swing finishes
its swing and then locks; once all four are locked the gait is standing and the phase freezes.
A non-zero command restarts the trot at phase 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from .errors import SRBMPCError

__all__ = [
    "GaitConfig",
    "GaitState",
    "GaitError",
    "GaitMode",
    "GAIT_MODES",
    "initial_gait_state",
    "advance_gait",
    "contact_at",
    "swing_progress",
    "time_to_touchdown",
    "contact_schedule",
    "raibert_foothold",
    "SwingSample",
    "swing_sample",
]

GaitMode = Literal["walk", "stopping", "stand"]
GAIT_MODES: tuple[GaitMode, ...] = ("walk", "stopping", "stand")


class GaitError(SRBMPCError):
    """Invalid gait configuration or input."""


@dataclass(frozen=True)
class GaitConfig:
    """Trot parameters (defaults: a 0.4 s trot, 8 cm swing apex)."""

    period: float = 0.4  # gait cycle [s]
    duty: float = 0.5  # stance fraction of the cycle
    offsets: tuple[float, ...] = (0.0, 0.5, 0.5, 0.0)  # FR FL RR RL phase offsets (trot), 4 values
    swing_height: float = 0.08  # apex clearance of the foot above its lift-off/touch-down [m]
    stand_delay: float = 1.0  # zero command held this long -> stand [s]; <= 0: never stand
    zero_v: float = 0.02  # |v| below this counts as zero [m/s]
    zero_omega: float = 0.05  # |omega| below this counts as zero [rad/s]
    raibert_gain: float = 0.06  # velocity-feedback gain of the foothold [s]
    foothold_limit: float = 0.15  # max foothold offset from the hip projection [m]
    ground_z: float = 0.022  # foot-centre height when touching flat ground (foot radius) [m]

    def __post_init__(self) -> None:
        if not 0.2 <= self.period <= 1.0:
            raise GaitError.out_of_range("period", self.period, 0.2, 1.0, "s")
        if not 0.3 <= self.duty < 1.0:
            raise GaitError(f"duty: {self.duty!r} is outside [0.3, 1)")
        if len(self.offsets) != 4:
            raise GaitError(f"offsets: needs 4 values (FR FL RR RL), got {self.offsets!r}")
        if self.swing_height <= 0.0:
            raise GaitError(f"swing_height: {self.swing_height!r} m must be > 0")

    @property
    def stance_time(self) -> float:
        return self.duty * self.period

    @property
    def swing_time(self) -> float:
        return (1.0 - self.duty) * self.period


@dataclass(frozen=True)
class GaitState:
    """Gait state at one instant; everything the schedule needs (travels in LocoPlan)."""

    phase: float = 0.0  # [0, 1)
    mode: GaitMode = "stand"
    locked: tuple[bool, ...] = (True, True, True, True)  # legs held in stance, FR FL RR RL
    idle_time: float = 0.0  # how long the command has been zero [s]


def initial_gait_state(walking: bool = False) -> GaitState:
    """Standing (all feet down) or trotting from phase 0."""
    if walking:
        return GaitState(phase=0.0, mode="walk", locked=(False,) * 4, idle_time=0.0)
    return GaitState()


def _native_stance(cfg: GaitConfig, phase: float, leg: int) -> bool:
    return ((phase + cfg.offsets[leg]) % 1.0) < cfg.duty


def _leg_phase(cfg: GaitConfig, phase: float, leg: int) -> float:
    return (phase + cfg.offsets[leg]) % 1.0


def contact_at(cfg: GaitConfig, gs: GaitState, dt_ahead: float = 0.0) -> np.ndarray:
    """Stance flags (4,) bool at ``dt_ahead`` seconds after the state's instant.

    The prediction assumes the mode does not change (no new command) over ``dt_ahead``.
    """
    if dt_ahead < 0.0:
        raise GaitError(f"dt_ahead: {dt_ahead!r} s must be >= 0")
    if gs.mode == "stand":
        return np.ones(4, dtype=bool)
    ph_future = gs.phase + dt_ahead / cfg.period
    out = np.empty(4, dtype=bool)
    for i in range(4):
        native = _native_stance(cfg, ph_future % 1.0, i)
        if gs.mode == "walk" or not gs.locked[i] and not _touched_down(cfg, gs.phase, ph_future, i):
            out[i] = native
        else:
            out[i] = True
    return out


def _touched_down(cfg: GaitConfig, ph_now: float, ph_future: float, leg: int) -> bool:
    """True if leg, in swing at ph_now, reaches its next touchdown by ph_future (unwrapped)."""
    lp = _leg_phase(cfg, ph_now, leg)
    if lp < cfg.duty:
        return True  # already in stance
    return (ph_future - ph_now) >= (1.0 - lp)


def swing_progress(cfg: GaitConfig, gs: GaitState, dt_ahead: float = 0.0) -> np.ndarray:
    """Per leg: fraction in [0, 1] of the current swing at ``dt_ahead`` (0 for stance legs)."""
    c = contact_at(cfg, gs, dt_ahead)
    ph = (gs.phase + dt_ahead / cfg.period) % 1.0
    out = np.zeros(4)
    for i in range(4):
        if not c[i]:
            out[i] = (_leg_phase(cfg, ph, i) - cfg.duty) / (1.0 - cfg.duty)
    return np.clip(out, 0.0, 1.0)


def time_to_touchdown(cfg: GaitConfig, gs: GaitState, leg: int) -> float:
    """Seconds until the leg's next touchdown (0 if in stance)."""
    if contact_at(cfg, gs)[leg]:
        return 0.0
    lp = _leg_phase(cfg, gs.phase, leg)
    return (1.0 - lp) * cfg.period


def advance_gait(cfg: GaitConfig, gs: GaitState, dt: float, v: float, omega: float) -> GaitState:
    """One step of the scheduler: update mode from the command, then advance the phase by dt [s]."""
    if dt < 0.0:
        raise GaitError(f"dt: {dt!r} s must be >= 0")
    zero = abs(v) < cfg.zero_v and abs(omega) < cfg.zero_omega
    idle = gs.idle_time + dt if zero else 0.0
    mode, phase, locked = gs.mode, gs.phase, gs.locked
    if not zero and mode != "walk":
        # start (or resume) trotting. From a stand the trot starts at phase 0 now, at this step: the
        # time since the previous step was spent standing (the plans of it had no gait), so it does not
        # advance the new phase. (Advanced by it, a starved planner whose previous release was 0.13 s
        # ago started the trot two thirds into the first swing, with the feet still on the ground.)
        if mode == "stand":
            return GaitState(phase=0.0, mode="walk", locked=(False,) * 4, idle_time=0.0)
        mode, locked = "walk", (False,) * 4
    elif zero and mode == "walk" and cfg.stand_delay > 0.0 and idle >= cfg.stand_delay:
        mode = "stopping"
        locked = tuple(bool(_native_stance(cfg, phase, i)) for i in range(4))
    if mode == "stand":
        return GaitState(phase=phase, mode="stand", locked=(True,) * 4, idle_time=idle)
    new_phase = phase + dt / cfg.period
    if mode == "stopping":
        locked = tuple(bool(locked[i] or _touched_down(cfg, phase, new_phase, i)) for i in range(4))
        if all(locked):
            return GaitState(phase=new_phase % 1.0, mode="stand", locked=(True,) * 4, idle_time=idle)
    return GaitState(phase=new_phase % 1.0, mode=mode, locked=locked, idle_time=idle)


def contact_schedule(cfg: GaitConfig, gs: GaitState, n: int, dt: float) -> np.ndarray:
    """Stance flags (n, 4) uint8 at knots k*dt, k = 0..n-1 (the MPC's contact schedule)."""
    if n <= 0 or dt <= 0.0:
        raise GaitError(f"n, dt: both must be positive, got n={n!r}, dt={dt!r} s")
    return np.array([contact_at(cfg, gs, k * dt) for k in range(n)], dtype=np.uint8)


def raibert_foothold(
    cfg: GaitConfig,
    hip_xy: np.ndarray,
    base_vel_xy: np.ndarray,
    cmd_vel_xy: np.ndarray,
    yaw_rate: float,
    height: float,
    gravity: float = 9.81,
) -> np.ndarray:
    """Raibert foothold [x, y, ground_z] in world for one leg.

    ``hip_xy`` is the hip's predicted ground projection at touchdown [m]; the foot lands
    half a stance ahead along the commanded velocity, plus velocity feedback
    k (v - v_cmd), plus the centripetal term 0.5 sqrt(h/g) (v x omega).
    """
    hip_xy = np.asarray(hip_xy, dtype=float)
    v = np.asarray(base_vel_xy, dtype=float)
    vc = np.asarray(cmd_vel_xy, dtype=float)
    off = 0.5 * cfg.stance_time * vc + cfg.raibert_gain * (v - vc)
    off = off + 0.5 * math.sqrt(max(height, 0.05) / gravity) * np.array([v[1] * yaw_rate, -v[0] * yaw_rate])
    nrm = float(np.linalg.norm(off))
    if nrm > cfg.foothold_limit:
        off *= cfg.foothold_limit / nrm
    return np.array([hip_xy[0] + off[0], hip_xy[1] + off[1], cfg.ground_z])


@dataclass(frozen=True)
class SwingSample:
    """Swing-foot reference at one instant, world frame."""

    pos: np.ndarray  # [m]
    vel: np.ndarray  # [m/s]
    acc: np.ndarray  # [m/s^2]


def _quintic(s: float) -> tuple[float, float, float]:
    """Minimum-jerk blend b(s) = 10s^3 - 15s^4 + 6s^5 and its first two derivatives."""
    s = min(max(s, 0.0), 1.0)
    b = s**3 * (10.0 - 15.0 * s + 6.0 * s * s)
    db = 30.0 * s * s * (1.0 - s) ** 2
    ddb = 60.0 * s * (1.0 - s) * (1.0 - 2.0 * s)
    return b, db, ddb


def swing_sample(
    p_liftoff: np.ndarray, p_touchdown: np.ndarray, height: float, s: float, swing_time: float
) -> SwingSample:
    """Swing reference at progress s in [0, 1] over a swing of ``swing_time`` [s].

    Horizontal: minimum-jerk blend from lift-off to touchdown (zero velocity and
    acceleration at both ends). Vertical: minimum-jerk up to the apex
    max(z0, z1) + height at s = 0.5, then down to the touchdown height.
    """
    if swing_time <= 0.0:
        raise GaitError(f"swing_time: {swing_time!r} s must be > 0")
    p0 = np.asarray(p_liftoff, dtype=float)
    p1 = np.asarray(p_touchdown, dtype=float)
    s = min(max(float(s), 0.0), 1.0)
    b, db, ddb = _quintic(s)
    pos = p0 + (p1 - p0) * b
    vel = (p1 - p0) * db / swing_time
    acc = (p1 - p0) * ddb / swing_time**2
    apex = max(p0[2], p1[2]) + height
    if s < 0.5:
        zb, zdb, zddb = _quintic(2.0 * s)
        z0, z1 = p0[2], apex
    else:
        zb, zdb, zddb = _quintic(2.0 * s - 1.0)
        z0, z1 = apex, p1[2]
    pos[2] = z0 + (z1 - z0) * zb
    vel[2] = (z1 - z0) * zdb * 2.0 / swing_time
    acc[2] = (z1 - z0) * zddb * 4.0 / swing_time**2
    return SwingSample(pos=pos, vel=vel, acc=acc)
