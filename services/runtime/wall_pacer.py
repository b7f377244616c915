"""Pacing on the wall clock: the hardware release loop, and the real-time clock master's ticks.

* :class:`WallPacer` (``--clock wall``, the robot): a node releases itself at its schedule's
  ticks of the wall clock (``time.time_ns``, so that every process of a LAN agrees on the
  tick numbers). A release that overruns its deadline is a miss; releases whose time passed
  while the node was busy are skipped and counted as misses (:func:`next_release`).
* :class:`TickPacer` (the clock master with ``--realtime``): tick k goes out at
  ``start + k * period`` of the monotonic clock. A tick more than a period late is a miss;
  consecutive late ticks are one *late episode*; the largest lag is kept.

Both take their clocks as arguments, so the arithmetic is testable without waiting.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

from .health import HealthCounters
from .schedule import Release, Schedule

__all__ = ["WallPacer", "TickPacer", "next_release", "overran"]


def overran(sched: Schedule, n: int, compute_ms: float) -> bool:
    """Release n took longer than the time from its release to its deadline."""
    return compute_ms > (sched.deadline_of(n) - sched.release_tick(n)) * sched.period_ns / 1e6


def next_release(sched: Schedule, n: int, now_tick: int) -> int:
    """The release after n, skipping those whose tick has already passed at ``now_tick``."""
    if sched.release_tick(n + 1) <= now_tick:
        return sched.index_at_or_after(now_tick + 1)
    return n + 1


class WallPacer:
    """The release loop of a node on the wall clock."""

    def __init__(
        self,
        sched: Schedule,
        release: Release,
        counters: HealthCounters,
        stop: threading.Event,
        now_ns: Callable[[], int] = time.time_ns,
        sleep: Callable[[float], bool] | None = None,
    ) -> None:
        """``now_ns`` is the wall clock [ns]; ``sleep(s)`` waits s seconds, True if stopped (default: on ``stop``)."""
        self.schedule = sched
        self._release = release
        self._counters = counters
        self._stop = stop
        self._now_ns = now_ns
        self._sleep = stop.wait if sleep is None else sleep

    def run(self) -> None:
        sched = self.schedule
        base_tick = self._now_ns() // sched.period_ns
        n = sched.index_at_or_after(0)
        while not self._stop.is_set():
            k_rel = sched.release_tick(n)
            wait = ((base_tick + k_rel) * sched.period_ns - self._now_ns()) / 1e9
            if wait > 0 and self._sleep(wait):
                break
            deadline = sched.deadline_of(n)
            dt_ms = self._release(base_tick + k_rel, sched.period_ns, False, base_tick + deadline)
            if overran(sched, n, dt_ms):
                self._counters.deadline_misses += 1
            lateness_ms = (self._now_ns() - (base_tick + deadline) * sched.period_ns) / 1e6
            if lateness_ms > 0:  # finished after its deadline's wall time (late start included)
                self._counters.count_late(lateness_ms)
            n_next = next_release(sched, n, self._now_ns() // sched.period_ns - base_tick)
            self._counters.deadline_misses += max(0, n_next - n - 1)
            n = n_next


class TickPacer:
    """The real-time clock master's pacing: tick k at ``start + k * period`` [ns, monotonic]."""

    def __init__(
        self,
        period_ns: int,
        counters: HealthCounters,
        sleep: Callable[[float], object],
        now_ns: Callable[[], int] = time.monotonic_ns,
    ) -> None:
        self.period_ns = period_ns
        self._counters = counters
        self._sleep = sleep
        self._now_ns = now_ns
        self._start_ns = now_ns()
        self._late = False

    def wait_for(self, tick: int) -> None:
        """Sleep until tick's wall time; if it has passed, the tick is late (counted, the worst kept); more than
        a period past, a miss too."""
        wait = (self._start_ns + tick * self.period_ns - self._now_ns()) / 1e9
        if wait > 0:
            self._sleep(wait)
            self._late = False
            return
        if tick > 0 and wait < 0:  # the previous tick's work (step, clock, advance) ran past this tick's wall time
            self._counters.count_late(-wait * 1e3)
        if wait < -self.period_ns / 1e9:
            c = self._counters
            c.deadline_misses += 1
            if not self._late:
                c.late_episodes += 1
            self._late = True
            c.lag_max_ms = max(c.lag_max_ms, -wait * 1e3)
