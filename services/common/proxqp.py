"""proxsuite's ProxQP from its baseline (SSE2) build, so a QP's answer is a function of the QP alone.

proxsuite ships three builds of its Python module and picks the widest the CPU has (AVX-512,
AVX2, baseline). The vectorised builds give answers that differ in the last bits with the
alignment of the solver's own work memory, which follows the heap's history: measured on the
WBC's QP (42 variables), the AVX-512 and AVX2 builds each gave two different solutions over 16
processes that only allocated other memory first; the baseline build gave one, every time
(glibc's malloc aligns to 16 bytes, the width of its vectors). A lockstep run must be a pure
function of scenario and seed, on any x86 machine, so the stack loads the baseline build; it
is also the fastest on these small dense QPs (cold init + solve of the WBC QP: 158 us baseline,
311 us AVX2, 424 us AVX-512, same machine, same run).

Import ``proxqp`` from here, never ``import proxsuite``: nanobind aborts a process that loads
two of the builds. If proxsuite was already imported (by other code in the process), that
build is used and a warning says so.
"""

from __future__ import annotations

import importlib.machinery
import importlib.util
import logging
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

__all__ = ["proxqp", "BUILD"]

_BASELINE = "proxsuite_pywrap"


def _load() -> tuple[ModuleType, str]:
    if "proxsuite" in sys.modules:
        mod = sys.modules["proxsuite"]
        logging.getLogger(__name__).warning(
            "proxsuite was imported before services.common.proxqp: using its vectorised build, whose "
            "last bits depend on memory alignment (lockstep runs may not repeat to the bit)"
        )
        return mod, "proxsuite (as imported)"
    if _BASELINE in sys.modules:
        return sys.modules[_BASELINE], _BASELINE
    spec = importlib.util.find_spec("proxsuite")
    if spec is None or spec.origin is None:
        raise ImportError("proxsuite is not installed (pip install proxsuite)")
    folder = Path(spec.origin).parent
    for suffix in importlib.machinery.EXTENSION_SUFFIXES:
        path = folder / f"{_BASELINE}{suffix}"
        if path.is_file():
            mspec = importlib.util.spec_from_file_location(_BASELINE, path)
            assert mspec is not None and mspec.loader is not None
            mod = importlib.util.module_from_spec(mspec)
            sys.modules[_BASELINE] = mod
            mspec.loader.exec_module(mod)
            return mod, _BASELINE
    raise ImportError(f"proxsuite's baseline build {_BASELINE} not found in {folder}")


_module, BUILD = _load()
proxqp: Any = _module.proxqp  # untyped extension module
