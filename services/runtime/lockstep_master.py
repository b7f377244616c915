"""The clock master (the sim bridge): the stack clock, the lockstep barrier, the end of a run.

Per tick k, in this order:

1. **barrier** (lockstep): wait for the ``lockstep/done`` of every member whose outputs
   become visible at k (:class:`~services.runtime.barrier.Members`); a member whose
   liveliness token vanished is dropped (logged as an error). In real time: sleep until k's
   wall time instead (:class:`~services.runtime.wall_pacer.TickPacer`).
2. **mission stop**: a ``mission/stop`` visible at k (an ordinary LET input, arrived by now
   since the barrier passed) ends the run at k, as does the end of ``duration_s``.
3. **rates**: a rate that joined since the last tick gets its ``clock/hz/<rate>`` from k on.
4. ``step(t_k)`` (publish the state at k), then ``clock`` k and the ``clock/hz/<rate>`` of
   every rate released at k (:class:`~services.runtime.clock_groups.ClockGroups`), then
   ``advance(t_k)`` (physics to k + 1 under the inputs visible at k) while the followers
   compute.

Before tick 0 the master waits for the joins of every service of ``rt.expect``: in lockstep
the run fails if one never joins; in real time the clock starts anyway after the join timeout,
with a warning (a robot's clock must not hang on a service), but not before: a service still
importing when the clock starts would miss the start of the run, and the sim's robot would
move with a planner but no perception or recorder yet.
The last clock carries ``stop``: every follower leaves its loop after it.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

import shared_msgs
from shared_msgs import MissionStop, topics

from .barrier import LockstepBoard, Members
from .clock_groups import ClockGroups, clock_message
from .config import RuntimeConfig
from .health import HealthCounters
from .io import LatestInput, Put
from .schedule import Release, Schedule, ScheduleError, exact_rate
from .wall_pacer import TickPacer

__all__ = ["ClockMaster", "RunEnd"]


@dataclass(frozen=True)
class RunEnd:
    """How the clock master's run ended."""

    exit_code: int = 0  # 0 clean, 1 advance failed, 2 the lockstep could not start
    stop_reason: str = ""  # the mission/stop's reason, if one ended the run
    stop_by: str = field(default="", compare=False)  # the source its header names
    stop_t_s: float | None = field(default=None, compare=False)  # stack time of the tick it ended at [s]


