"""The bridge loop, independent of the runtime: one call per 2 ms tick.

Phases of :meth:`Go2Bridge.tick`: **read** (take every rt/lowstate sample; malformed ones
are counted and skipped), **estimate** (the Kalman filter on each valid sample),
**arbitrate** (:class:`~.core.safety.SafetySupervisor` on the preconditions, the latest
go2/low_cmd and the e-stops), **write** (rt/lowcmd, unless the decision is to publish
nothing or the bridge is a dry run). It returns the stack messages to publish.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from shared_msgs.codec import Header
from shared_msgs.go2 import BaseState, LowCmd, LowState
from shared_msgs.teleop import TeleopCommand

from .config import Go2BridgeConfig
from .core.estimator import EstimatorError, EstimatorInput, LinearKalmanEstimator
from .core.lowlevel import (
    DecodedLowState,
    JointCommand,
    SampleError,
    StateCrcError,
    decode_lowstate,
    encode_lowcmd,
)
from .core.remote import RemoteError, decode_remote, remote_to_teleop
from .core.safety import CommandRejected, Decision, Preconditions, SafetySupervisor, check_command
from .dds import LOWCMD_TOPIC, SPORTSTATE_TOPIC, DdsLink

__all__ = ["Go2Bridge", "TickResult"]

log = logging.getLogger("go2_bridge")


@dataclass
class TickResult:
    decision: Decision
    low_state: LowState | None = None  # newest rt/lowstate of this tick, stack form
    base_state: BaseState | None = None
    teleop: TeleopCommand | None = None  # at the remote rate
    published: bool = False  # a rt/lowcmd sample went out this tick


@dataclass
class Counters:
    state_samples: int = 0
    state_malformed: int = 0
    state_crc_failed: int = 0  # rt/lowstate samples whose CRC did not match (counted whether rejected or not)
    state_crc_fail_run: int = 0  # consecutive CRC failures up to the newest sample
    remote_malformed: int = 0
    cmd_rejected: int = 0
    lowcmd_written: int = 0
    lowcmd_suppressed_dry_run: int = 0
    estimator_errors: int = 0
    last_malformed: str = ""
    last_rejected: str = ""


class Go2Bridge:
    def __init__(self, cfg: Go2BridgeConfig, link: DdsLink | None = None, kinematics=None) -> None:
        cfg.validate()
        self.cfg = cfg
        self.motor_map = cfg.motors()
        self.link = link if link is not None else DdsLink(cfg.dds(), role="bridge", dry_run=cfg.dry_run)
        if cfg.dry_run and self.link.writer is not None:
            raise ValueError("dry run needs a link without an rt/lowcmd writer")
        self.safety = SafetySupervisor(cfg.safety())
        self.remote_cfg = cfg.remote()
        self.estimator = None
        if cfg.publish_base_state:
            if kinematics is None:
                from .core.kinematics import LegKinematics

                kinematics = LegKinematics()
            self.estimator = LinearKalmanEstimator(cfg.estimator(), kinematics)
        self.n = Counters()
        self.latest: DecodedLowState | None = None
        self.latest_t_ns: int | None = None
        self.motion_switcher = None
        if cfg.sport_mode_check in ("both", "motion_switcher"):
            from .motion_switcher import MotionSwitcherClient

            self.motion_switcher = MotionSwitcherClient(self.link.dp)
        self.sport_writers = 0
        self.other_lowcmd_writers = 0
        self._next_discovery_ns = 0
        self._next_remote_ns = 0
        self.remote_estop = False
        self.last_decision: Decision | None = None

    # -- phases -----------------------------------------------------------------------
    def _read(self, t_ns: int) -> list[DecodedLowState]:
        out = []
        for payload in self.link.take_raw():
            try:
                s = decode_lowstate(payload, self.motor_map, self.cfg.check_state_crc)
            except StateCrcError as exc:
                self._crc_failed(str(exc))
                self.n.state_malformed += 1
                self.n.last_malformed = str(exc)
                continue
            except SampleError as exc:
                self.n.state_malformed += 1
                self.n.last_malformed = str(exc)
                if self.n.state_malformed <= 5 or self.n.state_malformed % 1000 == 0:
                    log.warning("malformed rt/lowstate skipped (%d so far): %s", self.n.state_malformed, exc)
                continue
            if s.crc_ok:
                self.n.state_crc_fail_run = 0
            else:  # --check-state-crc false: counted, used
                self._crc_failed("CRC mismatch accepted (--check-state-crc false)")
            out.append(s)
        if out:
            self.n.state_samples += len(out)
            self.latest, self.latest_t_ns = out[-1], t_ns
        return out

    def _crc_failed(self, what: str) -> None:
        self.n.state_crc_failed += 1
        self.n.state_crc_fail_run += 1
        k = self.n.state_crc_failed
        if k == 1:
            log.error(
                "rt/lowstate CRC MISMATCH (%s). If every sample fails, the robot computes its state CRC "
                "differently from this bridge: it will not arm while the failures persist "
                "(%d in a row); check `tandem go2 check` and report it, or, having verified the samples, "
                "run with --check-state-crc false",
                what,
                self.cfg.crc_fail_run,
            )
        elif k in (10, 100) or k % 1000 == 0:
            log.error("rt/lowstate CRC failures: %d so far (%d in a row): %s", k, self.n.state_crc_fail_run, what)

    def crc_persisting(self) -> bool:
        """rt/lowstate has failed its CRC ``crc_fail_run`` times in a row (and failures are rejected)."""
        return self.cfg.check_state_crc and self.n.state_crc_fail_run >= self.cfg.crc_fail_run

    def alert(self) -> str:
        """One line for ``tandem status`` when something needs the operator, else ""."""
        n = self.n
        if self.crc_persisting():
            return f"rt/lowstate CRC failing ({n.state_crc_fail_run} in a row, {n.state_crc_failed} total): not arming"
        if n.state_crc_failed:
            return f"rt/lowstate CRC failures: {n.state_crc_failed}"
        return ""

    def _discover(self, t_ns: int) -> None:
        if t_ns < self._next_discovery_ns:
            return
        self._next_discovery_ns = t_ns + int(self.cfg.discovery_period_ms * 1e6)
        self.sport_writers = len(self.link.writers_on(SPORTSTATE_TOPIC))
        self.other_lowcmd_writers = len(self.link.writers_on(LOWCMD_TOPIC))

    def preconditions(self, t_ns: int) -> Preconditions:
        fresh = self.latest_t_ns is not None and (t_ns - self.latest_t_ns) / 1e6 <= self.cfg.state_timeout_ms
        check = self.cfg.sport_mode_check
        released, why = True, []
        if check in ("both", "discovery") and self.sport_writers:
            released = False
            why.append(f"{self.sport_writers} writer(s) on rt/sportmodestate")
        if self.motion_switcher is not None and not self.motion_switcher.released(t_ns / 1e9):
            released = False
            why.append(self.motion_switcher.describe(t_ns / 1e9))
        return Preconditions(
            state_fresh=fresh,
            sport_mode_released=released,
            no_other_lowcmd_writer=self.other_lowcmd_writers == 0,
            sport_detail="; ".join(why),
            state_crc_ok=not self.crc_persisting(),
            crc_detail=f"{self.n.state_crc_fail_run} in a row, {self.n.state_crc_failed} in all",
        )

    @staticmethod
    def _joint_command(msg: LowCmd) -> JointCommand:
        return JointCommand(
            q=np.asarray(msg.q),
            dq=np.asarray(msg.dq),
            kp=np.asarray(msg.kp),
            kd=np.asarray(msg.kd),
            tau=np.asarray(msg.tau),
        )

    def tick(
        self, t_ns: int, low_cmd: LowCmd | None, low_cmd_age_ms: float | None, teleop_estop: bool = False
    ) -> TickResult:
        """One 2 ms tick at stack (wall) time ``t_ns``; ``low_cmd`` is the latest go2/low_cmd."""
        states = self._read(t_ns)
        self._discover(t_ns)
        if self.motion_switcher is not None:
            self.motion_switcher.poll(t_ns / 1e9)
        res_state = res_base = res_teleop = None
        hdr = Header(stamp_ns=t_ns, source="go2_bridge")
        for s in states:
            if self.estimator is not None:
                ff = self.cfg.foot_force_scale * (s.foot_force - self.cfg.foot_force_offset)
                try:
                    e = self.estimator.update(EstimatorInput(s.q, s.dq, s.imu_quat, s.gyro, s.accel, ff))
                    res_base = BaseState(
                        header=hdr,
                        position=e.position,
                        quat=e.quat,
                        lin_vel=e.lin_vel,
                        ang_vel=e.ang_vel,
                        source="estimator",
                    )
                except EstimatorError:
                    self.n.estimator_errors += 1
        if states:
            s = states[-1]
            ff = self.cfg.foot_force_scale * (s.foot_force - self.cfg.foot_force_offset)
            res_state = LowState(
                header=hdr,
                q=s.q,
                dq=s.dq,
                tau_est=s.tau_est,
                imu_quat=s.imu_quat,
                gyro=s.gyro,
                accel=s.accel,
                foot_force=ff,
                tick=s.tick,
            )
            try:
                r = decode_remote(s.wireless_remote)
                fields = remote_to_teleop(r, self.remote_cfg)
                self.remote_estop = fields["estop"]
                if self.cfg.publish_remote and t_ns >= self._next_remote_ns and not r.idle:
                    self._next_remote_ns = t_ns + 20_000_000
                    res_teleop = TeleopCommand(header=hdr, **fields)
            except RemoteError as exc:
                self.n.remote_malformed += 1
                self.n.last_malformed = str(exc)
        cmd = None
        asks_damping = False
        if low_cmd is not None:
            try:
                cmd = self._joint_command(low_cmd)
                check_command(cmd, self.safety.cfg)
                asks_damping = bool(low_cmd.damping)
            except CommandRejected as exc:
                cmd = None
                self.n.cmd_rejected += 1
                self.n.last_rejected = str(exc)
        d = self.safety.decide(
            self.preconditions(t_ns),
            cmd,
            low_cmd_age_ms if cmd is not None else None,
            asks_damping,
            teleop_estop or self.remote_estop,
        )
        if d.mode != (self.last_decision.mode if self.last_decision else None):
            log.info("mode %s: %s", d.mode.value, d.reason)
        self.last_decision = d
        published = False
        if d.command is not None:
            if self.link.writer is None:
                self.n.lowcmd_suppressed_dry_run += 1
            else:
                self.link.write_raw(encode_lowcmd(d.command, self.motor_map).payload)
                self.n.lowcmd_written += 1
                published = True
        return TickResult(d, res_state, res_base, res_teleop, published)

    def damp_out(self, duration_s: float = 0.2, period_s: float = 0.002) -> int:
        """On shutdown: send damping for ``duration_s`` if the bridge was commanding (never in dry run).

        The robot holds its last command when rt/lowcmd stops, so a bridge that goes away
        leaves damping, not a PD target, behind. Paced with sleep: call it only at stop.
        """
        import time

        if self.link.writer is None or not self.safety.armed:
            return 0
        payload = encode_lowcmd(self.safety._damp, self.motor_map).payload
        n = max(1, int(round(duration_s / period_s)))
        for _ in range(n):
            self.link.write_raw(payload)
            self.n.lowcmd_written += 1
            time.sleep(period_s)
        return n

    def health(self) -> dict:
        d = self.last_decision
        return {
            "mode": d.mode.value if d else "none",
            "reason": d.reason if d else "",
            "dry_run": self.cfg.dry_run,
            "sport_mode_writers": self.sport_writers,
            "motion_switcher_mode": None if self.motion_switcher is None else self.motion_switcher.mode_name,
            "other_lowcmd_writers": self.other_lowcmd_writers,
            "estop_latched": self.safety.estop_latched,
            "alert": self.alert(),
            **vars(self.n),
            "mode_ticks": dict(self.safety.counts),
        }

    def close(self) -> None:
        self.link.close()
