"""The lockstep barrier's bookkeeping (no Zenoh, no clock of its own).

:class:`LockstepBoard` records what the lockstep subscribers saw, in arrival order: the newest
``lockstep/done`` of every service, the services whose liveliness token vanished and (on the
clock master) the ``lockstep/join`` of every service. Both sides of the barrier block on it:
the master before publishing a tick, a follower before reading its inputs.

:class:`Members` is the master's view of the services it waits for: which of them deliver
outputs at tick k (the deadline ticks of their schedules).
"""

from __future__ import annotations

import logging
import threading
import time

from shared_msgs import LockstepDone, LockstepJoin

from .schedule import Schedule

__all__ = ["LockstepBoard", "Members"]

WAIT_SLICE_S = 0.5  # re-check stop and liveliness this often while waiting for a done [s]
JOIN_SLICE_S = 0.2  # ... and while waiting for the joins [s]
WARN_EVERY_S = 10.0  # log "still waiting" this often [s]


class LockstepBoard:
    """Thread-safe record of the lockstep messages; the callbacks write, the release loop waits."""

    def __init__(self, stop: threading.Event, log: logging.Logger) -> None:
        self._stop = stop
        self._log = log
        self._cv = threading.Condition()
        self._done: dict[str, int] = {}  # service -> deadline tick of its newest done seen here
        self._dead: set[str] = set()
        self._joins: dict[str, LockstepJoin] = {}
        self.join_count = 0  # joins received so far (a service repeats its join until ticks flow)

    # ---- written by the subscribers (Zenoh's receive thread) ----------------------------------

    def on_done(self, d: LockstepDone) -> None:
        with self._cv:
            if d.deadline_tick > self._done.get(d.service, -1):
                self._done[d.service] = d.deadline_tick
            self._cv.notify_all()

    def on_join(self, j: LockstepJoin) -> None:
        with self._cv:
            self._joins[j.service] = j
            self.join_count += 1
            self._cv.notify_all()

    def on_liveliness(self, service: str, alive: bool) -> None:
        with self._cv:
            if alive:
                self._dead.discard(service)
            else:
                self._dead.add(service)
                self._cv.notify_all()

    def wake(self) -> None:
        """Let every waiter re-check ``stop`` now."""
        with self._cv:
            self._cv.notify_all()

    # ---- read by the release loop -------------------------------------------------------------

    def is_dead(self, service: str) -> bool:
        return service in self._dead

    def wait_done(self, service: str, tick: int) -> bool:
        """Block until ``service`` delivered its outputs of deadline ``tick`` here.

        False if the node is stopping or ``service`` is gone.
        """
        t_warn = time.monotonic() + WARN_EVERY_S
        with self._cv:
            while self._done.get(service, -1) < tick:
                if self._stop.is_set():
                    return False
                if service in self._dead:
                    return False
                self._cv.wait(WAIT_SLICE_S)
                if time.monotonic() > t_warn:
                    self._log.warning("still waiting for %s to deliver tick %d", service, tick)
                    t_warn = time.monotonic() + WARN_EVERY_S
        return True

    def wait_joins(self, expect: list[str], timeout_s: float) -> list[str] | None:
        """Block until every service of ``expect`` joined.

        Returns the services still missing: ``[]`` when all joined, the missing ones after
        ``timeout_s`` [s], None if the node stopped first.
        """
        t_end = time.monotonic() + timeout_s
        with self._cv:
            while not all(e in self._joins for e in expect):
                if self._stop.is_set():
                    return None
                if time.monotonic() > t_end:
                    return [e for e in expect if e not in self._joins]
                self._cv.wait(JOIN_SLICE_S)
        return []

    def joins(self, services: list[str]) -> dict[str, LockstepJoin]:
        """The joins of ``services`` (each must have joined), in that order."""
        with self._cv:
            return {s: self._joins[s] for s in services}

    def copies_by_rate(self) -> dict[float, set[str]]:
        """Per joined rate, the master's streams its services read as copies at that rate."""
        with self._cv:
            out: dict[float, set[str]] = {}
            for j in self._joins.values():
                out.setdefault(j.rate_hz, set()).update(j.copies)
            return out

    def rates_since(self, seen: int) -> tuple[int, set[float]] | None:
        """None if no join arrived since ``seen`` joins; else (joins so far, every joined rate)."""
        if self.join_count == seen:
            return None
        with self._cv:
            return self.join_count, {j.rate_hz for j in self._joins.values()}


class Members:
    """The services the clock master waits for, and the tick of each one's next outputs."""

    def __init__(self, schedules: dict[str, Schedule]) -> None:
        self.schedules = dict(schedules)
        self._n = {m: 0 for m in schedules}  # index of each member's next release
        self._deadline = {m: s.deadline_of(0) for m, s in schedules.items()}

    def due(self, tick: int) -> list[str]:
        """Members whose outputs become visible at ``tick``, in join order."""
        return [m for m in self.schedules if self._deadline[m] == tick]

    def advance(self, member: str) -> None:
        """``member``'s outputs of its current release are accounted for: on to its next release."""
        self._n[member] += 1
        self._deadline[member] = self.schedules[member].deadline_of(self._n[member])

    def drop(self, member: str) -> None:
        """``member`` is gone: the barrier no longer waits for it."""
        del self.schedules[member], self._n[member], self._deadline[member]

    def describe(self) -> str:
        return ", ".join(f"{m} {float(s.rate_hz):g} Hz" for m, s in self.schedules.items()) or "no services"