class ClockMaster:
    """The release loop of the clock master."""

    def __init__(
        self,
        name: str,
        rt: RuntimeConfig,
        release: Release,
        advance: Callable[[int], None],
        mission_stop: LatestInput[MissionStop],
        put_clock: Put,
        declare: Callable[[topics.Topic], Put],
        board: LockstepBoard,
        counters: HealthCounters,
        stop: threading.Event,
        log: logging.Logger,
        declare_final: Callable[[topics.Topic], Put] | None = None,
        rate_copies: Callable[[int, int, list[tuple[str, set[str]]]], None] | None = None,
        copies_always: dict[str, set[str]] | None = None,
    ) -> None:
        """``put_clock`` publishes on ``clock``; ``declare(topic)`` gives the put of a ``clock/hz/<rate>``;
        ``declare_final(topic)`` the put for the stop clock on ``topic`` (one that must not be dropped:
        a BLOCK publisher even in real time), default ``declare``; ``rate_copies(tick, period_ns,
        [(clock topic, streams asked for)])`` puts the node's copies for the rates whose clocks go
        out at ``tick`` and whose followers asked for copies in their joins, just before those
        clocks (the node's :meth:`~services.runtime.node.Node.publisher`)."""
        self.name = name
        self.rt = rt
        self.period_ns = rt.tick_ns
        self.lockstep = rt.clock == "lockstep"
        self.schedule = Schedule.make(1e9 / self.period_ns, self.period_ns, None)
        self._release = release
        self._advance = advance
        self._mission_stop = mission_stop
        self.stopped_by: tuple[str, float | None] = ("", None)  # (source, stack time [s]) of the ending stop
        self._stale_stop: tuple[str, int, int] | None = None  # the stale mission stop last counted
        self._board = board
        self._counters = counters
        self._stop = stop
        self._log = log
        self._groups = ClockGroups()
        self._bad_rates: set[float] = set()
        self._put_clock = put_clock
        self._declare = declare
        # declared ahead of the stop (a publisher declared at the last moment may put before the
        # router has matched it to the subscribers, and its one message is then lost)
        declare_final = declare_final or declare
        self._declare_final = declare_final
        self._final_clock = declare_final(topics.CLOCK)
        self._group_puts: dict[str, Put] = {}
        self._final_puts: dict[str, Put] = {}
        self._rate_copies = rate_copies
        self._copies_wanted: dict[str, set[str]] = {}  # clock topic -> the streams its followers asked for
        # clock topic -> streams copied at that rate whoever asks (for observers outside the lockstep)
        self._copies_always = {k: set(v) for k, v in (copies_always or {}).items()}

    # ---- before tick 0 ------------------------------------------------------------------------

    def _members(self) -> Members | RunEnd:
        """Wait for the joins of ``rt.expect``; their schedules, or how the run ends."""
        expect = [e for e in self.rt.expect if e != self.name]
        missing = self._board.wait_joins(expect, self.rt.join_timeout_s)
        if missing is None:
            return RunEnd()
        if missing:
            self._log.error(
                "lockstep: services never joined within %.0f s: %s", self.rt.join_timeout_s, ", ".join(missing)
            )
            return RunEnd(exit_code=2)
        schedules: dict[str, Schedule] = {}
        for e, j in self._board.joins(expect).items():
            try:
                rate = Schedule.make(j.rate_hz, self.period_ns).rate_hz
                schedules[e] = Schedule(rate, self.period_ns, j.deadline_ticks)
            except ScheduleError as exc:
                self._log.error(
                    "lockstep: %s joined with rate %r Hz, which the %g Hz clock cannot serve: %s",
                    e,
                    j.rate_hz,
                    1e9 / self.period_ns,
                    exc,
                )
                return RunEnd(exit_code=2)
        members = Members(schedules)
        self._log.info("lockstep with %s", members.describe())
        return members

    # ---- per tick -----------------------------------------------------------------------------

    def _barrier(self, members: Members, k: int) -> list[str]:
        """Wait for the members due at k; the ones that delivered."""
        delivered: list[str] = []
        for m in members.due(k):
            if self._board.wait_done(m, k):
                delivered.append(m)
            elif self._board.is_dead(m):
                self._log.error("lockstep: %s died; continuing without it", m)
                members.drop(m)
                continue
            members.advance(m)
        return delivered

    def _mission_stopped(self, k: int) -> str | None:
        """The reason of a mission/stop visible at k, or None."""
        t_ns = k * self.period_ns
        self._mission_stop.set_cut(t_ns if self.lockstep else None, t_ns)
        ms = self._mission_stop.get()
        if ms is None:
            return None
        if not self._mission_stop.fresh():  # a stale stop (stamped long ago) ends nothing: counted once
            ident = (ms.header.source, ms.header.seq, ms.header.stamp_ns)
            if ident != self._stale_stop:
                self._stale_stop = ident
                self._counters.count_bad(
                    "mission/stop",
                    f"from {ms.header.source!r} stamped {ms.header.stamp_ns / 1e9:.3f} s: "
                    f"{self._mission_stop.age_ms():.0f} ms old at tick {k}, ignored (stale)",
                )
            return None
        reason = ms.reason or "mission/stop"
        self.stopped_by = (ms.header.source, t_ns / 1e9)
        self._log.info("mission stop from %s at tick %d: %s", ms.header.source, k, reason)
        return reason

    def _add_rates(self, rates: set[float], k: int) -> None:
        """Start the clock of every new rate at k; a rate no schedule can serve is counted once."""
        for r in rates - self._bad_rates:
            try:
                sched = Schedule.make(r, self.period_ns)
            except ScheduleError as exc:  # a bad join is a bad message, never fatal to the clock
                self._bad_rates.add(r)
                self._counters.count_bad("lockstep/join", f"rate {r!r} Hz: {exc}")
                continue
            t = self._groups.add(sched, k)
            if t is not None:
                self._group_puts[t.name] = self._declare(t)
                self._final_puts[t.name] = self._declare_final(t)

    def _wanted_copies(self) -> dict[str, set[str]]:
        """Per rate clock topic, the streams the joined followers of that rate read as copies."""
        out: dict[str, set[str]] = {k: set(v) for k, v in self._copies_always.items()}
        for rate, names in self._board.copies_by_rate().items():
            if not names or rate in self._bad_rates:
                continue
            try:
                out.setdefault(topics.clock_for_rate(exact_rate(rate)).name, set()).update(names)
            except (ValueError, ScheduleError):  # a rate no schedule serves was counted at its join
                continue
        return out

    def _publish(self, k: int, delivered: list[str], stop: bool) -> None:
        """Tick k on ``clock`` and on the ``clock/hz/<rate>`` of every rate released at k."""
        ticks = np.full(len(delivered), k, dtype=np.int64)
        c = clock_message(k, self.period_ns, self.lockstep, delivered, ticks, stop, self.name)
        (self._final_clock if stop else self._put_clock)(shared_msgs.encode(c))
        due = self._groups.on_tick(k, delivered, stop)
        if due and not stop and self._rate_copies is not None and self._copies_wanted:  # before the clocks
            want = [(g.topic, self._copies_wanted[g.topic]) for g in due if g.topic in self._copies_wanted]
            if want:
                self._rate_copies(k, self.period_ns, want)
        for g in due:
            gc = clock_message(k, self.period_ns, self.lockstep, g.delivered, g.delivered_ticks, stop, self.name)
            put = self._final_puts[g.topic] if stop else self._group_puts[g.topic]
            put(shared_msgs.encode(gc))

    # ---- the loop -----------------------------------------------------------------------------

    def _wait_realtime_joins(self) -> bool:
        """Real time: wait for the joins of ``rt.expect`` before tick 0; False if the node stopped."""
        expect = [e for e in self.rt.expect if e != self.name]
        if not expect:
            return True
        missing = self._board.wait_joins(expect, self.rt.join_timeout_s)
        if missing is None:
            return False
        if missing:
            self._log.warning(
                "real time: starting the clock without %s (not joined within %.0f s)",
                ", ".join(missing),
                self.rt.join_timeout_s,
            )
        else:
            self._log.info("real time: %s joined; the clock starts", ", ".join(expect))
        return True

    def run(self) -> RunEnd:
        members = Members({})
        if self.lockstep:
            got = self._members()
            if isinstance(got, RunEnd):
                return got
            members = got
        elif not self._wait_realtime_joins():
            return RunEnd()
        end_tick = int(round(self.rt.duration_s * 1e9 / self.period_ns)) if self.rt.duration_s > 0 else None
        pacer = None if self.lockstep else TickPacer(self.period_ns, self._counters, self._stop.wait)
        exit_code, reason = 0, ""
        joins_seen = -1
        k = 0
        while True:
            stop = self._stop.is_set() or (end_tick is not None and k >= end_tick)
            delivered: list[str] = []
            if pacer is None:
                delivered = self._barrier(members, k)
            else:
                pacer.wait_for(k)
            if not stop:  # after the barrier: a mission/stop visible at k has arrived by now
                why = self._mission_stopped(k)
                if why is not None:
                    stop, reason = True, why
            new = self._board.rates_since(joins_seen)
            if new is not None:  # a new rate joined: its clock starts at k
                joins_seen, rates = new
                self._add_rates(rates, k)
                self._copies_wanted = self._wanted_copies()
            if stop:
                self._publish(k, delivered, stop=True)
                break
            self._release(k, self.period_ns, self.lockstep, k)
            self._publish(k, delivered, stop=False)
            try:
                self._advance(k * self.period_ns)
            except Exception as exc:  # the service's physics: logged, counted, the run ends with 1
                self._counters.count_error(f"advance failed at tick {k}", exc)
                exit_code = 1
                self._stop.set()
            k += 1
        self._log.info("clock stopped at tick %d (%.3f s of stack time)", k, k * self.period_ns / 1e9)
        if pacer is not None:
            c = self._counters
            self._log.info(
                "real time: %d ticks more than a period late, in %d episodes; largest lag %.1f ms",
                c.deadline_misses,
                c.late_episodes,
                c.lag_max_ms,
            )
        by, t_s = self.stopped_by
        return RunEnd(exit_code, reason, by if reason else "", t_s if reason else None)
