"""The 500 Hz hop as the bridge sees it: its ``go2/low_state`` of tick k out, the ``go2/low_cmd``
stamped k back in (real time: a follower stamps its outputs with its release tick, the tick
of the state it read). Measured in the bridge's own process on the monotonic clock, so a
monitor that is itself starved of CPU cannot distort it. In lockstep a command is stamped with
its deadline, the next tick, and never matches: nothing is measured there."""

from __future__ import annotations

import threading
import time
from typing import Any

import numpy as np

__all__ = ["HopMeter"]

RING = 1024  # ticks remembered (about 2 s at 500 Hz)
SAMPLES = 32768  # hops kept for the percentiles (about 65 s at 500 Hz)


class HopMeter:
    """State publication times by tick, command arrival times, the hop's percentiles [ms]."""

    def __init__(self, now_ns: Any = time.monotonic_ns) -> None:
        self._now_ns = now_ns
        self._stamp = np.full(RING, -1, dtype=np.int64)  # stack time of the state in each slot [ns]
        self._sent = np.zeros(RING, dtype=np.int64)  # when it went out [ns, monotonic]
        self._period_ns = 0
        self._hops = np.zeros(SAMPLES)
        self._n = 0
        self.max_ms = 0.0
        self._lock = threading.Lock()

    def on_state(self, t_ns: int) -> None:
        """The state of stack time ``t_ns`` goes out now (the release loop)."""
        i = (t_ns // 1_000_000) % RING
        self._stamp[i] = t_ns
        self._sent[i] = self._now_ns()

    def on_command(self, msg: Any, arrival_ns: int) -> None:
        """An admitted command arrived at ``arrival_ns`` (Zenoh's thread or the release loop)."""
        s = msg.header.stamp_ns
        i = (s // 1_000_000) % RING
        if self._stamp[i] != s:
            return
        hop_ms = (arrival_ns - int(self._sent[i])) / 1e6
        with self._lock:
            self._hops[self._n % SAMPLES] = hop_ms
            self._n += 1
            self.max_ms = max(self.max_ms, hop_ms)

    def summary(self) -> dict[str, float | int | None]:
        """n (since start), p50 and p99 (the last SAMPLES), max (since start) [ms]; None before the first."""
        with self._lock:
            n = self._n
            h = self._hops[: min(n, SAMPLES)].copy()
        if n == 0:
            return {"n": 0, "p50": None, "p99": None, "max": None}
        p50, p99 = np.percentile(h, [50, 99])
        return {"n": n, "p50": round(float(p50), 4), "p99": round(float(p99), 4), "max": round(self.max_ms, 4)}
