"""The CRC-32 the Go2 checks on ``rt/lowcmd`` (Unitree SDK ``crc32_core``).

Algorithm (published with the Unitree SDK): polynomial 0x04C11DB7, register initialised to
0xFFFFFFFF, no reflection, no final xor, fed 32-bit words most significant bit first; the
words are the packed little-endian C struct read as ``uint32``, all but the last (the ``crc``
member itself). Per bit the SDK shifts the register, xors the polynomial if the bit shifted
out was set, and xors the polynomial again if the data bit is set; that is the textbook
MSB-first CRC with the data bit xored into the top of the register, i.e. CRC-32/MPEG-2 over
each word's bytes in big-endian order.

:func:`crc32_core_reference` is that loop, bit by bit (slow, for tests);
:func:`crc32_core` computes the same through :func:`binascii.crc32` (reflected CRC-32) on
bit-reversed bytes, fast enough for 500 Hz.
"""

from __future__ import annotations

import binascii
from collections.abc import Iterable

import numpy as np

from shared_msgs.errors import TandemError

__all__ = ["POLY", "INIT", "crc32_core", "crc32_core_reference", "crc32_mpeg2", "struct_crc", "CrcError"]

POLY = 0x04C11DB7
INIT = 0xFFFFFFFF
_BITREV8 = bytes(int(f"{i:08b}"[::-1], 2) for i in range(256))


class CrcError(TandemError, ValueError):
    """Input the CRC cannot be taken over (not whole 32-bit words)."""


def _bitrev32(x: int) -> int:
    return int(f"{x:032b}"[::-1], 2)


def crc32_core_reference(words: Iterable[int]) -> int:
    """Bit-by-bit transcription of the SDK loop over ``uint32`` words."""
    crc = INIT
    for w in words:
        w = int(w) & 0xFFFFFFFF
        for bit in range(31, -1, -1):
            top = crc & 0x80000000
            crc = (crc << 1) & 0xFFFFFFFF
            if top:
                crc ^= POLY
            if (w >> bit) & 1:
                crc ^= POLY
    return crc


def crc32_mpeg2(data: bytes, init: int = INIT) -> int:
    """CRC-32/MPEG-2 of a byte string (MSB first, poly 0x04C11DB7, no final xor)."""
    r = binascii.crc32(bytes(data).translate(_BITREV8), _bitrev32(init) ^ 0xFFFFFFFF)
    return _bitrev32(r ^ 0xFFFFFFFF)


def crc32_core(words_le: bytes) -> int:
    """SDK ``crc32_core`` over little-endian ``uint32`` words given as bytes."""
    if len(words_le) % 4:
        raise CrcError(f"crc32_core: {len(words_le)} bytes is not a whole number of 32-bit words")
    be = np.frombuffer(words_le, dtype="<u4").astype(">u4").tobytes()
    return crc32_mpeg2(be)


def struct_crc(packed_c_struct: bytes) -> int:
    """CRC of a packed C struct whose last word is the ``crc`` member (excluded)."""
    if len(packed_c_struct) % 4 or len(packed_c_struct) < 4:
        raise CrcError(f"struct_crc: {len(packed_c_struct)} bytes is not a whole number of 32-bit words")
    return crc32_core(packed_c_struct[:-4])
