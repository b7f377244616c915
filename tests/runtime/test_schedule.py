"""Release schedules: exact counts, LET deadlines, no drift."""

from __future__ import annotations

from fractions import Fraction

import pytest

from services.runtime import Schedule, ScheduleError

P = 2_000_000


@pytest.mark.parametrize("rate,count", [(10, 20), (60, 120), (500, 1000), (50, 100), (1, 2)])
def test_release_counts_over_two_seconds(rate, count):
    s = Schedule.make(rate, P)
    assert len(s.releases_in(0, 1000)) == count


def test_60hz_spacing_is_16_or_18_ms():
    s = Schedule.make(60, P)
    ticks = s.releases_in(0, 5000)
    gaps = {b - a for a, b in zip(ticks, ticks[1:], strict=False)}
    assert gaps == {8, 9}
    assert len(ticks) == 600  # 60 per second exactly over 10 s


def test_deadlines():
    s = Schedule.make(10, P, deadline_ms=30)
    assert s.release_tick(3) == 150 and s.deadline_of(3) == 165
    w = Schedule.make(500, P, deadline_ms=2)
    assert w.deadline_of(7) == 8
    d = Schedule.make(60, P)
    assert [d.deadline_of(n) for n in range(3)] == [9, 17, 25]


def test_index_and_is_release_agree():
    for rate in (7, 10, 33.3, 60, 125, 500, Fraction(1, 3)):
        s = Schedule.make(rate, P)
        rel = set(s.releases_in(0, 3000))
        assert {k for k in range(3000) if s.is_release(k)} == rel
        for k in range(0, 3000, 7):
            n = s.index_at_or_after(k)
            assert s.release_tick(n) >= k and (n == 0 or s.release_tick(n - 1) < k)


def test_bad_rates_rejected():
    with pytest.raises(ScheduleError, match="faster than the tick"):
        Schedule.make(1000, P)
    with pytest.raises(ScheduleError, match="positive"):
        Schedule.make(0, P)


def test_release_ticks_are_the_exact_ceiling():
    """release_tick(n) = ceil(n * 1e9 / (r * P)) in exact rationals, and index_at_or_after inverts it."""
    import math

    for rate in (1, 7, 10, 33.3, 50, 60, 125, 499, 500, Fraction(1, 3), Fraction(200, 3)):
        for period in (1_000_000, 2_000_000, 2_500_000):
            if Fraction(rate) * period > 1_000_000_000:
                continue
            s = Schedule.make(rate, period)
            r = s.rate_hz
            for n in (0, 1, 2, 3, 59, 60, 61, 1000, 123_457, 10**9 + 7):
                assert s.release_tick(n) == math.ceil(Fraction(n * 1_000_000_000) / (r * period))
                k = s.release_tick(n)
                assert s.index_at_or_after(k) == n and s.is_release(k)
