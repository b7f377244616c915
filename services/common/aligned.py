"""Arrays on a fixed memory alignment, so a numerical library's answer does not depend on where they lie.

proxsuite (through Eigen) works on the caller's numpy memory in place, and Eigen's vectorised
kernels peel a different number of leading elements depending on the address of the data:
the same QP at two addresses 8 bytes apart gives answers that differ in the last bits
(measured: up to 6e-14 in the WBC's solution). A lockstep run must be a pure function of
scenario and seed, not of the allocator's history, so every array handed to such a library
is first copied onto a 64-byte boundary (a cache line, and the widest vector register).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

__all__ = ["ALIGNMENT", "AlignedPool", "aligned", "is_aligned"]

ALIGNMENT = 64  # [bytes]


def aligned(a: npt.ArrayLike, alignment: int = ALIGNMENT, order: str = "F") -> npt.NDArray[np.float64]:
    """A contiguous float64 copy of ``a`` (column-major by default, Eigen's own layout, so a binding
    maps it instead of copying it to memory of its own) whose first element lies on an
    ``alignment``-byte boundary."""
    src = np.asarray(a, dtype=np.float64)
    pad = alignment // src.itemsize
    buf = np.empty(src.size + pad, dtype=np.float64)
    off = (-buf.ctypes.data % alignment) // src.itemsize
    out: npt.NDArray[np.float64] = buf[off : off + src.size].reshape(src.shape, order=order)  # type: ignore[call-overload]
    out[...] = src
    return out


def is_aligned(a: npt.NDArray[np.float64], alignment: int = ALIGNMENT) -> bool:
    """Whether ``a``'s data starts on an ``alignment``-byte boundary."""
    return a.ctypes.data % alignment == 0


class AlignedPool:
    """Aligned buffers kept for reuse, one per (slot, shape): :meth:`take` copies into the buffer
    instead of allocating one per call (a 500 Hz loop hands proxsuite nine arrays a tick).

    For a library that copies what it is given (proxsuite's dense ``init`` and ``update`` do):
    the next :meth:`take` of the same slot and shape overwrites the buffer.
    """

    def __init__(self, alignment: int = ALIGNMENT) -> None:
        self.alignment = alignment
        self._bufs: dict[tuple[int, tuple[int, ...]], npt.NDArray[np.float64]] = {}

    def take(self, slot: int, a: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """``a`` copied into the aligned buffer of ``slot`` for its shape (made on first use)."""
        src = np.asarray(a, dtype=np.float64)
        key = (slot, src.shape)
        out = self._bufs.get(key)
        if out is None:
            out = self._bufs[key] = aligned(src, self.alignment)
        else:
            out[...] = src
        return out
