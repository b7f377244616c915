"""Unitree's Python SDK (``unitree_sdk2py`` of the ``unitree-sdk2`` 1.0.1 wheel), loaded as it ships.

Runs inside the Python 3.10 environment that :mod:`sdk_venv` makes (cyclonedds 0.10.2), never
inside the project's. Two pieces of the wheel are missing, and this module says what stands in:

* ``unitree_sdk2py/__init__.py`` imports a ``b2`` subpackage the wheel does not contain, so
  ``import unitree_sdk2py`` fails. The package is registered here without running that file;
  every submodule (``core``, ``idl``, ``rpc``, ``utils``, ``go2``) is then imported from the
  wheel unchanged.
* ``unitree_sdk2py.utils.crc.CRC`` loads ``utils/lib/crc_amd64.so`` on Linux, which the wheel
  does not ship. :func:`sdk_crc` builds the SDK's own ``CRC`` with its platform test answering
  "not Linux", so it uses the SDK's pure-Python ``_crc_py`` over the SDK's own packing of the
  message (``__PackLowCmd`` / ``__PackLowState``): the CRC is the SDK's code throughout.
"""

from __future__ import annotations

import importlib.util
import platform
import sys
import types
from typing import Any

__all__ = ["load_sdk", "sdk_crc", "cyclonedds_version"]


def load_sdk() -> None:
    """Make ``unitree_sdk2py.*`` importable although the wheel's package ``__init__`` is broken."""
    if "unitree_sdk2py" in sys.modules:
        return
    spec = importlib.util.find_spec("unitree_sdk2py")
    if spec is None or not spec.submodule_search_locations:
        raise SystemExit("unitree_sdk2py is not installed in this interpreter (" + sys.executable + ")")
    pkg = types.ModuleType("unitree_sdk2py")
    pkg.__path__ = list(spec.submodule_search_locations)
    pkg.__file__ = spec.origin
    sys.modules["unitree_sdk2py"] = pkg


def sdk_crc() -> Any:
    """The SDK's ``CRC`` object computing with its pure-Python CRC (no compiled library in the wheel)."""
    load_sdk()
    import unitree_sdk2py.utils.crc as crc_mod

    crc_mod.platform = types.SimpleNamespace(system=lambda: "no-compiled-crc", machine=platform.machine)
    try:
        crc = crc_mod.CRC()
    finally:
        crc_mod.platform = platform
    assert crc.platform == "no-compiled-crc", "the SDK CRC singleton was built elsewhere with the compiled library"
    return crc


def cyclonedds_version() -> str:
    from importlib.metadata import version

    return version("cyclonedds")
