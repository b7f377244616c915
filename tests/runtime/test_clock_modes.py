"""The clock master's and a follower's release loops, driven without Zenoh (fake publishers)."""

from __future__ import annotations

import logging
import threading
import time
from collections import defaultdict
from collections.abc import Callable

import numpy as np

import shared_msgs
from services.runtime import RuntimeConfig, Schedule
from services.runtime.barrier import LockstepBoard
from services.runtime.health import HealthCounters
from services.runtime.io import LatestInput
from services.runtime.lockstep_follower import ClockFollower, catch_up
from services.runtime.lockstep_master import ClockMaster, RunEnd
from services.runtime.node import MISSION_STOP_MAX_AGE_MS
from shared_msgs import Clock, Header, LockstepDone, LockstepJoin, MissionStop, topics

P = 2_000_000
LOG = logging.getLogger("test")
EVER = 10**9  # a done "up to tick 10^9": every wait for it passes at once


class Master:
    """A ClockMaster with recording fakes around it."""

    def __init__(self, rates: dict[str, float], duration_s: float = 1.0, **rt_kw: object) -> None:
        self.rt = RuntimeConfig(expect=list(rates), duration_s=duration_s, **rt_kw)  # type: ignore[arg-type]
        self.stop = threading.Event()
        self.board = LockstepBoard(self.stop, LOG)
        self.counters = HealthCounters(LOG)
        self.clocks: dict[str, list[Clock]] = defaultdict(list)
        self.released: list[tuple[int, bool]] = []
        self.advanced: list[int] = []
        self.mission = LatestInput(topics.MISSION_STOP, self.counters.count_bad, max_age_ms=MISSION_STOP_MAX_AGE_MS)
        for name, rate in rates.items():
            self.board.on_join(LockstepJoin(header=Header(), service=name, rate_hz=rate, deadline_ticks=0))

    def deliver_all(self, *names: str) -> None:
        for n in names:
            self.board.on_done(LockstepDone(header=Header(), service=n, release_tick=0, deadline_tick=EVER))

    def put_on(self, t: topics.Topic) -> Callable[[bytes], None]:
        return lambda payload: self.clocks[t.name].append(shared_msgs.decode(payload, Clock))

    def release(self, tick: int, period_ns: int, cut: bool, deadline_tick: int) -> float:
        assert period_ns == P and deadline_tick == tick
        self.released.append((tick, cut))
        return 0.0

    def run(
        self,
        advance: Callable[[int], None] | None = None,
        declare_final: Callable[[topics.Topic], Callable[[bytes], None]] | None = None,
        rate_copies: Callable[[int, int, list[str]], None] | None = None,
    ) -> RunEnd:
        m = ClockMaster(
            "m",
            self.rt,
            self.release,
            advance or self.advanced.append,
            self.mission,
            put_clock=self.put_on(topics.CLOCK),
            declare=self.put_on,
            board=self.board,
            counters=self.counters,
            stop=self.stop,
            log=LOG,
            declare_final=declare_final,
            rate_copies=rate_copies,
        )
        return m.run()


def test_master_publishes_every_tick_and_each_rate_at_its_releases():
    m = Master({"a": 10, "b": 60})
    m.deliver_all("a", "b")
    assert m.run() == RunEnd()
    ticks = [c.tick for c in m.clocks["clock"]]
    assert ticks == list(range(501)) and m.clocks["clock"][-1].stop
    assert [k for k, _ in m.released] == list(range(500)) and all(cut for _, cut in m.released)
    assert m.advanced == [k * P for k in range(500)]
    sa, sb = Schedule.make(10, P), Schedule.make(60, P)
    for c in m.clocks["clock"][:-1]:  # delivered at k: the members whose deadline is k
        want = [n for n, s in (("a", sa), ("b", sb)) if s.is_release(c.tick) and c.tick > 0]
        assert c.delivered == want and c.delivered_ticks.tolist() == [c.tick] * len(want)
    assert [c.tick for c in m.clocks["clock/hz/10"]] == sa.releases_in(0, 500) + [500]
    assert [c.tick for c in m.clocks["clock/hz/60"]] == sb.releases_in(0, 500) + [500]
    c100 = next(c for c in m.clocks["clock/hz/10"] if c.tick == 100)
    assert dict(zip(c100.delivered, c100.delivered_ticks.tolist(), strict=True)) == {"a": 100, "b": 100}


