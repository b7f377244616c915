"""Go2 ``rt/lowcmd`` / ``rt/lowstate`` samples <-> the stack's joint arrays.

The stack's joint order (``shared_msgs.go2.JOINT_NAMES``) is Unitree's motor order, FR FL RR
RL x (hip, thigh, calf); :class:`MotorMap` still names, per stack joint, the motor slot it
drives, so a different wiring is one table. Motor slots that no joint maps to are *held at
the stop values* (Unitree's ``PosStopF`` / ``VelStopF`` with zero gains and torque).

Encoding fills the packed C struct, takes the CRC over it (:mod:`.crc`) and emits the XCDR1
payload; decoding checks size, header, finiteness and, for states, the CRC, raising
:class:`SampleError` for anything wrong so the caller counts and skips the sample.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from shared_msgs.errors import TandemError

from .crc import struct_crc
from .layout import LayoutError, layout_of
from .unitree_idl import NUM_MOTORS, LowCmd_, LowState_

__all__ = [
    "POS_STOP",
    "VEL_STOP",
    "HEAD",
    "LEVEL_LOW",
    "MODE_SERVO",
    "MotorMap",
    "JointCommand",
    "EncodedLowCmd",
    "DecodedLowCmd",
    "DecodedLowState",
    "StateSample",
    "SampleError",
    "StateCrcError",
    "encode_lowcmd",
    "decode_lowcmd",
    "encode_lowstate",
    "decode_lowstate",
    "damping_command",
]

POS_STOP = 2.146e9  # Unitree PosStopF: "no position loop"
VEL_STOP = 16000.0  # Unitree VelStopF: "no velocity loop"
HEAD = b"\xfe\xef"
LEVEL_LOW = 0xFF  # level_flag for low-level control
MODE_SERVO = 0x01  # motor mode: servo (FOC) on
NUM_JOINTS = 12

_CMD = layout_of(LowCmd_)
_STATE = layout_of(LowState_)
_CMD_MOTOR0 = _CMD.index["motor_cmd[0].mode"]
_CMD_MOTOR_STRIDE = _CMD.index["motor_cmd[1].mode"] - _CMD_MOTOR0  # 9 leaves per MotorCmd_
_ST_MOTOR0 = _STATE.index["motor_state[0].mode"]
_ST_MOTOR_STRIDE = _STATE.index["motor_state[1].mode"] - _ST_MOTOR0
_MS = {k: _STATE.index[f"motor_state[0].{k}"] - _ST_MOTOR0 for k in ("mode", "q", "dq", "tau_est", "temperature")}


class SampleError(TandemError, ValueError):
    """A DDS sample that is malformed (size, header, CRC, non-finite or out-of-range values)."""


class StateCrcError(SampleError):
    """An rt/lowstate sample whose CRC word is not the CRC of its C layout."""


@dataclass(frozen=True)
class MotorMap:
    """Stack joint i drives motor slot ``motor_of_joint[i]`` (Unitree order: identity)."""

    motor_of_joint: tuple[int, ...] = tuple(range(NUM_JOINTS))

    def __post_init__(self) -> None:
        m = self.motor_of_joint
        if len(m) != NUM_JOINTS or len(set(m)) != NUM_JOINTS or not all(0 <= s < NUM_MOTORS for s in m):
            raise ValueError(
                f"motor_of_joint must be {NUM_JOINTS} distinct motor slots in 0..{NUM_MOTORS - 1}, got {m}"
            )

    @property
    def unused_slots(self) -> tuple[int, ...]:
        return tuple(s for s in range(NUM_MOTORS) if s not in self.motor_of_joint)


@dataclass(frozen=True)
class JointCommand:
    """Per-joint command in stack order: tau = kp (q - q_m) + kd (dq - dq_m) + tau_ff."""

    q: np.ndarray
    dq: np.ndarray
    kp: np.ndarray
    kd: np.ndarray
    tau: np.ndarray


def damping_command(kd: float) -> JointCommand:
    """Damping, as the Go2 expects it: kp = 0, kd > 0, zero velocity target, no position loop."""
    z = np.zeros(NUM_JOINTS)
    return JointCommand(q=np.full(NUM_JOINTS, POS_STOP), dq=z, kp=z, kd=np.full(NUM_JOINTS, float(kd)), tau=z)


@dataclass(frozen=True)
class EncodedLowCmd:
    payload: bytes  # XCDR1 payload for DDS (header + body)
    crc: int


def encode_lowcmd(cmd: JointCommand, motor_map: MotorMap = MotorMap()) -> EncodedLowCmd:
    """Stack-order command -> a LowCmd_ sample with level flag, head, stop values and CRC."""
    motors = [[MODE_SERVO, POS_STOP, VEL_STOP, 0.0, 0.0, 0.0, 0, 0, 0] for _ in range(NUM_MOTORS)]
    arrays = [np.asarray(a, dtype=float) for a in (cmd.q, cmd.dq, cmd.tau, cmd.kp, cmd.kd)]
    for a, name in zip(arrays, ("q", "dq", "tau", "kp", "kd"), strict=True):
        if a.shape != (NUM_JOINTS,) or not np.isfinite(a).all():
            raise SampleError(f"JointCommand.{name}: expected {NUM_JOINTS} finite values, got {a}")
    q, dq, tau, kp, kd = (a.tolist() for a in arrays)
    for j, slot in enumerate(motor_map.motor_of_joint):
        motors[slot] = [MODE_SERVO, q[j], dq[j], tau[j], kp[j], kd[j], 0, 0, 0]
    flat = [HEAD, LEVEL_LOW, 0, 0, 0, 0, 0, 0]
    for m in motors:
        flat.extend(m)
    flat.extend([b"\x00", b"\x00\x00\x00", bytes(40), bytes(12), bytes(2), 0, 0, 0])
    # bms_cmd: off (uint8 scalar) then reserve[3] (bytes)
    flat[-8] = 0
    crc = struct_crc(_CMD.pack_c(flat))
    flat[-1] = crc
    return EncodedLowCmd(_CMD.pack_cdr(flat), crc)


@dataclass(frozen=True)
class DecodedLowCmd:
    head: bytes
    level_flag: int
    mode: np.ndarray  # (20,) per motor slot
    q: np.ndarray
    dq: np.ndarray
    tau: np.ndarray
    kp: np.ndarray
    kd: np.ndarray
    crc: int
    crc_expected: int

    @property
    def crc_ok(self) -> bool:
        return self.crc == self.crc_expected


def decode_lowcmd(payload: bytes) -> DecodedLowCmd:
    """A LowCmd_ payload -> its fields per motor slot (used by the fake robot)."""
    try:
        flat = list(_CMD.unpack_cdr(payload))
    except (LayoutError, Exception) as exc:  # struct.error too
        raise SampleError(f"LowCmd_: {exc}") from None
    crc = flat[-1]
    expected = struct_crc(_CMD.pack_c(flat))
    m = np.array(flat[_CMD_MOTOR0 : _CMD_MOTOR0 + NUM_MOTORS * _CMD_MOTOR_STRIDE], dtype=float).reshape(NUM_MOTORS, -1)
    return DecodedLowCmd(
        head=flat[0],
        level_flag=flat[1],
        mode=m[:, 0].astype(int),
        q=m[:, 1],
        dq=m[:, 2],
        tau=m[:, 3],
        kp=m[:, 4],
        kd=m[:, 5],
        crc=crc,
        crc_expected=expected,
    )


@dataclass(frozen=True)
class DecodedLowState:
    """One rt/lowstate sample in stack joint order."""

    q: np.ndarray  # (12,) [rad]
    dq: np.ndarray  # (12,) [rad/s]
    tau_est: np.ndarray  # (12,) [N*m]
    imu_quat: np.ndarray  # (4,) (w, x, y, z)
    gyro: np.ndarray  # (3,) [rad/s]
    accel: np.ndarray  # (3,) [m/s^2]
    foot_force: np.ndarray  # (4,) raw sensor counts, FR FL RR RL
    tick: int  # [ms]
    wireless_remote: bytes  # 40 bytes
    level_flag: int
    motor_mode: np.ndarray  # (12,)
    crc_ok: bool = True  # the CRC word matched (always checked; only rejected when asked to)


def decode_lowstate(payload: bytes, motor_map: MotorMap = MotorMap(), check_crc: bool = True) -> DecodedLowState:
    """A LowState_ payload -> stack-order arrays. Raises :class:`SampleError` on anything wrong."""
    try:
        flat = _STATE.unpack_cdr(payload)
    except Exception as exc:
        raise SampleError(f"LowState_: {exc}") from None
    if flat[0] != HEAD:
        raise SampleError(f"LowState_: head {flat[0].hex()}, expected {HEAD.hex()}")
    expected = struct_crc(_STATE.pack_c(flat))
    crc_ok = flat[-1] == expected
    if check_crc and not crc_ok:
        raise StateCrcError(f"LowState_: crc {flat[-1]:#010x}, computed {expected:#010x}")
    ix = _STATE.index
    i = ix["imu_state.quaternion"]
    imu = np.array(flat[i : i + 10], dtype=float)
    slots = np.array(motor_map.motor_of_joint)
    base = _ST_MOTOR0 + slots * _ST_MOTOR_STRIDE
    f = np.array(flat, dtype=object)
    q = f[base + _MS["q"]].astype(float)
    dq = f[base + _MS["dq"]].astype(float)
    tau = f[base + _MS["tau_est"]].astype(float)
    mode = f[base + _MS["mode"]].astype(int)
    quat = imu[0:4]
    for name, a in (("q", q), ("dq", dq), ("tau_est", tau), ("imu", imu)):
        if not np.isfinite(a).all():
            raise SampleError(f"LowState_: non-finite {name}")
    n = math.sqrt(float(quat @ quat))
    if not 0.9 < n < 1.1:
        raise SampleError(f"LowState_: IMU quaternion norm {n:.3f}")
    k = ix["foot_force"]
    return DecodedLowState(
        q=q,
        dq=dq,
        tau_est=tau,
        imu_quat=quat / n,
        gyro=imu[4:7],
        accel=imu[7:10],
        foot_force=np.array(flat[k : k + 4], dtype=float),
        tick=int(flat[ix["tick"]]),
        wireless_remote=flat[ix["wireless_remote"]],
        level_flag=int(flat[ix["level_flag"]]),
        motor_mode=mode,
        crc_ok=crc_ok,
    )


@dataclass
class StateSample:
    """What the fake robot (or a test) puts into one rt/lowstate sample, stack order."""

    q: np.ndarray = field(default_factory=lambda: np.zeros(NUM_JOINTS))
    dq: np.ndarray = field(default_factory=lambda: np.zeros(NUM_JOINTS))
    tau_est: np.ndarray = field(default_factory=lambda: np.zeros(NUM_JOINTS))
    imu_quat: np.ndarray = field(default_factory=lambda: np.array([1.0, 0, 0, 0]))
    gyro: np.ndarray = field(default_factory=lambda: np.zeros(3))
    accel: np.ndarray = field(default_factory=lambda: np.array([0, 0, 9.81]))
    foot_force: np.ndarray = field(default_factory=lambda: np.zeros(4))
    tick: int = 0
    wireless_remote: bytes = bytes(40)
    level_flag: int = 0


def encode_lowstate(s: StateSample, motor_map: MotorMap = MotorMap(), corrupt_crc: bool = False) -> bytes:
    """Stack-order state -> a LowState_ payload with a valid CRC (or a wrong one on request)."""
    flat = list(_STATE.unpack_cdr(_EMPTY_STATE))
    ix = _STATE.index
    flat[ix["level_flag"]] = int(s.level_flag)
    i = ix["imu_state.quaternion"]
    flat[i : i + 10] = [float(x) for x in (*s.imu_quat, *s.gyro, *s.accel)]
    for j, slot in enumerate(motor_map.motor_of_joint):
        b = _ST_MOTOR0 + slot * _ST_MOTOR_STRIDE
        flat[b + _MS["mode"]] = MODE_SERVO
        flat[b + _MS["q"]] = float(s.q[j])
        flat[b + _MS["dq"]] = float(s.dq[j])
        flat[b + _MS["tau_est"]] = float(s.tau_est[j])
    k = ix["foot_force"]
    flat[k : k + 4] = [int(round(x)) for x in s.foot_force]
    flat[ix["tick"]] = int(s.tick) & 0xFFFFFFFF
    flat[ix["wireless_remote"]] = bytes(s.wireless_remote)
    crc = struct_crc(_STATE.pack_c(flat))
    flat[-1] = crc ^ (1 if corrupt_crc else 0)
    return _STATE.pack_cdr(flat)


_EMPTY_STATE = LowState_().serialize()
