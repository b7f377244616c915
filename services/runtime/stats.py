"""Rolling statistics for health: compute time percentiles, achieved rate and release jitter.

Release jitter is measured locally, without a shared reference: the wall-clock interval
between two consecutive releases minus the stack time between their ticks (|dt_wall - dt_stack|).
In lockstep it measures the barrier's pace, not a defect; in real time it is the jitter.
"""

from __future__ import annotations

import threading
from collections import deque

import numpy as np

__all__ = ["RollingStats"]


class RollingStats:
    """Thread-safe ring of the last ``n`` compute times [ms] and release stamps [ns]."""

    def __init__(self, n: int = 2000) -> None:
        self._compute: deque[float] = deque(maxlen=n)
        self._stamps: deque[int] = deque(maxlen=n)
        self._lock = threading.Lock()
        self.releases = 0
        self.max_ms = 0.0
        self._jitter: deque[float] = deque(maxlen=n)
        self.jitter_max_ms = 0.0
        self._last_start: tuple[int, int] | None = None  # (stack time [ns], wall start [ns]) of the last release

    def add_start(self, stamp_ns: int, wall_ns: int) -> None:
        """A release of stack time ``stamp_ns`` started at ``wall_ns`` (monotonic): one jitter sample."""
        last = self._last_start
        self._last_start = (stamp_ns, wall_ns)
        if last is None or stamp_ns <= last[0]:
            return
        j = abs((wall_ns - last[1]) - (stamp_ns - last[0])) / 1e6
        with self._lock:
            self._jitter.append(j)
            if j > self.jitter_max_ms:
                self.jitter_max_ms = j

    def jitter_summary(self) -> tuple[float, float, float]:
        """(p50 ms, p99 ms over the ring, max ms since start) of the release jitter; zeros before two releases."""
        with self._lock:
            j = np.asarray(self._jitter, dtype=float)
        if j.size == 0:
            return 0.0, 0.0, 0.0
        p50, p99 = np.percentile(j, [50, 99])
        return float(p50), float(p99), float(self.jitter_max_ms)

    def add(self, stamp_ns: int, compute_ms: float) -> None:
        with self._lock:
            self._compute.append(compute_ms)
            self._stamps.append(stamp_ns)
            self.releases += 1
            if compute_ms > self.max_ms:
                self.max_ms = compute_ms

    def summary(self, window_ns: int = 2_000_000_000) -> tuple[float, float, float, float]:
        """(p50 ms, p99 ms, max ms since start, achieved rate Hz over the last window of stack time)."""
        with self._lock:
            c = np.asarray(self._compute, dtype=float)
            s = np.asarray(self._stamps, dtype=np.int64)
        if c.size == 0:
            return 0.0, 0.0, 0.0, 0.0
        p50, p99 = np.percentile(c, [50, 99])
        rate = 0.0
        if s.size >= 2:
            recent = s[s >= s[-1] - window_ns]
            if recent.size >= 2 and recent[-1] > recent[0]:
                rate = (recent.size - 1) * 1e9 / float(recent[-1] - recent[0])
        return float(p50), float(p99), float(self.max_ms), rate
