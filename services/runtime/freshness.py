"""Admission of received messages: the receiver's clock decides, the sender's stamp cannot help.

A message's ``header.stamp_ns`` is what its sender claims. Freshness that trusts it alone
is defeated by one message stamped far in the future (it stays "fresh" forever), and a
replayed or zero-stamped copy of an old command looks like a new one. So every input of the
runtime admits a message only through :class:`Admission`, which knows the receiver's own
stack time at arrival (:class:`ArrivalClock`), and keeps the sources' histories
(:class:`SourceHistory`):

* **future**: a stamp more than the tolerance ahead of the receiver's stack time at arrival
  is rejected. In real time the tolerance is ``future_tolerance_ms`` (50 ms: the receiver's
  stack time is known from the master's ticks, off by the clock's one-way latency and the
  handling jitter, a few ms on a LAN) plus, on the sim's clock, the receiver's period (see
  :class:`ArrivalClock`). In lockstep a message is legitimately ahead: it is stamped with its
  sender's deadline and arrives before the receiver reaches that tick (up to the sender's
  deadline plus the receiver's period: 200 ms with the 10 Hz services, 2 s with 1 Hz ones);
  there the bound is ``lockstep_lead_ms`` (2 s of stack time), and a message within it
  stays invisible until its stamp anyway.
* **backwards**: a stamp older than the newest accepted from the same source on the topic.
* **replay**: the same stamp as the newest accepted from that source and a ``seq`` not
  greater (a duplicate or a replayed copy).
* **restart**: a ``seq`` that drops while the stamp moves strictly forward is the source's new
  session (a restarted service counts from 0 again): accepted and counted. A replayed message
  cannot pass this way, its stamp is old; a message with a new stamp is a forgery, which only
  the bus's authentication keeps out.

Then freshness: a message's age is measured from ``min(stamp, arrival)``, the earlier of what
the sender claims and when the receiver actually got it, so a stamp can make a message older,
never fresher. In lockstep "arrival" is the tick at which the message becomes visible (logical
execution time: the barrier guarantees it was received by then), which is never before its
stamp: ages there are exactly ``now - stamp`` and lockstep runs stay a pure function of their
inputs.
"""

from __future__ import annotations

import time
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

__all__ = ["ArrivalClock", "SourceHistory", "Admission", "Rejection", "ClockKind", "MAX_SOURCES"]

ClockKind = Literal["lockstep", "paced", "wall"]
MAX_SOURCES = 256  # sources remembered per topic; the least recently heard is forgotten first


class ArrivalClock:
    """The receiver's stack time when a message arrives.

    * ``lockstep``: the newest tick the receiver knows (its release, or a clock it received);
      0 before any.
    * ``paced`` (real time on the sim's stack clock: the clock master with ``--realtime`` and
      its followers): the stack clock runs with the wall clock, so stack time = monotonic time -
      offset. Every tick the receiver learns gives one sample of the offset, late by however
      long the tick took to reach the receiver and to be handled (the receive thread waits for
      the GIL while the service computes); none is early, so the smallest sample is the best
      estimate. A tick handled late therefore cannot make the messages handled after it in
      the same burst look ahead of their time. Never below the newest known tick. A master
      catching up after a lag runs the stack clock faster than the wall for a while; a
      follower hears only its own rate's ticks, so between two of them honest stamps may run
      up to one of its periods ahead of the estimate: the node adds its period to the
      tolerance. ``None`` until the first tick.
    * ``wall`` (hardware): the wall clock, which is the stack clock there.
    """

    def __init__(
        self,
        kind: ClockKind,
        wall_ns: Callable[[], int] = time.time_ns,
        mono_ns: Callable[[], int] = time.monotonic_ns,
    ) -> None:
        self.kind = kind
        self._wall_ns = wall_ns
        self._mono_ns = mono_ns
        self._latest: int | None = None  # the newest known tick [ns of stack time]
        self._offset: int | None = None  # paced: the smallest (monotonic - stack time) seen [ns]

    def on_tick(self, t_ns: int) -> None:
        """A stack time became known (a clock arrived, a release began)."""
        if self._latest is None or t_ns > self._latest:
            self._latest = t_ns
        if self.kind == "paced":
            off = self._mono_ns() - t_ns
            if self._offset is None or off < self._offset:
                self._offset = off

    def now(self) -> int | None:
        """The receiver's stack time now [ns], or None while it is not known yet."""
        if self.kind == "wall":
            return self._wall_ns()
        if self._latest is None:
            return 0 if self.kind == "lockstep" else None
        if self.kind == "lockstep" or self._offset is None:
            return self._latest
        return max(self._latest, self._mono_ns() - self._offset)


