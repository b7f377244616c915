"""The node base: Zenoh session, release loop on the stack clock, lockstep, health, liveliness.

A service subclasses :class:`Node`, declares its inputs and outputs in ``__init__`` and
implements :meth:`Node.step`, called once per release with the stack time. The node never
sleeps or publishes outside ``step``; the runtime does the rest:

* **lockstep** (simulation default): releases follow the master's ``clock``; at tick k the
  node first waits until every service whose outputs become visible at k (``Clock.delivered``)
  has delivered them to *this* node (their ``LockstepDone`` arrived here, after their data on
  the same FIFO path), then reads inputs as of k, runs ``step``, stamps its outputs with its
  deadline and announces ``LockstepDone``. The master does not publish the deadline tick
  before that. A run is a pure function of its inputs, whatever the machine's load.
* **follow** (sim ``--realtime``): releases follow ``clock`` as it comes; no barrier; if the
  node falls behind it skips to the newest tick and counts the missed releases.

A follower listens to ``clock/hz/<its rate>``, which the master publishes only at that rate's
release ticks (it learns the rates from the joins), not to the 500 Hz ``clock``: a Python
Zenoh callback costs about 0.1 ms of CPU, so 500 wake-ups a second per service would eat a
core of the 2-core machines between them.
* **wall** (hardware): releases paced on the wall clock.
"""

from __future__ import annotations

import gc
import json
import logging
import queue
import sys
import threading
import time
from typing import Any

import numpy as np

import shared_msgs
from shared_msgs import Clock, Header, Health, LockstepDone, LockstepJoin, topics
from shared_msgs.errors import TandemError
from shared_msgs.topics import Topic

from .config import RuntimeConfig, zenoh_config
from .io import InputBase, LatestInput, Publisher, QueueInput
from .schedule import Schedule, ScheduleError, exact_rate
from .stats import RollingStats

__all__ = ["Node", "NodeError"]


def _direct(fn):
    """Run the callback on Zenoh's receive thread, in arrival order.

    zenoh-python's default ("indirect") callbacks run each subscriber on its own Python
    thread, which loses the order between subscribers; the lockstep barrier needs the
    order (a service's data before its ``done``), so every runtime subscriber is direct.
    Callbacks only decode and buffer: they never call back into Zenoh.
    """
    import zenoh

    return zenoh.handlers.Callback(fn, indirect=False)


class _RateGroup:
    """The master's ``clock/hz/<rate>`` publisher and what it still owes that rate's followers."""

    def __init__(self, sched: Schedule, pub, first_tick: int) -> None:
        self.sched = sched
        self.pub = pub
        self.n = sched.index_at_or_after(first_tick)
        self.next_tick = sched.release_tick(self.n)
        self.pending: dict[str, int] = {}  # service -> deadline tick of its newest delivered outputs


