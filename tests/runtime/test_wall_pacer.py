"""Miss counting on the wall clock, with a fake clock (no waiting, no Zenoh)."""

from __future__ import annotations

import logging
import threading

from services.runtime import Schedule
from services.runtime.health import HealthCounters
from services.runtime.wall_pacer import TickPacer, WallPacer, next_release, overran

P = 2_000_000


def counters() -> HealthCounters:
    return HealthCounters(logging.getLogger("test"))


def test_next_release_skips_the_releases_whose_time_passed():
    s = Schedule.make(10, P)  # releases every 50 ticks
    assert next_release(s, 0, now_tick=10) == 1
    assert next_release(s, 0, now_tick=50) == 2  # release 1's tick has come: it is skipped
    assert next_release(s, 0, now_tick=170) == 4
    assert next_release(s, 3, now_tick=151) == 4


def test_overran_compares_with_the_deadline():
    s = Schedule.make(10, P, deadline_ms=30)  # deadline 15 ticks after the release
    assert not overran(s, 2, 30.0) and overran(s, 2, 30.1)
    assert overran(Schedule.make(10, P), 0, 100.1) and not overran(Schedule.make(10, P), 0, 100.0)


def test_wall_pacer_releases_on_schedule_and_counts_overruns_and_skips():
    s = Schedule.make(10, P)  # every 50 ticks (100 ms)
    wall = [1000 * P]  # the wall clock [ns], at tick 1000
    stop = threading.Event()
    c = counters()
    released: list[int] = []
    compute_ms = [10.0, 120.0, 260.0, 10.0]

    def release(tick: int, period_ns: int, cut: bool, deadline_tick: int) -> float:
        assert not cut and period_ns == P and deadline_tick == tick + 50
        dt = compute_ms[len(released)]
        released.append(tick - 1000)
        wall[0] += int(dt * 1e6)
        if len(released) == len(compute_ms):
            stop.set()
        return dt

    def sleep(seconds: float) -> bool:
        wall[0] += int(seconds * 1e9)
        return stop.is_set()

    WallPacer(s, release, c, stop, now_ns=lambda: wall[0], sleep=sleep).run()
    # 50 overruns (120 ms) past 100's tick: 100 is skipped; 150 overruns (260 ms) past 200 and 250
    assert released == [0, 50, 150, 300]
    assert c.deadline_misses == 2 + 3  # two overruns, three skipped releases


def test_tick_pacer_counts_late_ticks_and_episodes():
    now = [0]
    slept: list[float] = []

    def sleep(s: float) -> None:
        slept.append(s)
        now[0] += int(s * 1e9)

    c = counters()
    pacer = TickPacer(P, c, sleep, now_ns=lambda: now[0])
    pacer.wait_for(0)  # exactly on time: no sleep, no miss
    pacer.wait_for(1)
    assert slept == [0.002] and c.deadline_misses == 0
    now[0] += 10 * P  # a 20 ms stall: tick 2 (due at 4 ms) goes out at 22 ms
    for k in (2, 3, 4, 5):  # each tick goes out at once, still more than a period late
        pacer.wait_for(k)
    assert c.deadline_misses == 4 and c.late_episodes == 1
    assert c.lag_max_ms == 18.0
    now[0] = 12 * P  # caught up (k = 12 is on time): the next lateness is a new episode
    pacer.wait_for(13)
    now[0] += 5 * P
    pacer.wait_for(14)
    assert c.late_episodes == 2 and c.deadline_misses == 5


def test_tick_pacer_counts_every_late_tick_and_keeps_the_worst_lateness():
    now = [0]

    def sleep(s: float) -> None:
        now[0] += int(s * 1e9)

    c = counters()
    pacer = TickPacer(P, c, sleep, now_ns=lambda: now[0])
    pacer.wait_for(0)
    pacer.wait_for(1)  # on time: slept
    assert c.late == 0 and c.late_max_ms == 0.0
    now[0] += P + 500_000  # tick 1's work took 2.5 ms: tick 2 starts 0.5 ms late (late, not a miss)
    pacer.wait_for(2)
    assert c.late == 1 and c.late_max_ms == 0.5 and c.deadline_misses == 0
    now[0] += 3 * P  # then 6 ms more: tick 3 is 6.5 - 2 = 4.5 ms late, a miss too
    pacer.wait_for(3)
    assert c.late == 2 and c.late_max_ms == 4.5 and c.deadline_misses == 1


def test_wall_pacer_counts_a_release_finished_after_its_deadline_as_late():
    s = Schedule.make(10, P, deadline_ms=20)  # deadline 10 ticks (20 ms) after each release
    wall = [1000 * P]
    stop = threading.Event()
    c = counters()
    compute_ms = [5.0, 23.0, 5.0]
    done: list[int] = []

    def release(tick: int, period_ns: int, cut: bool, deadline_tick: int) -> float:
        dt = compute_ms[len(done)]
        done.append(tick)
        wall[0] += int(dt * 1e6)
        if len(done) == len(compute_ms):
            stop.set()
        return dt

    def sleep(seconds: float) -> bool:
        wall[0] += int(seconds * 1e9)
        return stop.is_set()

    WallPacer(s, release, c, stop, now_ns=lambda: wall[0], sleep=sleep).run()
    assert c.late == 1 and abs(c.late_max_ms - 3.0) < 1e-9 and c.deadline_misses == 1
