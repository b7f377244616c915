"""Byte layouts of the Unitree IDL types: the packed C struct (what the CRC covers) and XCDR1.

Both layouts are derived from the IDL dataclasses in :mod:`.unitree_idl` by walking their
type hints, never written by hand:

* **C layout** (``c_struct``): natural alignment, every primitive at a multiple of its size,
  every nested struct aligned to its largest member and padded to a multiple of it. This is
  the in-memory ``unitree_go::msg::dds_::LowCmd_`` over which the robot computes the CRC
  (812 bytes for LowCmd_, 1180 for LowState_).
* **XCDR1 body** (``cdr_struct``): each primitive aligned relative to the start of the body,
  nested structs neither aligned nor padded; this is what travels on DDS after the 4-byte
  encapsulation header (808 and 1176 bytes here). It differs from the C layout, so the CRC
  may not be taken over the DDS payload.

A sample is handled as one flat tuple of leaves in declaration order (octet arrays as a
single ``bytes`` leaf), so packing and unpacking are one ``struct`` call each.
"""

from __future__ import annotations

import struct
import typing
from collections.abc import Iterator
from dataclasses import dataclass
from functools import cache
from typing import Any

import cyclonedds.idl.types as idl_types

from shared_msgs.errors import TandemError

__all__ = ["Leaf", "Layout", "layout_of", "LayoutError"]

_PRIMS = {  # idl name -> (struct code, size)
    "uint8": ("B", 1),
    "byte": ("B", 1),  # IDL octet
    "int8": ("b", 1),
    "uint16": ("H", 2),
    "int16": ("h", 2),
    "uint32": ("I", 4),
    "int32": ("i", 4),
    "uint64": ("Q", 8),
    "int64": ("q", 8),
    "float32": ("f", 4),
    "float64": ("d", 8),
}
CDR_HEADER_LE = b"\x00\x01\x00\x00"  # XCDR1, little endian, no options


class LayoutError(TandemError, ValueError):
    """Bytes of the wrong size or shape for a Unitree type."""


@dataclass(frozen=True)
class Leaf:
    path: str  # e.g. "motor_cmd[3].q"
    code: str  # struct code of one element
    count: int  # 1 for a scalar, n for an array (octet arrays: one bytes leaf of n)
    c_offset: int  # byte offset in the C struct


@dataclass(frozen=True)
class Layout:
    type_name: str
    leaves: tuple[Leaf, ...]
    c_struct: struct.Struct
    cdr_struct: struct.Struct
    index: dict[str, int]  # leaf path -> position in the flat tuple (arrays take `count` positions, bytes one)

    @property
    def c_size(self) -> int:
        return self.c_struct.size

    @property
    def cdr_size(self) -> int:
        return self.cdr_struct.size

    def unpack_cdr(self, payload: bytes) -> tuple[Any, ...]:
        """Full DDS payload (header + XCDR1 LE body) -> flat tuple. Raises :class:`LayoutError`."""
        if len(payload) < 4 or payload[:2] != CDR_HEADER_LE[:2]:
            raise LayoutError(f"{self.type_name}: not an XCDR1 little-endian payload (header {payload[:4].hex()})")
        body = len(payload) - 4
        # the writer pads the serialized sample to a multiple of 4 bytes
        if not self.cdr_size <= body <= self.cdr_size + 3:
            raise LayoutError(f"{self.type_name}: body of {body} bytes, expected {self.cdr_size}")
        return self.cdr_struct.unpack_from(payload, 4)

    def pack_cdr(self, flat: typing.Sequence[Any]) -> bytes:
        """Flat tuple -> full DDS payload (header + body, padded to 4 bytes)."""
        body = self.cdr_struct.pack(*flat)
        return CDR_HEADER_LE + body + bytes(-len(body) % 4)

    def pack_c(self, flat: typing.Sequence[Any]) -> bytes:
        """Flat tuple -> the packed little-endian C struct."""
        return self.c_struct.pack(*flat)

    def unpack_c(self, raw: bytes) -> tuple[Any, ...]:
        if len(raw) != self.c_size:
            raise LayoutError(f"{self.type_name}: {len(raw)} bytes, expected {self.c_size}")
        return self.c_struct.unpack(raw)


