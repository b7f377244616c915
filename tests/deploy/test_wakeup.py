"""The CPUs' wake-up latency request (PM QoS) that wall-clock runs hold, against the real kernel."""

from __future__ import annotations

import os
import struct
import subprocess
import sys

import pytest

from deploy.wakeup import PM_QOS_DEVICE, hold_wakeup_latency


def _aggregate_us() -> int:
    """The kernel's current aggregate CPU latency request, read from a fresh descriptor [us]."""
    fd = os.open(PM_QOS_DEVICE, os.O_RDONLY)
    try:
        return int(struct.unpack("<i", os.read(fd, 4))[0])
    finally:
        os.close(fd)


def _writable() -> bool:
    return os.path.exists(PM_QOS_DEVICE) and os.access(PM_QOS_DEVICE, os.W_OK)


@pytest.mark.skipif(not _writable(), reason=f"{PM_QOS_DEVICE} is absent or not writable here")
def test_the_request_holds_while_open_and_goes_with_the_descriptor():
    before = _aggregate_us()
    req = hold_wakeup_latency(0)
    try:
        assert req.held and "held at 0 us" in req.message
        assert _aggregate_us() == 0
    finally:
        req.release()
    assert req.granted and not req.held  # what was granted is still known: the run's summary says it
    assert _aggregate_us() == before


@pytest.mark.skipif(not _writable(), reason=f"{PM_QOS_DEVICE} is absent or not writable here")
def test_a_killed_holder_leaves_no_request_behind():
    before = _aggregate_us()
    code = "from deploy.wakeup import hold_wakeup_latency; import os, signal; r = hold_wakeup_latency(0); " \
        "print('held' if r.held else r.message, flush=True); os.kill(os.getpid(), signal.SIGKILL)"  # fmt: skip
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert p.stdout.strip() == "held" and p.returncode == -9
    assert _aggregate_us() == before


def test_no_device_is_said_not_held(tmp_path):
    req = hold_wakeup_latency(0, str(tmp_path / "no_such_device"))
    assert not req.held and not req.granted
    assert "not held" in req.message and "no_such_device" in req.message
    req.release()  # nothing to withdraw: no error


def test_a_negative_latency_is_refused():
    with pytest.raises(ValueError, match="-5"):
        hold_wakeup_latency(-5)
