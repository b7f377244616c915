"""Typed configuration of the simulation bridge (defaults: the Go2's and the paper's figures)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

from services.go2_model import LidarMount
from shared_msgs.errors import TandemError

__all__ = [
    "SimBridgeError",
    "parse_cmd_schedule",
    "schedule_at",
    "parse_push_schedule",
    "LowLevelCfg",
    "LidarCfg",
    "EstimatorNoiseCfg",
    "KinematicCfg",
    "SimCfg",
]


class SimBridgeError(TandemError, ValueError):
    """Bad configuration or argument of the sim bridge; the message names the field."""


def _pos(name: str, v: float, allow_zero: bool = False) -> None:
    if not math.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        raise SimBridgeError(f"{name}: must be {'non-negative' if allow_zero else 'positive'} and finite, got {v!r}")


def parse_cmd_schedule(text: str) -> tuple[tuple[float, float, float], ...]:
    """``"t:v:w,t:v:w"`` -> ((t [s], v [m/s], omega [rad/s]), ...), times increasing.

    The same format as srb_mpc's ``--cmd-schedule``. Raises SimBridgeError naming the entry.
    """
    out: list[tuple[float, float, float]] = []
    if not text.strip():
        return ()
    for i, item in enumerate(text.split(",")):
        parts = item.strip().split(":")
        if len(parts) != 3:
            raise SimBridgeError(f"kinematic.cmd_schedule entry {i} {item!r}: expected t:v:w")
        try:
            t, v, w = (float(x) for x in parts)
        except ValueError:
            raise SimBridgeError(f"kinematic.cmd_schedule entry {i} {item!r}: not numbers") from None
        if not all(math.isfinite(x) for x in (t, v, w)):
            raise SimBridgeError(f"kinematic.cmd_schedule entry {i} {item!r}: not finite")
        if out and t <= out[-1][0]:
            raise SimBridgeError(f"kinematic.cmd_schedule entry {i} {item!r}: times must increase")
        out.append((t, v, w))
    return tuple(out)


def schedule_at(schedule: Sequence[tuple[float, float, float]], t: float) -> tuple[float, float]:
    """(v, omega) of a parsed schedule at stack time ``t`` [s]: the last step at or before t, else 0."""
    v = w = 0.0
    for ti, vi, wi in schedule:
        if ti <= t + 1e-12:
            v, w = vi, wi
        else:
            break
    return v, w


def parse_push_schedule(text: str) -> tuple[tuple[float, float, float, float], ...]:
    """``"t:fx:fy:duration,..."`` -> ((t [s], fx [N], fy [N], duration [s]), ...), for pushes on the base."""
    out: list[tuple[float, float, float, float]] = []
    for i, item in enumerate(x for x in text.replace(" ", "").split(",") if x):
        parts = item.split(":")
        try:
            t, fx, fy, dur = (float(v) for v in parts)
        except ValueError:
            raise SimBridgeError(f"push[{i}]: {item!r} is not t:fx:fy:duration") from None
        if not all(math.isfinite(v) for v in (t, fx, fy, dur)) or t < 0 or dur <= 0:
            raise SimBridgeError(f"push[{i}]: {item!r} needs t >= 0, a positive duration and finite forces")
        out.append((t, fx, fy, dur))
    return tuple(out)


@dataclass(frozen=True)
class LowLevelCfg:
    """The Go2 low-level law and its safety net (watchdog, gain limits, startup mode)."""

    watchdog_ms: float = 50.0  # no valid low_cmd for this long [ms of stack time] -> damping
    damping_kd: float = 2.0  # kd of the damping mode [N*m*s/rad] (kp = 0)
    kp_max: float = 500.0  # larger position gains are rejected [N*m/rad]
    kd_max: float = 50.0  # larger velocity gains are rejected [N*m*s/rad]
    startup: Literal["damping", "stand"] = "damping"  # before the first command: damping or hold home
    stand_kp: float = 60.0  # gains of the "stand" startup hold [N*m/rad]
    stand_kd: float = 5.0  # [N*m*s/rad]

    def __post_init__(self) -> None:
        _pos("lowlevel.watchdog_ms", self.watchdog_ms)
        _pos("lowlevel.damping_kd", self.damping_kd)
        _pos("lowlevel.kp_max", self.kp_max)
        _pos("lowlevel.kd_max", self.kd_max)
        if self.startup not in ("damping", "stand"):
            raise SimBridgeError(f"lowlevel.startup: {self.startup!r} is not one of damping, stand")


@dataclass(frozen=True)
class LidarCfg:
    """Simulated Unitree L1: 360 x 90 deg dome, non-repetitive scan."""

    enabled: bool = True
    points_per_second: float = 21600.0  # [1/s]
    frame_rate_hz: float = 10.0  # frames per second [Hz]
    horizontal_hz: float = 11.0  # azimuth rotation rate [rev/s]
    vertical_hz: float = 181.0 + (math.sqrt(5.0) - 1.0) / 2.0  # elevation sweeps [1/s]; irrational ratio: never repeats
    elevation_min_deg: float = 0.0  # dome, sensor frame [deg]
    elevation_max_deg: float = 90.0
    range_min: float = 0.05  # [m]
    range_max: float = 30.0  # [m]
    range_noise_std: float = 0.01  # Gaussian range noise [m] (the L1's +-2 cm class)
    ray_bin_s: float = 0.002  # rays within one bin share an origin (mj_multiRay); <= v * bin / 2 error [s]
    chunks_per_frame: int = 5  # SimCore casts a frame in this many pieces as it goes (flat tick cost)

    def __post_init__(self) -> None:
        for n in ("points_per_second", "frame_rate_hz", "horizontal_hz", "vertical_hz", "range_max", "ray_bin_s"):
            _pos(f"lidar.{n}", getattr(self, n))
        _pos("lidar.range_min", self.range_min, allow_zero=True)
        _pos("lidar.range_noise_std", self.range_noise_std, allow_zero=True)
        if not self.range_min < self.range_max:
            raise SimBridgeError(f"lidar.range_min ({self.range_min}) must be below lidar.range_max ({self.range_max})")
        if (
            isinstance(self.chunks_per_frame, bool)
            or not isinstance(self.chunks_per_frame, int)
            or self.chunks_per_frame < 1
        ):
            raise SimBridgeError(f"lidar.chunks_per_frame: expected a positive integer, got {self.chunks_per_frame!r}")
        if not -90.0 <= self.elevation_min_deg < self.elevation_max_deg <= 90.0:
            raise SimBridgeError("lidar.elevation_min_deg / elevation_max_deg: need -90 <= min < max <= 90")

    @property
    def frame_period(self) -> float:
        """Duration of one frame [s]."""
        return 1.0 / self.frame_rate_hz

    @property
    def points_per_frame(self) -> int:
        return int(round(self.points_per_second / self.frame_rate_hz))


@dataclass(frozen=True)
class EstimatorNoiseCfg:
    """Truth -> ``go2/base_state``: white noise plus a random-walk drift of an onboard estimator."""

    position_noise_std: float = 0.002  # [m]
    position_drift_std: float = 0.002  # xy random walk [m/sqrt(s)]
    yaw_drift_std: float = 0.001  # [rad/sqrt(s)]
    attitude_noise_std: float = 0.002  # small-angle noise on the orientation [rad]
    lin_vel_noise_std: float = 0.01  # [m/s]
    ang_vel_noise_std: float = 0.005  # [rad/s]
    gyro_noise_std: float = 0.002  # low_state IMU gyro [rad/s]
    accel_noise_std: float = 0.02  # low_state IMU accelerometer [m/s^2]

    def __post_init__(self) -> None:
        for n in self.__dataclass_fields__:
            _pos(f"estimator.{n}", getattr(self, n), allow_zero=True)


@dataclass(frozen=True)
class KinematicCfg:
    """``--kinematic``: the base is the unicycle of the paper's Example 1, eq. (3)."""

    enabled: bool = False
    v_max: float = 0.4  # |v| saturation [m/s] (the paper's blended-command bound)
    omega_max: float = 0.8  # |omega| saturation [rad/s]
    cmd_timeout_s: float = 0.5  # older cmd_vel -> stand still [s]
    base_height: float = 0.0  # [m]; <= 0: feet just on the floor in the home pose (0.2884 m)
    cmd_schedule: str = ""  # "t:v:w,t:v:w": a scripted path [s, m/s, rad/s] instead of cmd_vel

    def __post_init__(self) -> None:
        parse_cmd_schedule(self.cmd_schedule)  # raises SimBridgeError naming the bad entry
        _pos("kinematic.v_max", self.v_max)
        _pos("kinematic.omega_max", self.omega_max)
        _pos("kinematic.cmd_timeout_s", self.cmd_timeout_s)