def test_rate_copies_go_out_at_each_rates_releases_just_before_its_clock():
    """The copies of the master's streams for rate r are put at r's release ticks, after the tick's
    release and before r's clock (so in lockstep a follower of r sees them at its release), and never
    at the stop tick (no release there: nothing new to copy)."""
    m = Master({"a": 10, "b": 60})
    m.board.on_join(LockstepJoin(header=Header(), service="b", rate_hz=60, deadline_ticks=0, copies=["go2/low_state"]))
    m.board.on_join(LockstepJoin(header=Header(), service="a", rate_hz=10, deadline_ticks=0, copies=["sim/truth"]))
    m.deliver_all("a", "b")
    events: list[tuple[str, int, tuple[str, ...]]] = []
    rel = m.release

    def release(tick: int, period_ns: int, cut: bool, deadline_tick: int) -> float:
        events.append(("release", tick, ()))
        return rel(tick, period_ns, cut, deadline_tick)

    m.release = release  # type: ignore[method-assign]
    put_on = m.put_on

    def declare(t: topics.Topic) -> Callable[[bytes], None]:
        inner = put_on(t)

        def put(payload: bytes) -> None:
            events.append(("clock", shared_msgs.decode(payload, Clock).tick, (t.name,)))
            inner(payload)

        return put

    m.put_on = declare  # type: ignore[method-assign]
    wanted: dict[str, set[str]] = {}

    def copies(k: int, p: int, due: list[tuple[str, set[str]]]) -> None:
        for name, w in due:
            assert wanted.setdefault(name, w) == w
        events.append(("copies", k, tuple(name for name, _ in due)))

    assert m.run(rate_copies=copies) == RunEnd()
    assert wanted == {"clock/hz/10": {"sim/truth"}, "clock/hz/60": {"go2/low_state"}}
    sa, sb = Schedule.make(10, P), Schedule.make(60, P)
    copies = [(k, names) for kind, k, names in events if kind == "copies"]
    want = [
        (k, tuple(n for n, s in (("clock/hz/10", sa), ("clock/hz/60", sb)) if s.is_release(k)))
        for k in range(500)
        if sa.is_release(k) or sb.is_release(k)
    ]
    assert copies == want
    for i, (kind, k, names) in enumerate(events):
        if kind == "copies":
            assert events[i - 1][:2] == ("release", k) or events[i - 1][0] == "clock"  # after the tick's release
            later = [e for e in events[i + 1 :] if e[0] == "clock" and e[1] == k and e[2][0] != "clock"]
            assert {e[2][0] for e in later} == set(names)  # every clock of those rates comes after the copies
            assert not any(e[0] == "clock" and e[1] == k and e[2][0] in names for e in events[:i])


def test_a_stale_mission_stop_does_not_end_the_run():
    """A zero-stamped stop arriving at 0.6 s (no history to compare it with) is older than the mission
    stop's max age: it does not end the run; a fresh one arriving later does."""
    m = Master({"a": 10})
    m.deliver_all("a")

    def advance(t_ns: int) -> None:
        if t_ns == 300 * P:
            stale = MissionStop(header=Header(stamp_ns=0, source="teleop"), reason="zero-stamped")
            m.mission.on_payload(shared_msgs.encode(stale))
        if t_ns == 400 * P:
            fresh = MissionStop(header=Header(stamp_ns=401 * P, seq=1, source="teleop"), reason="goal reached")
            m.mission.on_payload(shared_msgs.encode(fresh))

    assert m.run(advance) == RunEnd(0, "goal reached")
    assert m.clocks["clock"][-1].tick == 401
    assert m.counters.bad_messages == 1  # the stale stop, counted once though visible for 100 ticks


def test_master_ends_at_the_tick_a_mission_stop_becomes_visible():
    m = Master({"a": 10})
    m.deliver_all("a")
    stop = MissionStop(header=Header(stamp_ns=300 * P, source="teleop"), reason="goal reached")
    m.mission.on_payload(shared_msgs.encode(stop))
    assert m.run() == RunEnd(0, "goal reached")
    assert m.clocks["clock"][-1].tick == 300 and m.clocks["clock"][-1].stop
    assert len(m.released) == 300


def test_master_drops_a_dead_member_and_goes_on():
    m = Master({"a": 10, "b": 10})
    m.deliver_all("a")
    m.board.on_liveliness("b", False)
    assert m.run() == RunEnd()
    assert len(m.released) == 500
    assert m.clocks["clock"][50].delivered == ["a"]


