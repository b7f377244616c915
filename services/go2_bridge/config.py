"""Typed, flat configuration of the Go2 bridge (one CLI flag per field)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from shared_msgs.errors import TandemError

from .core.estimator import EstimatorConfig
from .core.lowlevel import MotorMap
from .core.remote import RemoteConfig
from .core.safety import SafetyConfig
from .dds import DdsConfig

__all__ = ["Go2BridgeConfig", "Go2BridgeConfigError"]

SPORT_MODE_CHECKS = ("both", "motion_switcher", "discovery", "none")


class Go2BridgeConfigError(TandemError, ValueError):
    """A bad bridge setting; the message names the value and the valid choices or range."""


@dataclass(frozen=True)
class Go2BridgeConfig:
    # DDS
    domain_id: int = 0  # the Go2's DDS domain
    interface: str = ""  # NIC on the robot's network (e.g. "eth0"); "" = Cyclone's choice
    loopback: bool = False  # DDS on 127.0.0.1 only (the fake robot, tests)
    dry_run: bool = False  # never create the rt/lowcmd writer: nothing is ever commanded
    check_state_crc: bool = True  # reject rt/lowstate samples whose CRC is wrong
    crc_fail_run: int = 10  # this many rt/lowstate CRC failures in a row: refuse to arm until a good sample
    motor_map: str = "0,1,2,3,4,5,6,7,8,9,10,11"  # motor slot of each stack joint (FR FL RR RL x hip thigh calf)
    # safety (core/safety.py)
    cmd_timeout_ms: float = 50.0  # go2/low_cmd older than this -> damping [ms]
    state_timeout_ms: float = 50.0  # rt/lowstate older than this -> not fresh [ms]
    arm_samples: int = 100  # consecutive fresh ticks before leaving WAIT
    damping_kd: float = 2.0  # [N*m*s/rad]
    kp_max: float = 100.0  # [N*m/rad]
    kd_max: float = 10.0  # [N*m*s/rad]
    tau_max: float = 45.0  # [N*m]
    estop_latch: bool = True
    # how "sport mode released" is established: motion_switcher = the robot's service answers
    # CheckMode with no mode; discovery = no DDS writer on rt/sportmodestate; both (default);
    # none = the operator vouches for it (not recommended)
    sport_mode_check: Literal["both", "motion_switcher", "discovery", "none"] = "both"
    discovery_period_ms: float = 100.0  # how often the DDS discovery facts are re-read [ms]
    # remote (core/remote.py)
    publish_remote: bool = True  # Go2 remote -> teleop/command at 50 Hz
    remote_v_max: float = 0.5  # [m/s]
    remote_omega_max: float = 1.0  # [rad/s]
    remote_deadman: str = "L1"
    remote_estop: str = "L2+B"
    # estimator (core/estimator.py)
    publish_base_state: bool = True  # go2/base_state from the estimator
    foot_force_scale: float = 1.0  # foot_force [N] = scale * (raw - offset)
    foot_force_offset: float = 0.0
    contact_force_low: float = 5.0  # [N] (after scaling)
    contact_force_high: float = 30.0  # [N]
    foot_compliance: float = 0.0  # foot sink per newton [m/N]; calibrate on the robot (docs/hardware.md)
    touchdown_ramp_s: float = 0.02  # contact trust ramps in after touchdown [s]

    def dds(self) -> DdsConfig:
        return DdsConfig(domain_id=self.domain_id, interface=self.interface, loopback=self.loopback)

    def safety(self) -> SafetyConfig:
        return SafetyConfig(
            cmd_timeout_ms=self.cmd_timeout_ms,
            state_timeout_ms=self.state_timeout_ms,
            arm_samples=self.arm_samples,
            damping_kd=self.damping_kd,
            kp_max=self.kp_max,
            kd_max=self.kd_max,
            tau_max=self.tau_max,
            estop_latch=self.estop_latch,
        )

    def remote(self) -> RemoteConfig:
        return RemoteConfig(
            v_max=self.remote_v_max,
            omega_max=self.remote_omega_max,
            deadman_button=self.remote_deadman,
            estop_combo=tuple(self.remote_estop.split("+")),
        )

    def estimator(self) -> EstimatorConfig:
        return EstimatorConfig(
            force_low=self.contact_force_low,
            force_high=self.contact_force_high,
            foot_compliance=self.foot_compliance,
            touchdown_ramp_s=self.touchdown_ramp_s,
        )

    def motors(self) -> MotorMap:
        try:
            slots = tuple(int(s) for s in self.motor_map.split(","))
        except ValueError:
            raise Go2BridgeConfigError(
                f"motor_map: expected 12 comma-separated integers, got {self.motor_map!r}"
            ) from None
        return MotorMap(slots)

    def validate(self) -> None:
        self.dds(), self.safety(), self.remote(), self.estimator(), self.motors()
        if self.sport_mode_check not in SPORT_MODE_CHECKS:
            raise Go2BridgeConfigError.choice("sport_mode_check", self.sport_mode_check, SPORT_MODE_CHECKS)
        if self.crc_fail_run < 1:
            raise Go2BridgeConfigError(f"crc_fail_run: {self.crc_fail_run!r} must be >= 1")
        if self.discovery_period_ms <= 0:
            raise Go2BridgeConfigError(f"discovery_period_ms: {self.discovery_period_ms!r} ms must be > 0")