def _prim_name(tp: Any) -> str | None:
    if typing.get_origin(tp) is typing.Annotated:
        args = typing.get_args(tp)
        if isinstance(args[1], str) and args[1] in _PRIMS:
            return args[1]
    return None


def _members(cls: type) -> Iterator[tuple[str, int, Any, bool]]:
    """(name, count, element type) of each member of an IDL struct, in declaration order."""
    for name, tp in typing.get_type_hints(cls, include_extras=True).items():
        if name.startswith("_"):
            continue
        count, elem, is_array = 1, tp, False
        if typing.get_origin(tp) is typing.Annotated and isinstance(typing.get_args(tp)[1], idl_types.array):
            arr = typing.get_args(tp)[1]
            count, elem, is_array = arr.length, arr.subtype, True
        if _prim_name(elem) is None and not (isinstance(elem, type) and hasattr(elem, "__idl_typename__")):
            raise TypeError(f"{cls.__name__}.{name}: unsupported IDL member type {tp!r}")
        yield name, count, elem, is_array


@cache
def _c_align(cls: type) -> int:
    """Alignment of a struct in C: that of its most aligned member."""
    best = 1
    for _, _, elem, _ in _members(cls):
        prim = _prim_name(elem)
        best = max(best, _PRIMS[prim][1] if prim else _c_align(elem))
    return best


def _walk(cls: type, prefix: str, c_off: int, leaves: list[Leaf], cdr: list[tuple[str, int, int]]) -> int:
    """Append the leaves of struct ``cls`` placed at C offset ``c_off``; return its C size."""
    start = c_off
    for name, count, elem, is_array in _members(cls):
        path = prefix + name
        prim = _prim_name(elem)
        if prim is not None:
            code, size = _PRIMS[prim]
            c_off += -c_off % size
            leaves.append(Leaf(path, code, count, c_off))
            cdr.append((code, size, count))
            c_off += size * count
            continue
        for i in range(count):
            c_off += -c_off % _c_align(elem)
            c_off += _walk(elem, f"{path}[{i}]." if is_array else f"{path}.", c_off, leaves, cdr)
    size = c_off - start
    return size + (-size % _c_align(cls))


def _fmt(code: str, count: int) -> str:
    if code == "B" and count > 1:
        return f"{count}s"
    return f"{count}{code}" if count > 1 else code


@cache
def layout_of(cls: type) -> Layout:
    """The C and XCDR1 layouts of one final IDL struct class."""
    leaves: list[Leaf] = []
    cdr: list[tuple[str, int, int]] = []
    c_size = _walk(cls, "", 0, leaves, cdr)
    c_fmt, pos = ["<"], 0
    for leaf in leaves:
        if leaf.c_offset > pos:
            c_fmt.append(f"{leaf.c_offset - pos}x")
        f = _fmt(leaf.code, leaf.count)
        c_fmt.append(f)
        pos = leaf.c_offset + struct.calcsize("<" + f)
    if c_size > pos:
        c_fmt.append(f"{c_size - pos}x")
    cdr_fmt, pos = ["<"], 0
    for code, size, count in cdr:
        pad = -pos % size
        if pad:
            cdr_fmt.append(f"{pad}x")
            pos += pad
        cdr_fmt.append(_fmt(code, count))
        pos += size * count
    index, k = {}, 0
    for leaf in leaves:
        index[leaf.path] = k
        k += 1 if (leaf.code == "B" and leaf.count > 1) else leaf.count
    return Layout(
        type_name="unitree_go::msg::dds_::" + cls.__name__,
        leaves=tuple(leaves),
        c_struct=struct.Struct("".join(c_fmt)),
        cdr_struct=struct.Struct("".join(cdr_fmt)),
        index=index,
    )
