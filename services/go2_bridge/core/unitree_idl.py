# cyclonedds annotates IDL members in its own type language (t.array[t.byte, 3], t.sequence[...]),
# which is not Python typing: mypy cannot check those annotations.
# mypy: disable-error-code="type-arg, valid-type, assignment"
"""The Go2's DDS types ``unitree_go::msg::dds_::*``, written from their published field layout.

These are the types of the robot's ``rt/lowcmd`` (LowCmd_) and ``rt/lowstate`` (LowState_)
topics. Type names, member names, member order and member types follow the layout Unitree
publishes for the Go2 (unitree_go ``LowCmd_`` / ``LowState_`` / ``MotorCmd_`` / ``MotorState_`` /
``IMUState_`` / ``BmsCmd_`` / ``BmsState_``); all are *final* structs with sequential member ids.

The DDS payload is **not** the C struct byte for byte: XCDR1 aligns each primitive relative to
the start of the body and neither aligns nor pads nested structs, so the body is 808 / 1176
bytes where the packed C struct is 812 / 1180. The robot's CRC is taken over the C layout
(natural alignment), which :mod:`.layout` derives from these classes and :mod:`.crc` hashes;
never over the payload.

IDL ``octet`` members are declared ``types.byte``. Unitree's Python SDK writes them
``types.uint8``, which cyclonedds 0.10.2 (the Go2's DDS) describes to discovery as an octet;
cyclonedds 11 describes ``uint8`` as an unsigned 8-bit integer, which changes the XTypes type
information, and Unitree's side then matches nothing (it rejects the type object). Declared
as ``byte`` here, the type information is exactly 0.10.2's for Unitree's definitions
(tests/go2_bridge/test_type_info.py). Arrays of octets travel as ``bytes`` in Python.
"""

from dataclasses import dataclass, field

import cyclonedds.idl.types as t
from cyclonedds.idl import IdlStruct
from cyclonedds.idl.annotations import autoid, final

__all__ = [
    "MotorCmd_",
    "MotorState_",
    "IMUState_",
    "BmsCmd_",
    "BmsState_",
    "LowCmd_",
    "LowState_",
    "NUM_MOTORS",
    "LOWCMD_SIZE",
    "LOWSTATE_SIZE",
    "TYPE_NAMES",
]

NUM_MOTORS = 20  # motor slots in the message; the Go2 uses the first 12
LOWCMD_SIZE = 812  # bytes of the packed struct (= XCDR1 body), crc word included
LOWSTATE_SIZE = 1180


@dataclass
@final
@autoid("sequential")
class MotorCmd_(IdlStruct, typename="unitree_go.msg.dds_.MotorCmd_"):
    mode: t.byte = 0  # 0x01 = servo (FOC) mode, 0x00 = off
    q: t.float32 = 0.0  # position target [rad]
    dq: t.float32 = 0.0  # velocity target [rad/s]
    tau: t.float32 = 0.0  # feed-forward torque [N*m]
    kp: t.float32 = 0.0  # [N*m/rad]
    kd: t.float32 = 0.0  # [N*m*s/rad]
    reserve: t.array[t.uint32, 3] = field(default_factory=lambda: [0, 0, 0])


@dataclass
@final
@autoid("sequential")
class MotorState_(IdlStruct, typename="unitree_go.msg.dds_.MotorState_"):
    mode: t.byte = 0
    q: t.float32 = 0.0  # [rad]
    dq: t.float32 = 0.0  # [rad/s]
    ddq: t.float32 = 0.0  # [rad/s^2]
    tau_est: t.float32 = 0.0  # [N*m]
    q_raw: t.float32 = 0.0
    dq_raw: t.float32 = 0.0
    ddq_raw: t.float32 = 0.0
    temperature: t.byte = 0  # [degC]
    lost: t.uint32 = 0
    reserve: t.array[t.uint32, 2] = field(default_factory=lambda: [0, 0])