@dataclass(frozen=True)
class Rejection:
    """Why a message was not admitted: ``kind`` is future | backwards | replay."""

    kind: str
    why: str


class SourceHistory:
    """The newest accepted (stamp, seq) of each source on one topic, and the counts of rejections."""

    def __init__(self, max_sources: int = MAX_SOURCES) -> None:
        self._last: OrderedDict[str, tuple[int, int]] = OrderedDict()
        self.max_sources = max_sources
        self.rejected = {"future": 0, "backwards": 0, "replay": 0}
        self.restarts = 0

    def check(self, source: str, stamp_ns: int, seq: int) -> Rejection | None:
        """Backwards / replay against the source's newest accepted message; None if it may pass."""
        last = self._last.get(source)
        if last is None:
            return None
        last_stamp, last_seq = last
        if stamp_ns < last_stamp:
            return Rejection(
                "backwards",
                f"stamp {stamp_ns} ns from {source!r} is {(last_stamp - stamp_ns) / 1e6:.3f} ms before "
                f"its previous message's ({last_stamp} ns)",
            )
        if stamp_ns == last_stamp and seq <= last_seq:
            return Rejection(
                "replay",
                f"seq {seq} from {source!r} at stamp {stamp_ns} ns does not follow its previous seq {last_seq} "
                "(a duplicate or a replay)",
            )
        return None

    def accept(self, source: str, stamp_ns: int, seq: int) -> bool:
        """Record an admitted message; True if it starts a new session of the source (seq dropped)."""
        last = self._last.pop(source, None)
        self._last[source] = (stamp_ns, seq)
        while len(self._last) > self.max_sources:
            self._last.popitem(last=False)
        restarted = last is not None and seq <= last[1]
        if restarted:
            self.restarts += 1
        return restarted


class Admission:
    """The rules every input applies to a decoded message at arrival (see the module docstring)."""

    def __init__(self, clock: ArrivalClock, tolerance_ms: float) -> None:
        self.clock = clock
        self.tolerance_ns = int(round(tolerance_ms * 1e6))
        self.history = SourceHistory()

    @property
    def lockstep(self) -> bool:
        return self.clock.kind == "lockstep"

    def admit(self, source: str, stamp_ns: int, seq: int, arrival_ns: int) -> Rejection | None:
        """Check one message that arrived at the receiver's stack time ``arrival_ns``.

        None: admitted (and recorded in the source's history); else the rejection, counted.
        The future check comes first, so a rejected future stamp never poisons the history.
        """
        rej: Rejection | None = None
        if stamp_ns - arrival_ns > self.tolerance_ns:
            rej = Rejection(
                "future",
                f"stamp {stamp_ns} ns from {source!r} is {(stamp_ns - arrival_ns) / 1e6:.3f} ms ahead of the "
                f"receiver's stack time {arrival_ns} ns at arrival (tolerance {self.tolerance_ns / 1e6:g} ms)",
            )
        else:
            rej = self.history.check(source, stamp_ns, seq)
        if rej is not None:
            self.history.rejected[rej.kind] += 1
            return rej
        self.history.accept(source, stamp_ns, seq)
        return None

    def effective_ns(self, stamp_ns: int, arrival_ns: int | None) -> int:
        """The time a message's age counts from: the earlier of stamp and arrival (lockstep: the stamp)."""
        if arrival_ns is None or self.lockstep:
            return stamp_ns
        return min(stamp_ns, arrival_ns)

    def counters(self) -> dict[str, int]:
        """Rejections by kind and the sources' restarts (for health)."""
        return {**self.history.rejected, "restarts": self.history.restarts}
