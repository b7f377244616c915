"""The clock master's per-rate clocks, ``clock/hz/<rate>`` (no Zenoh).

A follower of rate r listens to ``clock/hz/<r>``, not to the 500 Hz ``clock``: the master
publishes it at r's release ticks only, so a 10 Hz service wakes 10 times a second (a Python
Zenoh callback costs about 0.1 ms of CPU). A follower at the master's own rate listens to
``clock`` itself. That clock's ``delivered`` lists every service
that delivered since r's previous release, each with the deadline tick of its newest outputs
(``delivered_ticks``), so that the follower's wait covers everything visible at the tick.

:class:`ClockGroups` keeps, for every joined rate, the next release tick and what its next
clock owes; :func:`clock_message` builds the messages.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from shared_msgs import Clock, Header, topics

from .schedule import Schedule

__all__ = ["RateGroup", "ClockGroups", "GroupClock", "clock_message"]


def clock_message(
    tick: int,
    period_ns: int,
    lockstep: bool,
    delivered: list[str],
    delivered_ticks: NDArray[np.int64],
    stop: bool,
    source: str,
) -> Clock:
    """Tick ``tick`` of the stack clock, stamped with its stack time ``tick * period_ns`` [ns]."""
    return Clock(
        header=Header(stamp_ns=tick * period_ns, source=source),
        tick=tick,
        period_ns=period_ns,
        lockstep=lockstep,
        delivered=delivered,
        delivered_ticks=delivered_ticks,
        stop=stop,
    )


@dataclass
class RateGroup:
    """One rate's clock: its schedule, its next release and the deliveries its next clock carries."""

    sched: Schedule
    n: int = 0  # index of the next release
    next_tick: int = 0  # tick of the next release
    pending: dict[str, int] = field(default_factory=dict)  # service -> deadline tick of its newest outputs

    @classmethod
    def starting_at(cls, sched: Schedule, first_tick: int) -> RateGroup:
        """The group of a rate that joined at ``first_tick``: its first clock is its first release from there."""
        n = sched.index_at_or_after(first_tick)
        return cls(sched, n, sched.release_tick(n))


@dataclass(frozen=True)
class GroupClock:
    """What one ``clock/hz/<rate>`` carries at a tick."""

    topic: str  # e.g. "clock/hz/10"
    delivered: list[str]
    delivered_ticks: NDArray[np.int64]


class ClockGroups:
    """Every joined rate's clock, in the order the rates joined."""

    def __init__(self) -> None:
        self.groups: dict[str, RateGroup] = {}  # topic name -> group

    def add(self, sched: Schedule, first_tick: int) -> topics.Topic | None:
        """Start the clock of ``sched``'s rate at ``first_tick``; its topic if it is new, else None.

        The master's own rate has no group: its followers listen to ``clock`` itself, which has the
        same ticks and lists the same deliveries (:func:`shared_msgs.topics.clock_for`)."""
        t = topics.clock_for(sched.rate_hz, sched.period_ns)
        if t.name in self.groups or t is topics.CLOCK:
            return None
        self.groups[t.name] = RateGroup.starting_at(sched, first_tick)
        return t

    def on_tick(self, tick: int, delivered: list[str], stop: bool) -> list[GroupClock]:
        """Record what was delivered at ``tick``; the clocks due at ``tick`` (all of them with ``stop``)."""
        out = []
        for name, g in self.groups.items():
            for m in delivered:
                g.pending[m] = tick
            if stop or g.next_tick == tick:
                ticks = np.fromiter(g.pending.values(), dtype=np.int64, count=len(g.pending))
                out.append(GroupClock(name, list(g.pending), ticks))
                g.pending.clear()
                g.n += 1
                g.next_tick = g.sched.release_tick(g.n)
        return out
