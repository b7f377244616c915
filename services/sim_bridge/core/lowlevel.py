"""The Go2 low-level joint law with its watchdog and command validation.

tau = kp (q_des - q) + kd (dq_des - dq) + tau_ff, clipped to the torque limits, evaluated
at every physics step from the latest accepted ``LowCmd``. Damping mode is kp = 0,
kd = ``damping_kd``, q_des = dq_des = tau_ff = 0.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from .config import LowLevelCfg

__all__ = ["JointTargets", "validate_low_cmd", "LowLevelController"]

_FIELDS = ("q", "dq", "kp", "kd", "tau")


class JointTargets(NamedTuple):
    """Targets and gains in wire order, each (12,)."""

    q: np.ndarray
    dq: np.ndarray
    kp: np.ndarray
    kd: np.ndarray
    tau: np.ndarray


def validate_low_cmd(cmd: Any, cfg: LowLevelCfg) -> str | None:
    """None if ``cmd`` may be applied, else the reason it is rejected (names the field)."""
    arrs = []
    for name in _FIELDS:
        a = getattr(cmd, name, None)
        if a is None:
            return f"low_cmd.{name}: missing"
        a = np.asarray(a)
        if a.shape != (12,):
            return f"low_cmd.{name}: expected shape (12,), got {a.shape}"
        if a.dtype.kind not in "fiu":
            return f"low_cmd.{name}: expected numbers, got dtype {a.dtype}"
        arrs.append(a)
    st = np.stack(arrs)
    if not np.isfinite(st).all():
        bad = _FIELDS[int(np.flatnonzero(~np.isfinite(st).all(axis=1))[0])]
        return f"low_cmd.{bad}: contains NaN or inf"
    kp, kd = st[2], st[3]
    if kp.min() < 0 or kp.max() > cfg.kp_max:
        return f"low_cmd.kp: gains must lie in [0, {cfg.kp_max}], got min {kp.min():.3g} max {kp.max():.3g}"
    if kd.min() < 0 or kd.max() > cfg.kd_max:
        return f"low_cmd.kd: gains must lie in [0, {cfg.kd_max}], got min {kd.min():.3g} max {kd.max():.3g}"
    if not isinstance(getattr(cmd, "damping", False), (bool, np.bool_)):
        return "low_cmd.damping: expected a bool"
    return None


class LowLevelController:
    """Holds the latest accepted command; decides PD, damping or watchdog each tick.

    ``offer(cmd, t)`` at stack time ``t`` [s]: a command equal in header (stamp, seq,
    source) to the previous one is the same command seen again, not a new one.
    """

    def __init__(self, cfg: LowLevelCfg, torque_limits: np.ndarray, home_q: np.ndarray):
        self.cfg = cfg
        self.limit = np.asarray(torque_limits, dtype=float).copy()
        self._neg_limit = -self.limit
        self.home_q = np.asarray(home_q, dtype=float).copy()
        self._targets: JointTargets | None = None
        self._damping_req = False
        self._last_key: tuple[Any, Any, Any] | None = None
        self._last_t = -np.inf
        self.accepted = 0
        self.rejected = 0
        self.last_reject_reason = ""
        self.watchdog_trips = 0
        self.watchdog_at = -np.inf  # stack time [s] the latest trip began (damping on)
        self.watchdog_after_ms = float("nan")  # ... and how long after the last accepted command
        self.mode = "startup"
        z = np.zeros(12)
        self._damp = JointTargets(z, z, z, np.full(12, cfg.damping_kd), z)
        self._stand = JointTargets(self.home_q, z, np.full(12, cfg.stand_kp), np.full(12, cfg.stand_kd), z)

    def offer(self, cmd: Any, t: float) -> bool:
        """Consider a received command at stack time ``t`` [s]; True if newly accepted."""
        h = getattr(cmd, "header", None)
        key = (h.stamp_ns, h.seq, h.source) if h is not None else None
        if key is not None and key == self._last_key:
            return False
        self._last_key = key
        why = validate_low_cmd(cmd, self.cfg)
        if why is not None:
            self.rejected += 1
            self.last_reject_reason = why
            return False
        self._targets = JointTargets(*(np.array(getattr(cmd, n), dtype=float) for n in _FIELDS))
        self._damping_req = bool(cmd.damping)
        self._last_t = t
        self.accepted += 1
        return True

    def active(self, t: float) -> JointTargets:
        """The targets in force at stack time ``t`` [s] (updates ``mode``)."""
        if self._targets is None:
            self.mode = "startup_" + self.cfg.startup
            return self._stand if self.cfg.startup == "stand" else self._damp
        if (t - self._last_t) * 1e3 >= self.cfg.watchdog_ms - 1e-9:  # silent for the watchdog time: damp
            if self.mode != "watchdog":
                self.watchdog_trips += 1
                self.watchdog_at = t
                self.watchdog_after_ms = (t - self._last_t) * 1e3
            self.mode = "watchdog"
            return self._damp
        if self._damping_req:
            self.mode = "damping"
            return self._damp
        self.mode = "pd"
        return self._targets

    def torque(self, tg: JointTargets, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """The Go2 law, clipped to the torque limits [N*m]."""
        tau = np.subtract(tg.q, q)
        tau *= tg.kp
        e = np.subtract(tg.dq, dq)
        e *= tg.kd
        tau += e
        tau += tg.tau
        np.minimum(tau, self.limit, out=tau)
        np.maximum(tau, self._neg_limit, out=tau)
        out: np.ndarray = tau
        return out

    def counters(self) -> dict[str, Any]:
        return {
            "mode": self.mode,
            "cmds_accepted": self.accepted,
            "cmds_rejected": self.rejected,
            "last_reject_reason": self.last_reject_reason,
            "watchdog_trips": self.watchdog_trips,
            # the latest trip's onset (stack time) and its delay after the last accepted command
            "last_cmd_t_s": round(float(self._last_t), 4) if np.isfinite(self._last_t) else None,
            "watchdog_at_t_s": round(float(self.watchdog_at), 4) if np.isfinite(self.watchdog_at) else None,
            "watchdog_after_ms": None if np.isnan(self.watchdog_after_ms) else round(self.watchdog_after_ms, 2),
        }