@dataclass(frozen=True)
class SimCfg:
    """Everything :class:`~services.sim_bridge.core.SimCore` needs besides the scenario."""

    physics_dt: float = 0.001  # MuJoCo time step [s], <= 1 ms
    tick_s: float = 0.002  # control tick = clock period [s], an integer multiple of physics_dt
    seed: int = 0  # noise seed (LiDAR, estimator, IMU)
    init_base_height: float = 0.0  # [m]; <= 0: feet just touching the floor in the home pose (0.2884 m)
    fall_height: float = 0.15  # base height below which the robot has fallen [m]
    fall_angle: float = 1.0  # |roll| or |pitch| above which it has fallen [rad]
    lowlevel: LowLevelCfg = field(default_factory=LowLevelCfg)
    lidar: LidarCfg = field(default_factory=LidarCfg)
    lidar_mount: LidarMount = field(default_factory=LidarMount)
    estimator: EstimatorNoiseCfg = field(default_factory=EstimatorNoiseCfg)
    kinematic: KinematicCfg = field(default_factory=KinematicCfg)
    push: str = ""  # scripted pushes on the base "t:fx:fy:duration,..." [s, N, N, s] (world frame)

    def __post_init__(self) -> None:
        parse_push_schedule(self.push)  # raises SimBridgeError naming the bad entry
        if not 0.0 < self.physics_dt <= 0.001:
            raise SimBridgeError(f"physics_dt: must lie in (0, 0.001] s, got {self.physics_dt}")
        n = self.tick_s / self.physics_dt
        if self.tick_s <= 0 or abs(n - round(n)) > 1e-9:
            raise SimBridgeError(
                f"tick_s ({self.tick_s}) must be a positive integer multiple of physics_dt ({self.physics_dt})"
            )
        if abs(round(1e9 * self.tick_s) - 1e9 * self.tick_s) > 1e-3:
            raise SimBridgeError(f"tick_s ({self.tick_s}) must be a whole number of nanoseconds")
        fr = self.lidar.frame_period / self.tick_s
        if abs(fr - round(fr)) > 1e-9:
            raise SimBridgeError(
                f"lidar.frame_rate_hz: the frame period must be a whole number of ticks (tick_s = {self.tick_s})"
            )
        if int(round(fr)) % self.lidar.chunks_per_frame:
            raise SimBridgeError(
                f"lidar.chunks_per_frame: {self.lidar.chunks_per_frame} must divide the {int(round(fr))} ticks"
                " of a frame"
            )
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise SimBridgeError(f"seed: expected a non-negative integer, got {self.seed!r}")

    @property
    def substeps(self) -> int:
        return int(round(self.tick_s / self.physics_dt))

    @property
    def tick_ns(self) -> int:
        return int(round(self.tick_s * 1e9))