class NodeError(TandemError, RuntimeError):
    """The node could not start or its lockstep partners are gone."""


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
        self._inputs: list[InputBase] = []
        self._pubs: list[Publisher] = []
        self._stop = threading.Event()
        self._out_stamp_ns = 0
        self.now_ns = 0  # stack time of the current release
        self.tick = 0
        self.stats = RollingStats()
        self.deadline_misses = 0
        self.late_episodes = 0  # clock master, real time: runs of ticks more than a period late
        self.lag_max_ms = 0.0  # clock master, real time: the largest lag behind the wall clock
        self.bad_messages = 0
        self._bad_log_count = 0
        self.session = None
        self.exit_code = 0
        self.schedule: Schedule | None = None
        # lockstep bookkeeping
        self._clockq: queue.Queue[Clock] = queue.Queue()
        self._done_seen: dict[str, int] = {}
        self._done_cv = threading.Condition()
        self._dead: set[str] = set()
        self._joins: dict[str, LockstepJoin] = {}
        self._join_count = 0
        self._got_clock = threading.Event()
        self.stop_reason = ""
        # the clock master ends the run at the tick where a mission/stop becomes visible
        self._mission_stop = self.latest(topics.MISSION_STOP) if self.is_master else None

    # ---- declarations (call in __init__) ---------------------------------------------------

    def latest(self, topic: Topic, max_age_ms: float | None = None) -> LatestInput:
        """Subscribe as latest value; ``.get()`` gives the newest message visible at the release."""
        inp = LatestInput(topic, self._count_bad, max_age_ms)
        self._inputs.append(inp)
        return inp

    def queue(self, topic: Topic, maxlen: int = 10000) -> QueueInput:
        """Subscribe as a queue; ``.drain()`` hands out each visible message once, in order."""
        inp = QueueInput(topic, self._count_bad, maxlen)
        self._inputs.append(inp)
        return inp

    def publisher(self, topic: Topic) -> Publisher:
        pub = Publisher(topic, None, self.name, lambda: self._out_stamp_ns)
        self._pubs.append(pub)
        return pub

    # ---- to override ----------------------------------------------------------------------

    def step(self, t_ns: int) -> None:
        """One release at stack time ``t_ns`` [ns]: read inputs, compute, put outputs."""

    def advance(self, t_ns: int) -> None:
        """Clock master only: called after ``clock`` of tick ``t_ns`` went out (e.g. step physics)."""

    def on_start(self) -> None:
        """After the session is open, before the first release."""

    def on_stop(self) -> None:
        """After the last release."""

    def health_detail(self) -> dict:
        """Service-specific counters for the health message."""
        return {}

    def health_state(self) -> str:
        """ok | degraded | fallback."""
        return "ok"

    # ---- control ---------------------------------------------------------------------------

    def request_stop(self) -> None:
        self._stop.set()
        with self._done_cv:
            self._done_cv.notify_all()

    @property
    def stopping(self) -> bool:
        return self._stop.is_set()

    def _count_bad(self, topic: str, why: str) -> None:
        self.bad_messages += 1
        self._bad_log_count += 1
        if self._bad_log_count <= 5 or self._bad_log_count % 1000 == 0:
            self.log.warning("rejected message on %s (%d so far): %s", topic, self.bad_messages, why)

    def key(self, topic: Topic | str) -> str:
        return topics.key(self.rt.robot, topic)

    # ---- main ------------------------------------------------------------------------------

    def run(self) -> int:
        """Open the session, run releases until stopped; returns the process exit code."""
        import zenoh

        self.session = zenoh.open(zenoh_config(self.rt))
        s = self.session
        decls: list[Any] = []
        try:
            for inp in self._inputs:
                cb = inp.on_payload
                decls.append(
                    s.declare_subscriber(self.key(inp.topic), _direct(lambda smp, cb=cb: cb(smp.payload.to_bytes())))
                )
            for pub in self._pubs:
                pub._zpub = s.declare_publisher(
                    self.key(pub.topic), congestion_control=self._congestion(), express=True
                )
            self._health_pub = s.declare_publisher(topics.health_key(self.rt.robot, self.name), express=True)
            self._token = s.liveliness().declare_token(topics.liveliness_key(self.rt.robot, self.name))
            if self.rt.clock != "wall" or self.is_master:
                self._declare_lockstep(s, decls)
            health = threading.Thread(target=self._health_loop, name=f"{self.name}-health", daemon=True)
            health.start()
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
            if self.is_master:
                self._run_master()
            elif self.rt.clock == "wall":
                self._run_wall()
            else:
                self._run_follower()
        except KeyboardInterrupt:
            pass
        finally:
            try:
                self.on_stop()
            except Exception:
                self.log.exception("on_stop failed")
            self._stop.set()
            try:
                self._publish_health(state="stopped")
            except Exception:
                pass
            for d in decls:
                try:
                    d.undeclare()
                except Exception:
                    pass
            try:
                self._token.undeclare()
            except Exception:
                pass
            s.close()
            self.log.info(
                "stopped after %d releases (%d deadline misses, %d bad messages)",
                self.stats.releases,
                self.deadline_misses,
                self.bad_messages,
            )
        return self.exit_code

    # ---- lockstep plumbing -----------------------------------------------------------------

    def _declare_lockstep(self, s, decls: list) -> None:
        import zenoh

        def on_clock(smp):
            try:
                c = shared_msgs.decode(smp.payload.to_bytes(), Clock)
            except shared_msgs.DecodeError as exc:
                self._count_bad("clock", str(exc))
                return
            if len(c.delivered_ticks) != len(c.delivered):
                self._count_bad(
                    "clock",
                    f"tick {c.tick}: {len(c.delivered)} delivered services but "
                    f"{len(c.delivered_ticks)} delivered ticks",
                )
                return
            self._got_clock.set()
            self._clockq.put(c)

        def on_done(smp):
            try:
                d = shared_msgs.decode(smp.payload.to_bytes(), LockstepDone)
            except shared_msgs.DecodeError as exc:
                self._count_bad("lockstep/done", str(exc))
                return
            with self._done_cv:
                if d.deadline_tick > self._done_seen.get(d.service, -1):
                    self._done_seen[d.service] = d.deadline_tick
                self._done_cv.notify_all()

        def on_alive(smp):
            svc = str(smp.key_expr).rsplit("/", 1)[-1]
            if smp.kind == zenoh.SampleKind.DELETE:
                with self._done_cv:
                    self._dead.add(svc)
                    self._done_cv.notify_all()
                if svc != self.name:
                    self.log.warning("service %s is gone (liveliness token vanished)", svc)
            else:
                with self._done_cv:
                    self._dead.discard(svc)

        if not self.is_master:
            decls.append(
                s.declare_subscriber(self.key(topics.clock_for_rate(exact_rate(self.rate_hz))), _direct(on_clock))
            )
        decls.append(s.declare_subscriber(self.key(topics.LOCKSTEP_DONE), _direct(on_done)))
        decls.append(
            s.liveliness().declare_subscriber(topics.liveliness_key(self.rt.robot, "*"), on_alive, history=True)
        )
        kw = dict(congestion_control=self._congestion(), express=True)
        self._done_pub = s.declare_publisher(self.key(topics.LOCKSTEP_DONE), **kw)
        self._join_pub = s.declare_publisher(self.key(topics.LOCKSTEP_JOIN), **kw)
        if self.is_master:
            self._clock_pub = s.declare_publisher(self.key(topics.CLOCK), **kw)

            def on_join(smp):
                try:
                    j = shared_msgs.decode(smp.payload.to_bytes(), LockstepJoin)
                except shared_msgs.DecodeError as exc:
                    self._count_bad("lockstep/join", str(exc))
                    return
                with self._done_cv:
                    self._joins[j.service] = j
                    self._join_count += 1
                    self._done_cv.notify_all()

            decls.append(s.declare_subscriber(self.key(topics.LOCKSTEP_JOIN), on_join))

    def _congestion(self):
        """BLOCK in lockstep (every message must arrive: the run is a function of all of them);
        DROP on the wall clock, where a subscriber that cannot keep up (a starved recorder, a
        workstation on Wi-Fi) must not stall the router and with it the 500 Hz loops: a dropped
        latest value is replaced 2 ms later, a blocked control loop is not."""
        import zenoh

        return zenoh.CongestionControl.BLOCK if self.rt.clock == "lockstep" else zenoh.CongestionControl.DROP

    def _declare_clock_pub(self, t: Topic):
        return self.session.declare_publisher(self.key(t), congestion_control=self._congestion(), express=True)

    def _publish_clock(
        self, k: int, period: int, lockstep: bool, delivered: list[str], groups: dict[str, _RateGroup], stop: bool
    ) -> None:
        """Tick k on ``clock`` and on the ``clock/hz/<rate>`` of every rate released at k."""
        hdr = Header(stamp_ns=k * period, source=self.name)
        c = Clock(
            header=hdr,
            tick=k,
            period_ns=period,
            lockstep=lockstep,
            delivered=delivered,
            delivered_ticks=np.full(len(delivered), k, dtype=np.int64),
            stop=stop,
        )
        self._clock_pub.put(shared_msgs.encode(c))
        for g in groups.values():
            for m in delivered:
                g.pending[m] = k
            if stop or g.next_tick == k:
                gclock = Clock(
                    header=hdr,
                    tick=k,
                    period_ns=period,
                    lockstep=lockstep,
                    delivered=list(g.pending),
                    delivered_ticks=np.fromiter(g.pending.values(), dtype=np.int64, count=len(g.pending)),
                    stop=stop,
                )
                g.pub.put(shared_msgs.encode(gclock))
                g.pending.clear()
                g.n += 1
                g.next_tick = g.sched.release_tick(g.n)

    def _wait_done(self, service: str, tick: int) -> bool:
        """Block until ``service`` delivered its outputs of deadline ``tick`` here. False if it died."""
        t_warn = time.monotonic() + 10.0
        with self._done_cv:
            while self._done_seen.get(service, -1) < tick:
                if self._stop.is_set():
                    return False
                if service in self._dead:
                    return False
                self._done_cv.wait(0.5)
                if time.monotonic() > t_warn:
                    self.log.warning("still waiting for %s to deliver tick %d", service, tick)
                    t_warn = time.monotonic() + 10.0
        return True

    def _release(self, tick: int, period_ns: int, cut: bool, deadline_tick: int) -> float:
        """Run one release; returns compute time [ms]."""
        t_ns = tick * period_ns
        self.tick = tick
        self.now_ns = t_ns
        for inp in self._inputs:
            inp.set_cut(t_ns if cut else None, t_ns)
        self._out_stamp_ns = deadline_tick * period_ns if cut else t_ns
        t0 = time.perf_counter()
        try:
            self.step(t_ns)
        except Exception:
            self.log.exception("step failed at tick %d", tick)
            self.exit_code = 1
            self.request_stop()
        dt_ms = (time.perf_counter() - t0) * 1e3
        self.stats.add(t_ns, dt_ms)
        return dt_ms

    def _join_loop(self) -> None:
        sched = self.schedule
        msg = LockstepJoin(
            header=Header(),
            service=self.name,
            rate_hz=self.rate_hz,
            deadline_ticks=sched.deadline_ticks if sched else 0,
        )
        while not self._got_clock.is_set() and not self._stop.is_set():
            msg.header = Header(source=self.name)
            self._join_pub.put(shared_msgs.encode(msg))
            self._got_clock.wait(0.2)

    def _run_follower(self) -> None:
        # The schedule's period comes from the master's first clock; the join carries the
        # deadline in ticks of the default period, recomputed when the clock arrives.
        self.schedule = Schedule.make(self.rate_hz, self.rt.tick_ns, self.deadline_ms)
        threading.Thread(target=self._join_loop, name=f"{self.name}-join", daemon=True).start()
        sched = self.schedule
        while not self._stop.is_set():
            try:
                c = self._clockq.get(timeout=0.2)
            except queue.Empty:
                continue
            if c.period_ns != sched.period_ns:
                sched = self.schedule = Schedule.make(self.rate_hz, c.period_ns, self.deadline_ms)
            if not c.lockstep:
                # real time: take the newest tick; releases skipped in between are misses
                newest = c
                while True:
                    try:
                        newest = self._clockq.get_nowait()
                    except queue.Empty:
                        break
                if newest.tick != c.tick:
                    skipped = len(sched.releases_in(c.tick, newest.tick))
                    self.deadline_misses += skipped
                c = newest
            if c.lockstep:
                for svc, dtick in zip(c.delivered, c.delivered_ticks.tolist()):
                    if svc != self.name:
                        self._wait_done(svc, dtick)
            if c.stop:
                break
            k = c.tick
            if not sched.is_release(k):
                continue
            n = sched.index_at_or_after(k)
            deadline = sched.deadline_of(n)
            dt_ms = self._release(k, c.period_ns, c.lockstep, deadline)
            if c.lockstep:
                done = LockstepDone(
                    header=Header(stamp_ns=deadline * c.period_ns, source=self.name),
                    service=self.name,
                    release_tick=k,
                    deadline_tick=deadline,
                )
                self._done_pub.put(shared_msgs.encode(done))
            elif dt_ms > (deadline - k) * c.period_ns / 1e6:
                self.deadline_misses += 1

    def _run_wall(self) -> None:
        sched = self.schedule = Schedule.make(self.rate_hz, self.rt.tick_ns, self.deadline_ms)
        t_start = time.time_ns()
        base_tick = t_start // sched.period_ns
        n = sched.index_at_or_after(0)
        while not self._stop.is_set():
            k_rel = sched.release_tick(n)
            t_rel = (base_tick + k_rel) * sched.period_ns
            wait = (t_rel - time.time_ns()) / 1e9
            if wait > 0:
                if self._stop.wait(wait):
                    break
            deadline = sched.deadline_of(n)
            dt_ms = self._release(base_tick + k_rel, sched.period_ns, False, base_tick + deadline)
            if dt_ms > (deadline - k_rel) * sched.period_ns / 1e6:
                self.deadline_misses += 1
            # skip releases whose time has already passed
            now_tick = time.time_ns() // sched.period_ns - base_tick
            n_next = sched.index_at_or_after(now_tick + 1) if sched.release_tick(n + 1) <= now_tick else n + 1
            self.deadline_misses += max(0, n_next - n - 1)
            n = n_next

    def _run_master(self) -> None:
        period = self.rt.tick_ns
        lockstep = self.rt.clock == "lockstep"
        self.schedule = Schedule.make(1e9 / period, period, None)
        members: dict[str, Schedule] = {}
        if lockstep:
            expect = [e for e in self.rt.expect if e != self.name]
            t_end = time.monotonic() + self.rt.join_timeout_s
            with self._done_cv:
                while not all(e in self._joins for e in expect):
                    if self._stop.is_set():
                        return
                    if time.monotonic() > t_end:
                        missing = [e for e in expect if e not in self._joins]
                        self.log.error(
                            "lockstep: services never joined within %.0f s: %s",
                            self.rt.join_timeout_s,
                            ", ".join(missing),
                        )
                        self.exit_code = 2
                        return
                    self._done_cv.wait(0.2)
                for e in expect:
                    j = self._joins[e]
                    try:
                        members[e] = Schedule(Schedule.make(j.rate_hz, period).rate_hz, period, j.deadline_ticks)
                    except ScheduleError as exc:
                        self.log.error(
                            "lockstep: %s joined with rate %r Hz, which the %g Hz clock cannot serve: %s",
                            e,
                            j.rate_hz,
                            1e9 / period,
                            exc,
                        )
                        self.exit_code = 2
                        return
            self.log.info(
                "lockstep with %s",
                ", ".join(f"{k} {float(v.rate_hz):g} Hz" for k, v in members.items()) or "no services",
            )
        next_n = {m: 0 for m in members}
        next_deadline = {m: members[m].deadline_of(0) for m in members}
        groups: dict[str, _RateGroup] = {}  # clock/hz/<rate> of every rate that joined
        joins_seen = -1
        bad_rates: set[float] = set()
        end_tick = int(round(self.rt.duration_s * 1e9 / period)) if self.rt.duration_s > 0 else None
        wall0 = time.monotonic_ns()
        late = False
        k = 0
        while True:
            if self._stop.is_set():
                stop = True
            else:
                stop = end_tick is not None and k >= end_tick
            delivered: list[str] = []
            if lockstep:
                for m in list(members):
                    if next_deadline[m] == k:
                        if self._wait_done(m, k):
                            delivered.append(m)
                        elif m in self._dead:
                            self.log.error("lockstep: %s died; continuing without it", m)
                            del members[m]
                            continue
                        next_n[m] += 1
                        next_deadline[m] = members[m].deadline_of(next_n[m])
            else:
                target = wall0 + k * period
                wait = (target - time.monotonic_ns()) / 1e9
                if wait > 0:
                    self._stop.wait(wait)
                    late = False
                elif wait < -period / 1e9:
                    self.deadline_misses += 1
                    if not late:
                        self.late_episodes += 1
                    late = True
                    self.lag_max_ms = max(self.lag_max_ms, -wait * 1e3)
            if not stop:  # after the barrier: a mission/stop visible at k has arrived by now
                self._mission_stop.set_cut(k * period if lockstep else None, k * period)
                ms = self._mission_stop.get()
                if ms is not None:
                    stop = True
                    self.stop_reason = ms.reason or "mission/stop"
                    self.log.info("mission stop from %s at tick %d: %s", ms.header.source, k, self.stop_reason)
            if self._join_count != joins_seen:  # a new rate joined: its clock starts at k
                with self._done_cv:
                    joins_seen = self._join_count
                    rates = {j.rate_hz for j in self._joins.values()}
                for r in rates - bad_rates:
                    try:
                        sched = Schedule.make(r, period)
                    except ScheduleError as exc:  # a join no schedule can serve: counted once, never fatal
                        bad_rates.add(r)
                        self._count_bad("lockstep/join", f"rate {r!r} Hz: {exc}")
                        continue
                    t = topics.clock_for_rate(sched.rate_hz)
                    if t.name not in groups:
                        groups[t.name] = _RateGroup(sched, self._declare_clock_pub(t), k)
            if stop:
                self._publish_clock(k, period, lockstep, delivered, groups, stop=True)
                break
            self._release(k, period, lockstep, k)
            self._publish_clock(k, period, lockstep, delivered, groups, stop=False)
            try:
                self.advance(k * period)
            except Exception:
                self.log.exception("advance failed at tick %d", k)
                self.exit_code = 1
                self._stop.set()
            k += 1
        self.log.info("clock stopped at tick %d (%.3f s of stack time)", k, k * period / 1e9)
        if not lockstep:
            self.log.info(
                "real time: %d ticks more than a period late, in %d episodes; largest lag %.1f ms",
                self.deadline_misses,
                self.late_episodes,
                self.lag_max_ms,
            )

    # ---- health ------------------------------------------------------------------------------

    def _publish_health(self, state: str | None = None) -> None:
        p50, p99, mx, rate = self.stats.summary()
        try:
            detail = json.dumps(self.health_detail(), default=float)
        except Exception as exc:
            detail = json.dumps({"health_detail_error": str(exc)})
        h = Health(
            header=Header(stamp_ns=self.now_ns, source=self.name),
            service=self.name,
            state=state or self.health_state(),
            rate_hz_target=self.rate_hz,
            rate_hz=rate,
            releases=self.stats.releases,
            compute_ms_p50=p50,
            compute_ms_p99=p99,
            compute_ms_max=mx,
            deadline_misses=self.deadline_misses,
            bad_messages=self.bad_messages,
            input_names=[i.topic.name for i in self._inputs],
            input_ages_ms=np.array([i.age_ms() for i in self._inputs], dtype="<f8"),
            stack_time_ns=self.now_ns,
            detail_json=detail,
        )
        self._health_pub.put(shared_msgs.encode(h))

    def _health_loop(self) -> None:
        while not self._stop.wait(self.rt.health_period_s):
            try:
                self._publish_health()
            except Exception as exc:  # health must never take the node down
                self.log.debug("health publish failed: %s", exc)
