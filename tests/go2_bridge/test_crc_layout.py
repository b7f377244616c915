import ctypes
import os

import numpy as np
import pytest

from services.go2_bridge.core.crc import POLY, CrcError, crc32_core, crc32_core_reference, crc32_mpeg2, struct_crc
from services.go2_bridge.core.layout import layout_of
from services.go2_bridge.core.lowlevel import (
    HEAD,
    LEVEL_LOW,
    POS_STOP,
    VEL_STOP,
    JointCommand,
    MotorMap,
    SampleError,
    StateSample,
    damping_command,
    decode_lowcmd,
    decode_lowstate,
    encode_lowcmd,
    encode_lowstate,
)
from services.go2_bridge.core.unitree_idl import LowCmd_, LowState_


def words(*ws):
    return np.array(ws, dtype="<u4").tobytes()


def test_crc_hand_derived_vectors():
    # one word w from init I is f(I ^ w), f = 32 zero-bit shifts (derivation in crc.py's docstring)
    assert crc32_core(words(0xFFFFFFFF)) == 0  # f(0) = 0
    assert crc32_core(words(0xFFFFFFFE)) == POLY  # bit 0 reaches bit 31 after 31 shifts, shifted out once
    assert crc32_core(words(0xFFFFFFFD)) == (POLY << 1) & 0xFFFFFFFF  # one more shift, top bit of POLY clear
    assert crc32_core(b"") == 0xFFFFFFFF
    # catalogue check value of CRC-32/MPEG-2
    assert crc32_mpeg2(b"123456789") == 0x0376E6E7


def test_crc_fast_equals_sdk_loop():
    rng = np.random.default_rng(0)
    for n in (1, 2, 3, 17, 202):
        w = rng.integers(0, 2**32, n, dtype=np.uint64).astype("<u4")
        assert crc32_core(w.tobytes()) == crc32_core_reference(w.tolist())


def test_crc_rejects_partial_words():
    with pytest.raises(CrcError):
        crc32_core(b"abc")


def _ctypes_of(cls):
    """Independent C layout via ctypes (native alignment, little-endian machine)."""
    import typing

    import cyclonedds.idl.types as t

    prim = {
        "uint8": ctypes.c_uint8,
        "byte": ctypes.c_uint8,  # IDL octet
        "int8": ctypes.c_int8,
        "uint16": ctypes.c_uint16,
        "int16": ctypes.c_int16,
        "uint32": ctypes.c_uint32,
        "int32": ctypes.c_int32,
        "float32": ctypes.c_float,
    }
    fields = []
    for name, tp in typing.get_type_hints(cls, include_extras=True).items():
        n, elem = 1, tp
        if typing.get_origin(tp) is typing.Annotated and isinstance(typing.get_args(tp)[1], t.array):
            n, elem = typing.get_args(tp)[1].length, typing.get_args(tp)[1].subtype
        c = prim[typing.get_args(elem)[1]] if typing.get_origin(elem) is typing.Annotated else _ctypes_of(elem)
        fields.append((name, c * n if n > 1 or elem is not tp else c))
    return type(cls.__name__ + "C", (ctypes.Structure,), {"_fields_": fields})


def test_c_layout_matches_ctypes_and_published_sizes():
    for cls, size in ((LowCmd_, 812), (LowState_, 1180)):
        lay = layout_of(cls)
        C = _ctypes_of(cls)
        assert lay.c_size == ctypes.sizeof(C) == size
        for leaf in lay.leaves:
            if "[" not in leaf.path and "." not in leaf.path:
                assert leaf.c_offset == getattr(C, leaf.path).offset, leaf.path
        assert lay.leaves[-1].path == "crc" and lay.leaves[-1].c_offset == size - 4


def test_cdr_codec_matches_cyclonedds_serializer():
    rng = np.random.default_rng(1)
    s = LowCmd_()
    for i, m in enumerate(s.motor_cmd):
        m.mode, m.q, m.kd, m.reserve = i, float(rng.normal()), float(rng.random()), [i, 2 * i, 3]
    s.crc, s.gpio, s.led = 0xDEADBEEF, 7, bytes(range(12))
    lay = layout_of(LowCmd_)
    ser = s.serialize()
    flat = lay.unpack_cdr(ser)
    assert lay.pack_cdr(flat) == ser + bytes(-len(ser) % 4)
    back = LowCmd_.deserialize(lay.pack_cdr(flat))
    assert back.serialize() == ser and back.motor_cmd[5].reserve == [5, 10, 3]


def test_lowcmd_encoding_stop_values_and_crc():
    rng = np.random.default_rng(2)
    cmd = JointCommand(*(rng.normal(size=12) for _ in range(5)))
    enc = encode_lowcmd(cmd)
    s = LowCmd_.deserialize(enc.payload)
    assert bytes(s.head) == HEAD and s.level_flag == LEVEL_LOW
    assert all(m.mode == 1 for m in s.motor_cmd)
    assert np.allclose([m.q for m in s.motor_cmd[:12]], cmd.q.astype(np.float32))
    for m in s.motor_cmd[12:]:
        assert (m.q, m.dq, m.kp, m.kd, m.tau) == (np.float32(POS_STOP), VEL_STOP, 0, 0, 0)
    # the CRC is over the packed C struct, not over the DDS payload
    assert s.crc == struct_crc(layout_of(LowCmd_).pack_c(layout_of(LowCmd_).unpack_cdr(enc.payload)))
    assert s.crc != crc32_core(enc.payload[4:808])
    d = decode_lowcmd(enc.payload)
    assert d.crc_ok and np.allclose(d.kd[:12], cmd.kd.astype(np.float32))


def test_motor_map_permutation_and_validation():
    mm = MotorMap(tuple(range(3, 15)))
    enc = encode_lowcmd(damping_command(1.5), mm)
    d = decode_lowcmd(enc.payload)
    assert (d.kd[3:15] == 1.5).all() and (d.kd[:3] == 0).all() and (d.dq[:3] == VEL_STOP).all()
    with pytest.raises(ValueError, match="distinct"):
        MotorMap((0,) * 12)
    q = np.arange(12.0)
    st = decode_lowstate(encode_lowstate(StateSample(q=q), mm), mm)
    assert np.allclose(st.q, q)


def test_lowstate_malformed_rejected():
    good = encode_lowstate(StateSample(q=np.ones(12)))
    assert decode_lowstate(good).q[0] == 1.0
    with pytest.raises(SampleError, match="crc"):
        decode_lowstate(encode_lowstate(StateSample(), corrupt_crc=True))
    with pytest.raises(SampleError):
        decode_lowstate(good[:-40])
    with pytest.raises(SampleError):
        decode_lowstate(b"\x00\x01\x00\x00" + os.urandom(10))
    with pytest.raises(SampleError, match="non-finite"):
        decode_lowstate(encode_lowstate(StateSample(q=np.full(12, np.nan))))
    with pytest.raises(SampleError, match="quaternion"):
        decode_lowstate(encode_lowstate(StateSample(imu_quat=np.zeros(4))))