def test_master_gives_up_on_services_that_never_join():
    m = Master({"a": 10}, join_timeout_s=0.05)
    m.rt.expect.append("late")
    assert m.run() == RunEnd(exit_code=2) and not m.released


def test_master_counts_a_join_no_schedule_can_serve_and_goes_on():
    m = Master({"a": 10})
    m.deliver_all("a")
    m.board.on_join(LockstepJoin(header=Header(), service="stray", rate_hz=1e6, deadline_ticks=0))
    assert m.run() == RunEnd()
    assert m.counters.bad_messages == 1 and len(m.released) == 500


def test_a_failing_advance_ends_the_run_with_exit_1():
    m = Master({"a": 10})
    m.deliver_all("a")

    def advance(t_ns: int) -> None:
        if t_ns == 7 * P:
            raise RuntimeError("physics diverged")

    assert m.run(advance) == RunEnd(exit_code=1)
    assert m.counters.internal_errors == 1
    assert m.clocks["clock"][-1].tick == 8 and m.clocks["clock"][-1].stop


def clock(tick: int, lockstep: bool = True, stop: bool = False, delivered: dict[str, int] | None = None) -> Clock:
    d = delivered or {}
    return Clock(
        header=Header(stamp_ns=tick * P),
        tick=tick,
        period_ns=P,
        lockstep=lockstep,
        delivered=list(d),
        delivered_ticks=np.array(list(d.values()), dtype=np.int64),
        stop=stop,
    )


class Follower:
    def __init__(self, rate_hz: float) -> None:
        self.stop = threading.Event()
        self.board = LockstepBoard(self.stop, LOG)
        self.counters = HealthCounters(LOG)
        self.released: list[tuple[int, bool, int]] = []
        self.dones: list[LockstepDone] = []
        self.joins: list[LockstepJoin] = []
        self.f = ClockFollower(
            "f",
            rate_hz,
            None,
            P,
            self.release,
            put_done=lambda b: self.dones.append(shared_msgs.decode(b, LockstepDone)),
            put_join=lambda b: self.joins.append(shared_msgs.decode(b, LockstepJoin)),
            board=self.board,
            counters=self.counters,
            stop=self.stop,
            log=LOG,
        )

    def release(self, tick: int, period_ns: int, cut: bool, deadline_tick: int) -> float:
        self.released.append((tick, cut, deadline_tick))
        return 0.0


def test_follower_releases_at_its_ticks_after_the_dones_and_announces_its_own():
    f = Follower(10)
    f.board.on_done(LockstepDone(header=Header(), service="x", release_tick=0, deadline_tick=100))
    for k in (0, 50, 100):
        f.f.on_clock(clock(k, delivered={"x": k, "f": k}))
    f.f.on_clock(clock(120, delivered={"x": 100}))  # not a release tick of 10 Hz: waits, no release
    f.f.on_clock(clock(150, stop=True))
    f.f.run()
    assert f.released == [(0, True, 50), (50, True, 100), (100, True, 150)]
    assert [(d.release_tick, d.deadline_tick, d.header.stamp_ns) for d in f.dones] == [
        (0, 50, 50 * P),
        (50, 100, 100 * P),
        (100, 150, 150 * P),
    ]
    assert f.counters.deadline_misses == 0


def test_follower_in_real_time_skips_to_the_newest_clock_and_counts_the_skipped():
    f = Follower(10)
    for k in (0, 50, 100, 150):
        f.f.on_clock(clock(k, lockstep=False))
    f.f.on_clock(clock(200, lockstep=False, stop=True))
    f.f.run()  # the whole queue is behind: straight to the stop clock
    assert f.released == [] and f.counters.deadline_misses == 4
    assert not f.dones


def test_follower_rejects_a_clock_whose_lists_disagree():
    f = Follower(10)
    bad = clock(0)
    bad.delivered = ["x"]
    f.f.on_clock(bad)
    assert f.counters.bad_messages == 1 and f.f.clocks.empty() and not f.f.got_clock.is_set()


def test_catch_up_takes_the_last_queued_clock():
    import queue

    q: queue.SimpleQueue[Clock] = queue.SimpleQueue()
    first = clock(0)
    assert catch_up(first, q) is first
    for k in (50, 100):
        q.put(clock(k))
    assert catch_up(first, q).tick == 100 and q.empty()