@dataclass
@final
@autoid("sequential")
class IMUState_(IdlStruct, typename="unitree_go.msg.dds_.IMUState_"):
    quaternion: t.array[t.float32, 4] = field(default_factory=lambda: [1.0, 0.0, 0.0, 0.0])  # (w, x, y, z)
    gyroscope: t.array[t.float32, 3] = field(default_factory=lambda: [0.0] * 3)  # [rad/s], body
    accelerometer: t.array[t.float32, 3] = field(default_factory=lambda: [0.0] * 3)  # [m/s^2], body
    rpy: t.array[t.float32, 3] = field(default_factory=lambda: [0.0] * 3)  # [rad]
    temperature: t.byte = 0


@dataclass
@final
@autoid("sequential")
class BmsCmd_(IdlStruct, typename="unitree_go.msg.dds_.BmsCmd_"):
    off: t.byte = 0
    reserve: t.array[t.byte, 3] = b"\x00\x00\x00"


@dataclass
@final
@autoid("sequential")
class BmsState_(IdlStruct, typename="unitree_go.msg.dds_.BmsState_"):
    version_high: t.byte = 0
    version_low: t.byte = 0
    status: t.byte = 0
    soc: t.byte = 0  # [%]
    current: t.int32 = 0  # [mA]
    cycle: t.uint16 = 0
    bq_ntc: t.array[t.byte, 2] = b"\x00\x00"
    mcu_ntc: t.array[t.byte, 2] = b"\x00\x00"
    cell_vol: t.array[t.uint16, 15] = field(default_factory=lambda: [0] * 15)  # [mV]


@dataclass
@final
@autoid("sequential")
class LowCmd_(IdlStruct, typename="unitree_go.msg.dds_.LowCmd_"):
    head: t.array[t.byte, 2] = b"\xfe\xef"
    level_flag: t.byte = 0xFF  # 0xFF = low level
    frame_reserve: t.byte = 0
    sn: t.array[t.uint32, 2] = field(default_factory=lambda: [0, 0])
    version: t.array[t.uint32, 2] = field(default_factory=lambda: [0, 0])
    bandwidth: t.uint16 = 0
    motor_cmd: t.array[MotorCmd_, 20] = field(default_factory=lambda: [MotorCmd_() for _ in range(20)])
    bms_cmd: BmsCmd_ = field(default_factory=BmsCmd_)
    wireless_remote: t.array[t.byte, 40] = bytes(40)
    led: t.array[t.byte, 12] = bytes(12)
    fan: t.array[t.byte, 2] = bytes(2)
    gpio: t.byte = 0
    reserve: t.uint32 = 0
    crc: t.uint32 = 0


@dataclass
@final
@autoid("sequential")
class LowState_(IdlStruct, typename="unitree_go.msg.dds_.LowState_"):
    head: t.array[t.byte, 2] = b"\xfe\xef"
    level_flag: t.byte = 0
    frame_reserve: t.byte = 0
    sn: t.array[t.uint32, 2] = field(default_factory=lambda: [0, 0])
    version: t.array[t.uint32, 2] = field(default_factory=lambda: [0, 0])
    bandwidth: t.uint16 = 0
    imu_state: IMUState_ = field(default_factory=IMUState_)
    motor_state: t.array[MotorState_, 20] = field(default_factory=lambda: [MotorState_() for _ in range(20)])
    bms_state: BmsState_ = field(default_factory=BmsState_)
    foot_force: t.array[t.int16, 4] = field(default_factory=lambda: [0] * 4)  # raw sensor units
    foot_force_est: t.array[t.int16, 4] = field(default_factory=lambda: [0] * 4)
    tick: t.uint32 = 0  # [ms]
    wireless_remote: t.array[t.byte, 40] = bytes(40)
    bit_flag: t.byte = 0
    adc_reel: t.float32 = 0.0
    temperature_ntc1: t.byte = 0
    temperature_ntc2: t.byte = 0
    power_v: t.float32 = 0.0  # [V]
    power_a: t.float32 = 0.0  # [A]
    fan_frequency: t.array[t.uint16, 4] = field(default_factory=lambda: [0] * 4)
    reserve: t.uint32 = 0
    crc: t.uint32 = 0


TYPE_NAMES = {
    cls.__name__: "unitree_go::msg::dds_::" + cls.__name__
    for cls in (MotorCmd_, MotorState_, IMUState_, BmsCmd_, BmsState_, LowCmd_, LowState_)
}
