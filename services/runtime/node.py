"""The node base: what a service declares, one release, and the run that ties the parts together.

A service subclasses :class:`Node`, declares its inputs and outputs in ``__init__`` and
implements :meth:`Node.step`, called once per release with the stack time. The node never
sleeps or publishes outside ``step``; the runtime does the rest. :meth:`Node.run` opens the
Zenoh session (:mod:`.session`), declares everything, starts health (:mod:`.health`) and
hands the release loop to one of three clock modes:

* the **clock master** (the sim bridge, :mod:`.lockstep_master`): the stack clock, the
  lockstep barrier, the end of the run; paced to the wall clock with ``--realtime``;
* a **follower** (:mod:`.lockstep_follower`): releases at the master's ``clock/hz/<rate>``
  ticks, with the barrier in lockstep and catch-up in real time;
* the **wall pacer** (hardware, :mod:`.wall_pacer`): releases on the wall clock.

In lockstep a release at tick k reads the inputs visible at k (logical execution time) and
stamps its outputs with its deadline; a run is a pure function of its inputs, whatever the
machine's load.
"""

from __future__ import annotations

import gc
import itertools
import logging
import sys
import threading
import time
from collections.abc import Callable
from typing import Any

import zenoh

from shared_msgs import Clock, Health, LockstepDone, LockstepJoin, topics
from shared_msgs.errors import TandemError
from shared_msgs.topics import Topic

from .barrier import LockstepBoard
from .config import RuntimeConfig
from .freshness import Admission, ArrivalClock, ClockKind
from .health import HealthCounters, HealthReporter, health_message
from .io import InputBase, LatestInput, Publisher, QueueInput, pack_batch
from .lockstep_follower import ClockFollower
from .lockstep_master import ClockMaster, RunEnd
from .schedule import Schedule, exact_rate
from .session import StackSession, decoding
from .stats import RollingStats
from .wall_pacer import WallPacer

# a mission/stop older than this on the master's clock (from the earlier of its stamp and its arrival) is
# stale and does not end the run: a zero-stamped or replayed stop has no history to be compared against.
# A real stop delayed longer by the link is ignored too (the operator sends it again; the time limit holds).
MISSION_STOP_MAX_AGE_MS = 500.0

__all__ = ["Node", "NodeError"]


class NodeError(TandemError, RuntimeError):
    """A node used against its life cycle (its Zenoh session before :meth:`Node.run`)."""


