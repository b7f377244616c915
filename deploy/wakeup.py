"""The CPUs' wake-up latency in wall-clock runs: a PM QoS request on ``/dev/cpu_dma_latency``.

An idle CPU sleeps in the deepest idle state the kernel's governor allows. On a virtual machine
that state is a halt the hypervisor serves by descheduling the vCPU, and waking it again takes a
millisecond or more: every hop of the 500 Hz loop (a state out, through the router, into the wbc,
its command back) can wait that long for a CPU to wake. Measured on the 2-core development VM
(cpuidle driver ``haltpoll``, guest halt polling off), one-way latency of a 600-byte Zenoh
message at 500 Hz through the router, median / p99: 1.9 / 17 ms as the machine came while the host
was busy (0.45 / 1-2.5 ms when it was quieter); 0.37 / 0.72 ms with the request below held
(docs/realtime.md; ``tandem bench transport --cpu-latency hold|off`` measures it).

The request is the kernel's own interface (``Documentation/power/pm_qos_interface.rst``): a
process writes the largest wake-up latency it accepts, in us, to ``/dev/cpu_dma_latency`` and
keeps the file open; the governor then picks only idle states that wake within it (0: polling).
Closing the file, or the process ending, withdraws the request, so a killed launcher leaves
nothing behind. ``cyclictest`` and tuned's latency-performance profile do the same. The cost is
that idle CPUs poll instead of sleeping (power, and on a VM the host's CPU); the process CPU
figures of the stack are unchanged.

Writing the file needs root (or write access to it): otherwise nothing is held and the launcher
says so.
"""

from __future__ import annotations

import os
import struct
from dataclasses import dataclass

__all__ = ["WakeupRequest", "hold_wakeup_latency", "PM_QOS_DEVICE"]

PM_QOS_DEVICE = "/dev/cpu_dma_latency"


@dataclass
class WakeupRequest:
    """A held PM QoS request (``fd`` open) or why none is held; :meth:`release` withdraws it."""

    fd: int | None
    message: str
    max_us: int = 0

    @property
    def granted(self) -> bool:
        """The kernel took the request (still true after :meth:`release`)."""
        return self._granted

    @property
    def held(self) -> bool:
        """The request is in force now."""
        return self.fd is not None

    def __post_init__(self) -> None:
        self._granted = self.fd is not None

    def release(self) -> None:
        if self.fd is not None:
            try:
                os.close(self.fd)
            finally:
                self.fd = None


def hold_wakeup_latency(max_us: int = 0, device: str = PM_QOS_DEVICE) -> WakeupRequest:
    """Ask the kernel to keep every CPU's wake-up latency at or below ``max_us`` [us] while held."""
    if max_us < 0:
        raise ValueError(f"max_us: the wake-up latency must be 0 us or more, got {max_us}")
    try:
        fd = os.open(device, os.O_RDWR)
    except FileNotFoundError:
        return WakeupRequest(None, f"CPU wake-up latency: not held ({device} does not exist on this system)", max_us)
    except PermissionError:
        return WakeupRequest(
            None,
            f"CPU wake-up latency: not held (writing {device} needs root or write access to it); idle CPUs may "
            "take a millisecond or more to wake, on a virtual machine especially",
            max_us,
        )
    except OSError as exc:
        return WakeupRequest(None, f"CPU wake-up latency: not held ({device}: {exc.strerror or exc})", max_us)
    try:
        os.write(fd, struct.pack("<i", max_us))
        got = os.read(fd, 4)
        now_us = struct.unpack("<i", got)[0] if len(got) == 4 else None
    except OSError as exc:
        os.close(fd)
        return WakeupRequest(None, f"CPU wake-up latency: not held ({device}: {exc.strerror or exc})", max_us)
    said = f"held at {max_us} us" + ("" if now_us is None else f" (the kernel's aggregate request now {now_us} us)")
    return WakeupRequest(fd, f"CPU wake-up latency: {said}, idle CPUs poll until the run ends ({device})", max_us)
