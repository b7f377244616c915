"""A follower of the stack clock: releases at the master's ``clock/hz/<rate>`` ticks.

The follower announces itself with ``lockstep/join`` (rate, deadline) until the first clock
arrives; the master then publishes ``clock/hz/<its rate>`` at its release ticks. A follower at
the master's own rate (the 500 Hz wbc) listens to ``clock`` itself, every tick.

* **lockstep** (``Clock.lockstep``): before the release at tick k the follower waits for the
  ``lockstep/done`` of every service in ``Clock.delivered`` (up to its ``delivered_ticks``):
  a done travels the same FIFO path as the data it announces, so once it is here the data
  are buffered, and the inputs read exactly what logical execution time makes visible at k.
  After ``step`` it announces its own done with its deadline tick.
* **real time** (``--realtime``, the master paced to the wall clock): no barrier; a follower
  that fell behind skips to the newest clock in its queue and counts the skipped releases as
  misses (:func:`catch_up`), and a release longer than its deadline is a miss too.

A clock with ``stop`` ends the loop (after the wait: every delivery of the last tick is in).
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections import OrderedDict
from collections.abc import Callable

import shared_msgs
from shared_msgs import Clock, Header, LockstepDone, LockstepJoin

from .barrier import LockstepBoard
from .health import HealthCounters
from .io import Put
from .schedule import Release, Schedule

__all__ = ["ClockFollower", "catch_up"]

JOIN_REPEAT_S = 0.2  # repeat the join this often until the first clock arrives [s]
POLL_S = 0.2  # re-check stop this often while no clock comes [s]
MAX_CLOCK_JUMP_NS = 60 * 10**9  # a clock more than this ahead of the previous one is forged [ns of stack time]


def catch_up(first: Clock, clocks: queue.SimpleQueue[Clock]) -> Clock:
    """The newest clock: ``first`` or the last one already waiting behind it in ``clocks``."""
    newest = first
    while True:
        try:
            newest = clocks.get_nowait()
        except queue.Empty:
            return newest


class ClockFollower:
    """The release loop of a node that follows the master's clock (lockstep or real time)."""

    def __init__(
        self,
        name: str,
        rate_hz: float,
        deadline_ms: float | None,
        tick_ns: int,
        release: Release,
        put_done: Put,
        put_join: Put,
        board: LockstepBoard,
        counters: HealthCounters,
        stop: threading.Event,
        log: logging.Logger,
        copies: list[str] | None = None,
        copies_arrived: Callable[[], bool] | None = None,
    ) -> None:
        """``put_done`` and ``put_join`` publish on ``lockstep/done`` and ``lockstep/join``; ``copies``:
        the master's streams this node reads as copies at its rate (the join asks for them);
        ``copies_arrived()``: whether they have come (until then the join is repeated)."""
        self.name = name
        self.rate_hz = rate_hz
        self.deadline_ms = deadline_ms
        # the period comes with the master's first clock; until then the join states the
        # deadline in ticks of the default period
        self.schedule = Schedule.make(rate_hz, tick_ns, deadline_ms)
        self._release = release
        self._put_done = put_done
        self._put_join = put_join
        self._board = board
        self._counters = counters
        self._stop = stop
        self._log = log
        self.copies = list(copies or [])
        self._copies_arrived = copies_arrived or (lambda: True)
        self.clocks: queue.SimpleQueue[Clock] = queue.SimpleQueue()  # C: no Condition built per wait
        self.got_clock = threading.Event()
        self._last_tick_ns: int | None = None  # stack time of the newest accepted clock [ns]
        # real time: when each queued clock arrived (monotonic [ns]), the origin of its release's deadline
        self._arrived: OrderedDict[int, int] = OrderedDict()
        self._arrived_lock = threading.Lock()

    def on_clock(self, c: Clock) -> None:
        """Subscriber of ``clock/hz/<rate>`` (Zenoh's receive thread): check and queue.

        A clock is the master's only if its stamp is its tick's stack time, its tick lies after the
        previous clock's (a replay or a zero stamp does not) and not absurdly far ahead of it (a
        stamp in the far future): anything else is counted as bad and never releases or stops us.
        """
        why = self._implausible(c)
        if why:
            self._counters.count_bad("clock", f"tick {c.tick}: {why}")
            return
        if len(c.delivered_ticks) != len(c.delivered):
            self._counters.count_bad(
                "clock",
                f"tick {c.tick}: {len(c.delivered)} delivered services but {len(c.delivered_ticks)} delivered ticks",
            )
            return
        self._last_tick_ns = c.tick * c.period_ns
        self.got_clock.set()
        if not c.lockstep:
            with self._arrived_lock:
                self._arrived[c.tick] = time.monotonic_ns()
        self.clocks.put(c)

    def _arrival_of(self, tick: int) -> int | None:
        """When the clock of ``tick`` arrived [ns, monotonic]; forgets it and every older one."""
        with self._arrived_lock:
            got = None
            while self._arrived:
                k, t = self._arrived.popitem(last=False)
                if k == tick:
                    got = t
                    break
                if k > tick:
                    self._arrived[k] = t
                    self._arrived.move_to_end(k, last=False)
                    break
            return got

    def _implausible(self, c: Clock) -> str:
        """Why ``c`` cannot be the master's next clock, or ""."""
        if c.period_ns <= 0 or c.tick < 0:
            return f"period {c.period_ns} ns, tick {c.tick}: not a clock"
        t = c.tick * c.period_ns
        if c.header.stamp_ns != t:
            return f"stamp {c.header.stamp_ns} ns is not the tick's stack time {t} ns"
        last = self._last_tick_ns
        if last is not None and t <= last:
            return f"stack time {t / 1e9:.3f} s is not after the previous clock's {last / 1e9:.3f} s (a replay?)"
        if last is not None and t - last > MAX_CLOCK_JUMP_NS:
            return f"stack time {t / 1e9:.3f} s jumps {(t - last) / 1e9:.0f} s ahead of the previous clock"
        return ""

    def join_loop(self) -> None:
        """Repeat the join until the first clock arrives (the master may start after us), and, if it
        asks for copies, until they come: a join put before Zenoh has matched the master's
        subscription is lost, and a follower whose rate's clock already runs would otherwise never
        repeat it (its copies would then never be sent)."""
        msg = LockstepJoin(
            header=Header(),
            service=self.name,
            rate_hz=self.rate_hz,
            deadline_ticks=self.schedule.deadline_ticks,
            copies=self.copies,
        )
        while not self._stop.is_set() and not (self.got_clock.is_set() and self._copies_arrived()):
            msg.header = Header(source=self.name)
            self._put_join(shared_msgs.encode(msg))
            if self.got_clock.is_set():
                self._stop.wait(JOIN_REPEAT_S)
            else:
                self.got_clock.wait(JOIN_REPEAT_S)

    def run(self) -> None:
        threading.Thread(target=self.join_loop, name=f"{self.name}-join", daemon=True).start()
        sched = self.schedule
        while not self._stop.is_set():
            try:
                c = self.clocks.get(timeout=POLL_S)
            except queue.Empty:
                continue
            if c.period_ns != sched.period_ns:
                sched = self.schedule = Schedule.make(self.rate_hz, c.period_ns, self.deadline_ms)
            if not c.lockstep:
                newest = catch_up(c, self.clocks)
                if newest.tick != c.tick:
                    self._counters.deadline_misses += len(sched.releases_in(c.tick, newest.tick))
                c = newest
            if c.lockstep:
                for svc, dtick in zip(c.delivered, c.delivered_ticks.tolist(), strict=True):
                    if svc != self.name:
                        self._board.wait_done(svc, dtick)
            if c.stop:
                break
            k = c.tick
            if not sched.is_release(k):
                continue
            n = sched.index_at_or_after(k)
            deadline = sched.deadline_of(n)
            arrived = None if c.lockstep else self._arrival_of(k)
            dt_ms = self._release(k, c.period_ns, c.lockstep, deadline)
            if c.lockstep:
                done = LockstepDone(
                    header=Header(stamp_ns=deadline * c.period_ns, source=self.name),
                    service=self.name,
                    release_tick=k,
                    deadline_tick=deadline,
                )
                self._put_done(shared_msgs.encode(done))
            else:
                budget_ms = (deadline - k) * c.period_ns / 1e6
                if dt_ms > budget_ms:
                    self._counters.deadline_misses += 1
                # late: finished after the deadline counted from the clock's arrival (queueing included)
                if arrived is not None:
                    lateness_ms = (time.monotonic_ns() - arrived) / 1e6 - budget_ms
                    if lateness_ms > 0:
                        self._counters.count_late(lateness_ms)