class Node:
    """Base class of every service. See the module docstring."""

    def __init__(
        self,
        rt: RuntimeConfig,
        name: str,
        rate_hz: float,
        deadline_ms: float | None = None,
        clock_master: bool | None = None,
    ) -> None:
        rt.validate()
        self.rt = rt
        self.name = name
        self.rate_hz = float(rate_hz)
        self.deadline_ms = deadline_ms
        self.is_master = rt.clock_master if clock_master is None else clock_master
        self.log = logging.getLogger(name)
        self._inputs: list[InputBase[Any]] = []
        self._pubs: list[Publisher[Any]] = []
        self._at_my_rate: set[int] = set()  # ids of the inputs that read the master's copy at this rate
        self._copy_puts: dict[str, Any] = {}  # clock master: the put of each rate copy's key
        self._copied_to: dict[str, int] = {}  # ... and the stamp up to which it has been sent [ns]
        self._copy_short: set[str] = set()  # the copies that found their history too short (said once)
        self._stop = threading.Event()
        self._out_stamp_ns = 0
        self.now_ns = 0  # stack time of the current release [ns]
        self.tick = 0  # tick of the current release
        self.stats = RollingStats()
        self.counters = HealthCounters(self.log)
        self._sess: StackSession | None = None
        self.exit_code = 0
        self.stop_reason = ""  # clock master: why the run ended, if a mission/stop ended it
        self.stop_by = ""  # and the source its header names
        self.stop_t_s: float | None = None  # and the stack time it ended at [s]
        self._board = LockstepBoard(self._stop, self.log)
        self._mode: ClockMaster | ClockFollower | WallPacer | None = None
        self.arrival_clock = ArrivalClock(self._arrival_kind())  # the inputs' clock at arrival
        # the clock master ends the run at the tick where a mission/stop becomes visible
        # a mission stop ends the run only while fresh on the master's clock: one stamped long ago (a zero
        # stamp, a replay with no history to compare against) is stale, never a stop
        self._mission_stop = (
            self.latest(topics.MISSION_STOP, max_age_ms=MISSION_STOP_MAX_AGE_MS) if self.is_master else None
        )

    # ---- declarations (call in __init__) ---------------------------------------------------

    def latest(
        self, topic: Topic, max_age_ms: float | None = None, pull: bool = False, at_my_rate: bool = False
    ) -> LatestInput[Any]:
        """Subscribe as latest value; ``.get()`` gives the newest message visible at the release.

        ``pull``: the samples wait in a Zenoh ring and are taken on the node's thread before each
        release instead of a callback per message (for state streams; see :mod:`.io`).
        ``at_my_rate``: a follower of the sim's clock reads the master's copy of the stream put at
        this node's release ticks only (``<topic>/hz/<rate>``, see :meth:`publisher`): the same
        message a release would read from the full stream, without receiving the others. On the
        wall clock (the robot: no master) the full stream."""
        inp: LatestInput[Any] = LatestInput(topic, self._count_bad, max_age_ms, admission=self._admission(), pull=pull)
        self._inputs.append(inp)
        if at_my_rate:
            self._read_rate_copy(inp)
        return inp

    def queue(self, topic: Topic, maxlen: int = 10000, pull: bool = False, at_my_rate: bool = False) -> QueueInput[Any]:
        """Subscribe as a queue; ``.drain()`` hands out each visible message once, in order.

        ``pull``: as for :meth:`latest`; what the ring drops when full is counted in ``dropped``.
        ``at_my_rate``: as for :meth:`latest`: the master's copy carries every message since this
        rate's previous release, so the queue holds the same messages, received in one batch."""
        inp: QueueInput[Any] = QueueInput(topic, self._count_bad, maxlen, admission=self._admission(), pull=pull)
        self._inputs.append(inp)
        if at_my_rate:
            self._read_rate_copy(inp)
        return inp

    def _read_rate_copy(self, inp: InputBase[Any]) -> None:
        """Mark ``inp`` as reading the master's copy at this node's rate (batches: pulled only)."""
        if not inp.pull:
            raise NodeError(
                f"{self.name}: {inp.topic.name}: at_my_rate reads batches from a ring: declare it pull=True"
            )
        self._at_my_rate.add(id(inp))

    def _arrival_kind(self) -> ClockKind:
        """How this node knows the stack time when a message arrives (see :mod:`.freshness`)."""
        if self.rt.clock == "lockstep":
            return "lockstep"
        return "wall" if self.rt.clock == "wall" and not self.is_master else "paced"

    def _admission(self) -> Admission:
        """An input's admission rules on the node's arrival clock, with the clock mode's tolerance.

        Real time on the sim's clock: ``future_tolerance_ms`` plus this node's period, the stack
        time that may pass between the ticks it hears (a master catching up after a lag runs
        its stack clock faster than the wall for a while; see :mod:`.freshness`)."""
        kind = self.arrival_clock.kind
        if kind == "lockstep":
            return Admission(self.arrival_clock, self.rt.lockstep_lead_ms)
        period_ms = 1e3 / self.rate_hz if kind == "paced" else 0.0
        return Admission(self.arrival_clock, self.rt.future_tolerance_ms + period_ms)

    def publisher(
        self, topic: Topic, rate_copies: bool = False, copy_always_hz: tuple[float, ...] = ()
    ) -> Publisher[Any]:
        """Publish on ``topic``; ``.put(msg)`` stamps the message with its visibility time.

        ``rate_copies`` (the clock master's 500 Hz streams): at every tick where the clock of a
        follower rate r goes out, every message put since r's previous release (this tick's
        included) is put again on ``<topic>/hz/<r>`` as one batch sample (:func:`.io.pack_batch`:
        one put, however many messages), just before that clock (so in
        lockstep they are visible at r's release, as the full stream's are). A follower declared
        with ``latest(..., at_my_rate=True)`` or ``queue(..., at_my_rate=True)`` reads that copy: it
        gets the same messages by its release, in one batch at its own rate, and its link to the
        router stays quiet in between (a link woken at 500 Hz costs the receiver and the router
        about 0.1 cores whatever it carries, docs/realtime.md). Zenoh does not send a copy no one
        subscribes to (0.7 us a put). The master copies a stream at a rate only when a follower of
        that rate asked for it in its join, or when the rate is in ``copy_always_hz`` (for an
        observer outside the lockstep: ``tandem up`` reads the 10 Hz truth for its progress line)."""
        pub: Publisher[Any] = Publisher(topic, None, self.name, lambda: self._out_stamp_ns, rate_copies=rate_copies)
        pub.copy_always_hz = tuple(copy_always_hz)
        self._pubs.append(pub)
        return pub

    def _copies_always(self) -> dict[str, set[str]]:
        """Clock master: per rate clock topic, the streams copied there whether a follower asks or not."""
        out: dict[str, set[str]] = {}
        for pub in self._pubs:
            for r in pub.copy_always_hz:
                out.setdefault(topics.clock_for_rate(exact_rate(r)).name, set()).add(pub.topic.name)
        return out

    def _put_rate_copies(self, tick: int, period_ns: int, clock_topics: list[tuple[str, set[str]]]) -> None:
        """Clock master: for each rate whose clock goes out at ``tick`` (its clock topic, and the
        streams its followers asked for in their joins), every message of those rate-copied
        publishers put since that rate's previous clock, in order (at the first: this tick's only)."""
        sess = self._sess
        if sess is None:
            return
        t_ns = tick * period_ns
        for pub in self._pubs:
            if not pub.rate_copies or not pub.history:
                continue
            for ct, wanted in clock_topics:
                if pub.topic.name not in wanted:  # no follower of that rate asked for it
                    continue
                k = f"{pub.topic.name}/{ct.removeprefix('clock/')}"
                put = self._copy_puts.get(k)
                if put is None:
                    put = self._copy_puts[k] = sess.put_for(self.key(k))
                    self._copied_to[k] = t_ns - 1  # the first copy: this tick's message
                after = self._copied_to[k]
                hist = pub.history
                if hist[0][0] > after + period_ns and k not in self._copy_short:  # a rate slower than the history
                    self._copy_short.add(k)
                    self.log.warning(
                        "rate copy %s: the messages from %.3f s to %.3f s are no longer held (%d kept)",
                        k,
                        after / 1e9,
                        hist[0][0] / 1e9,
                        len(hist),
                    )
                i = len(hist)
                while i > 0 and hist[i - 1][0] > after:
                    i -= 1
                batch = [payload for stamp, payload in itertools.islice(hist, i, None) if stamp <= t_ns]
                if batch:
                    put(pack_batch(batch))  # one sample: one put, however many messages
                self._copied_to[k] = t_ns

    # ---- to override ----------------------------------------------------------------------

    def step(self, t_ns: int) -> None:
        """One release at stack time ``t_ns`` [ns]: read inputs, compute, put outputs."""

    def advance(self, t_ns: int) -> None:
        """Clock master only: called after ``clock`` of tick ``t_ns`` went out (e.g. step physics)."""

    def on_start(self) -> None:
        """After the session is open, before the first release."""

    def on_stop(self) -> None:
        """After the last release."""

    def health_detail(self) -> dict[str, Any]:
        """Service-specific counters for the health message."""
        return {}

    def health_state(self) -> str:
        """ok | degraded | fallback."""
        return "ok"

    # ---- control and counters -------------------------------------------------------------

    def request_stop(self) -> None:
        """Stop after the current release (any thread, e.g. a signal handler)."""
        self._stop.set()
        self._board.wake()

    @property
    def stopping(self) -> bool:
        return self._stop.is_set()

    @property
    def session(self) -> zenoh.Session:
        """The node's Zenoh session (from :meth:`run` on, e.g. in ``on_start``)."""
        if self._sess is None:
            raise NodeError(f"{self.name}: no Zenoh session before run()")
        return self._sess.zenoh

    @property
    def schedule(self) -> Schedule | None:
        """The release schedule of the running clock mode (None before :meth:`run`)."""
        return None if self._mode is None else self._mode.schedule

    @property
    def deadline_misses(self) -> int:
        return self.counters.deadline_misses

    @property
    def bad_messages(self) -> int:
        return self.counters.bad_messages

    @property
    def internal_errors(self) -> int:
        return self.counters.internal_errors

    @property
    def late_episodes(self) -> int:
        return self.counters.late_episodes

    @property
    def lag_max_ms(self) -> float:
        return self.counters.lag_max_ms

    @property
    def late(self) -> int:
        """Real time: releases finished after their deadline (see :class:`.health.HealthCounters`)."""
        return self.counters.late

    def _count_bad(self, topic: str, why: str) -> None:
        """Count (and log the first few of) rejected messages; services call it for their own checks."""
        self.counters.count_bad(topic, why)

    def key(self, topic: Topic | str) -> str:
        """The Zenoh key of ``topic`` for this node's robot."""
        return topics.key(self.rt.robot, topic)

    # ---- one release -----------------------------------------------------------------------

    def _release(self, tick: int, period_ns: int, cut: bool, deadline_tick: int) -> float:
        """Run ``step`` at ``tick``; with ``cut`` (lockstep) inputs show what is visible at the
        tick and outputs are stamped with ``deadline_tick``. Returns the compute time [ms]."""
        t_ns = tick * period_ns
        self.tick = tick
        self.now_ns = t_ns
        for inp in self._inputs:
            inp.set_cut(t_ns if cut else None, t_ns)
        self._out_stamp_ns = deadline_tick * period_ns if cut else t_ns
        self.stats.add_start(t_ns, time.monotonic_ns())
        t0 = time.perf_counter()
        try:
            self.step(t_ns)
        except Exception as exc:  # the service's code: logged, counted, the node stops with 1
            self.counters.count_error(f"step failed at tick {tick}", exc)
            self.exit_code = 1
            self.request_stop()
        dt_ms = (time.perf_counter() - t0) * 1e3
        self.stats.add(t_ns, dt_ms)
        return dt_ms

    def _health(self, state: str | None) -> Health:
        return health_message(self, self.name, self.rate_hz, self.stats, self.counters, self._inputs, state)

    # ---- the run ---------------------------------------------------------------------------

    def _copies_arrived(self) -> bool:
        """Every rate copy this node reads has brought something (a message, or a bad one)."""
        return all(i.received or i.bad for i in self._inputs if i.batched)

    def _input_key(self, inp: InputBase[Any]) -> str:
        """The Zenoh key an input subscribes to: its topic, or the master's copy at this node's rate."""
        if id(inp) in self._at_my_rate and self.rt.clock != "wall" and not self.is_master:
            rate = exact_rate(self.rate_hz)
            if topics.clock_for(rate, self.rt.tick_ns) is not topics.CLOCK:  # at the master's rate: the stream
                return self.key(topics.rate_copy(inp.topic, rate))
        return self.key(inp.topic)

    def _declare_mode(self, sess: StackSession) -> ClockMaster | ClockFollower | WallPacer:
        """The clock mode, with the lockstep topics it needs declared on ``sess``."""
        if self.rt.clock == "wall" and not self.is_master:
            sched = Schedule.make(self.rate_hz, self.rt.tick_ns, self.deadline_ms)
            return WallPacer(sched, self._release, self.counters, self._stop)
        mode: ClockMaster | ClockFollower
        if self.is_master:
            if self._mission_stop is None:
                raise NodeError(f"{self.name}: a clock master declares mission/stop in __init__")
            mode = ClockMaster(
                self.name,
                self.rt,
                self._release,
                self.advance,
                self._mission_stop,
                put_clock=sess.put_for(self.key(topics.CLOCK)),
                declare=lambda t: sess.put_for(self.key(t)),
                declare_final=lambda t: sess.final_put_for(self.key(t)),
                rate_copies=self._put_rate_copies,
                copies_always=self._copies_always(),
                board=self._board,
                counters=self.counters,
                stop=self._stop,
                log=self.log,
            )
        else:
            mode = ClockFollower(
                self.name,
                self.rate_hz,
                self.deadline_ms,
                self.rt.tick_ns,
                self._release,
                put_done=sess.put_for(self.key(topics.LOCKSTEP_DONE)),
                put_join=sess.put_for(self.key(topics.LOCKSTEP_JOIN)),
                board=self._board,
                counters=self.counters,
                stop=self._stop,
                log=self.log,
                copies=[i.topic.name for i in self._inputs if id(i) in self._at_my_rate],
                copies_arrived=self._copies_arrived,
            )
            clock = topics.clock_for(exact_rate(self.rate_hz), self.rt.tick_ns)
            sess.subscribe(self.key(clock), decoding(Clock, "clock", self._on_clock(mode), self.counters))

        on_done = decoding(LockstepDone, "lockstep/done", self._board.on_done, self.counters)
        sess.subscribe(self.key(topics.LOCKSTEP_DONE), on_done)
        sess.watch_liveliness(topics.liveliness_key(self.rt.robot, "*"), self._on_liveliness)
        if self.is_master:
            on_join = decoding(LockstepJoin, "lockstep/join", self._board.on_join, self.counters)
            sess.subscribe(self.key(topics.LOCKSTEP_JOIN), on_join)
        return mode

    def _on_clock(self, mode: ClockFollower) -> Callable[[Clock], None]:
        """A follower's clock callback: the tick is the newest known stack time, then the follower's."""

        def on_clock(c: Clock) -> None:
            self.arrival_clock.on_tick(c.tick * c.period_ns)
            mode.on_clock(c)

        return on_clock

    def _on_liveliness(self, service: str, alive: bool) -> None:
        self._board.on_liveliness(service, alive)
        if not alive and service != self.name:
            self.log.warning("service %s is gone (liveliness token vanished)", service)

    def run(self) -> int:
        """Open the session, run releases until stopped; returns the process exit code."""
        sess = self._sess = StackSession(self.rt, self.counters)
        reporter: HealthReporter | None = None
        try:
            for inp in self._inputs:
                key = self._input_key(inp)
                inp.batched = key != self.key(inp.topic)  # the master's rate copy: batches
                inp.key_name = key.split("/", 2)[2]
                if inp.pull:
                    inp.bind_channel(sess.subscribe_pull(key, inp.ring))
                else:
                    sess.subscribe(key, inp.on_payload)
            for pub in self._pubs:
                pub.bind(sess.publisher(self.key(pub.topic)))
            health_pub = sess.health_publisher(topics.health_key(self.rt.robot, self.name))
            reporter = HealthReporter(
                self._health, health_pub.put, self.counters, self.rt.health_period_s, self._stop, self.name
            )
            sess.declare_token(topics.liveliness_key(self.rt.robot, self.name))
            mode = self._mode = self._declare_mode(sess)
            reporter.start()
            self.on_start()
            # Real-time hygiene (harmless in lockstep): move everything built so far out of the
            # collector's way, so a full collection does not stall a 2 ms loop for tens of ms, and
            # let a thread that wants the GIL get it within 1 ms instead of Python's 5 ms.
            gc.collect()
            gc.freeze()
            sys.setswitchinterval(0.001)
            self.log.info(
                "running (rate %g Hz, clock %s%s)",
                self.rate_hz,
                self.rt.clock,
                ", clock master" if self.is_master else "",
            )
            end = mode.run()
            if isinstance(end, RunEnd):
                self.stop_reason, self.stop_by, self.stop_t_s = end.stop_reason, end.stop_by, end.stop_t_s
                if end.exit_code:
                    self.exit_code = end.exit_code
        except KeyboardInterrupt:
            pass
        finally:
            try:
                self.on_stop()
            except Exception as exc:  # the service's code: logged and counted; the exit code stands
                self.counters.count_error("on_stop failed", exc)
            self._stop.set()
            if reporter is not None:
                reporter.join()
                reporter.publish(state="stopped")
            sess.close()
            self.log.info(
                "stopped after %d releases (%d deadline misses, %d late, worst %.3f ms, %d bad messages, "
                "%d internal errors)",
                self.stats.releases,
                self.counters.deadline_misses,
                self.counters.late,
                self.counters.late_max_ms,
                self.counters.bad_messages,
                self.counters.internal_errors,
            )
        return self.exit_code