def test_follower_rejects_forged_stop_clocks_and_runs_on():
    """A stop clock stamped in the far future, with a zero stamp, replayed, or with a stamp that is not
    its tick's stack time never stops the follower; each is counted as bad."""
    f = Follower(10)
    f.board.on_done(LockstepDone(header=Header(), service="x", release_tick=0, deadline_tick=10**6))
    f.f.on_clock(clock(0, delivered={"x": 0}))
    f.f.on_clock(clock(50, delivered={"x": 50}))
    far = clock(2**62 // P, stop=True)  # stamp and tick consistent, 2^62 ns ahead
    zero = clock(0, stop=True)  # a zero stamp: not after the previous clock
    replay = clock(50, stop=True)  # the previous tick again
    odd = clock(60, stop=True)
    odd.header = Header(stamp_ns=2**62)  # a stamp that is not the tick's stack time
    for c in (far, zero, replay, odd):
        f.f.on_clock(c)
    assert f.counters.bad_messages == 4
    f.f.on_clock(clock(100, delivered={"x": 100}))
    f.f.on_clock(clock(150, stop=True))
    f.f.run()
    assert [r[0] for r in f.released] == [0, 50, 100]  # released on, stopped by the master's own stop only


def test_follower_in_real_time_counts_a_release_past_its_deadline_as_late():
    """10 Hz: the deadline is the next release, 100 ms after the clock's arrival; the second release takes
    150 ms: late by about 50 ms (counted once, the worst kept) and a miss; the first is on time."""
    f = Follower(10)
    compute_s = [0.0, 0.15]

    def release(tick: int, period_ns: int, cut: bool, deadline_tick: int) -> float:
        dt = compute_s[len(f.released)]
        time.sleep(dt)
        f.released.append((tick, cut, deadline_tick))
        return dt * 1e3

    f.f._release = release
    runner = threading.Thread(target=f.f.run)
    runner.start()
    try:
        for n, k in enumerate((0, 50)):
            f.f.on_clock(clock(k, lockstep=False))
            t_end = time.monotonic() + 10
            while len(f.released) <= n and time.monotonic() < t_end:
                time.sleep(0.001)
        f.f.on_clock(clock(100, lockstep=False, stop=True))
    finally:
        runner.join(10)
        f.stop.set()
    assert [r[0] for r in f.released] == [0, 50]
    assert f.counters.late == 1 and f.counters.late_max_ms >= 49.0
    assert f.counters.deadline_misses == 1


def test_the_stop_clock_goes_out_on_the_final_publishers_declared_when_each_clock_starts():
    """Real time drops a message a full queue cannot take; the stop clock has no successor, so it
    goes out on the ``declare_final`` publishers (BLOCK in the node), declared ahead of the stop."""
    m = Master({"a": 10, "b": 60}, clock="follow")
    m.deliver_all("a", "b")
    final: dict[str, list[Clock]] = defaultdict(list)
    declared_at: dict[str, int] = {}

    def declare_final(t: topics.Topic) -> Callable[[bytes], None]:
        declared_at[t.name] = len(m.clocks["clock"])  # clocks sent before this declaration
        return lambda payload: final[t.name].append(shared_msgs.decode(payload, Clock))

    assert m.run(declare_final=declare_final) == RunEnd()
    assert sorted(final) == ["clock", "clock/hz/10", "clock/hz/60"]
    for name, got in final.items():
        assert [c.stop for c in got] == [True], name  # the stop, and only it
        assert not any(c.stop for c in m.clocks[name]), name  # never on the ordinary publisher
        assert declared_at[name] <= 1, name  # declared at start (tick 0), not at the stop


def test_in_real_time_tick_0_waits_for_the_expected_joins():
    """A service still starting when the clock starts would miss the run's start: the real-time
    master starts at the last expected join, or after the join timeout with a warning."""
    m = Master({"a": 10}, clock="follow", duration_s=0.02)
    m.rt.expect.append("late")
    threading.Timer(
        0.3, lambda: m.board.on_join(LockstepJoin(header=Header(), service="late", rate_hz=10, deadline_ticks=0))
    ).start()
    t0 = time.monotonic()
    assert m.run() == RunEnd()
    assert time.monotonic() - t0 >= 0.3 and len(m.released) == 10
    never = Master({"a": 10}, clock="follow", duration_s=0.02, join_timeout_s=0.2)
    never.rt.expect.append("absent")
    assert never.run() == RunEnd() and len(never.released) == 10  # started anyway: a robot's clock never hangs
    stopped = Master({"a": 10}, clock="follow", join_timeout_s=30.0)
    stopped.rt.expect.append("absent")
    stopped.stop.set()
    assert stopped.run() == RunEnd() and not stopped.released
