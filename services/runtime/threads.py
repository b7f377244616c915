"""Pin the numerical libraries to one thread (the control loops are single-threaded by design).

Multi-threaded OpenBLAS on small matrices costs more than it saves and makes two
controllers on two shared cores fight; ``single_thread_blas()`` sets it to one thread even
when numpy is already imported (via numpy's bundled OpenBLAS entry point).
"""

from __future__ import annotations

import ctypes
import glob
import os

__all__ = ["single_thread_blas", "pin_to_core"]


def single_thread_blas() -> bool:
    """Set OpenBLAS to one thread; returns True if the library was found."""
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    import numpy as np

    libs = glob.glob(os.path.join(os.path.dirname(np.__file__), os.pardir, "numpy.libs", "libscipy_openblas*.so"))
    for path in libs:
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for name in ("scipy_openblas_set_num_threads64_", "scipy_openblas_set_num_threads", "openblas_set_num_threads"):
            fn = getattr(lib, name, None)
            if fn is not None:
                fn(ctypes.c_int(1))
                return True
    return False


def pin_to_core(core: int | None = None) -> int | None:
    """Restrict this process to one CPU (default: the last allowed one); returns it, or None if unsupported."""
    try:
        allowed = sorted(os.sched_getaffinity(0))
        c = allowed[-1] if core is None else core
        os.sched_setaffinity(0, {c})
        return c
    except (AttributeError, OSError):
        return None
