"""Release schedules on the stack clock (pure integer arithmetic, no clocks).

A service of rate ``r`` [Hz] has release times ``t_n = n / r``. On a tick of period ``P``
[ns] it is *released* at the first tick at or after each release time:
``k_n = ceil(n * 1e9 / (r * P))``. 60 Hz on a 2 ms tick releases at 16 or 18 ms spacing,
60 times per second exactly. Rates are taken as exact rationals (``Fraction``), so 1/3 Hz or
66.666... Hz work without drift.

Logical execution time: a release at tick ``k_n`` makes its outputs visible at its
*deadline* tick, by default the next release ``k_{n+1}``, or ``k_n + deadline_ticks`` when a
shorter deadline is declared (never later than the next release).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from fractions import Fraction

from shared_msgs.errors import TandemError

__all__ = ["Schedule", "ScheduleError", "exact_rate", "Release"]

NS_PER_S = 1_000_000_000

# one release: (tick, period [ns], LET cut?, deadline tick) -> compute time [ms]
Release = Callable[[int, int, bool, int], float]


class ScheduleError(TandemError, ValueError):
    """An impossible rate, period or deadline."""


def exact_rate(rate_hz: float | Fraction) -> Fraction:
    """The exact rational every schedule (and the per-rate clock key) uses for a rate [Hz]."""
    if isinstance(rate_hz, Fraction):
        rate = rate_hz
    else:
        try:
            rate = Fraction(rate_hz).limit_denominator(1_000_000)
        except (ValueError, OverflowError, TypeError):
            raise ScheduleError(f"rate_hz must be a finite number, got {rate_hz!r}") from None
    if rate <= 0:
        raise ScheduleError(f"rate_hz must be positive, got {rate_hz}")
    return rate


@dataclass(frozen=True)
class Schedule:
    """Releases of one service on a tick of ``period_ns``."""

    rate_hz: Fraction
    period_ns: int
    deadline_ticks: int = 0  # 0: next release
    _num: int = field(init=False, repr=False, compare=False)
    _den: int = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        # the integers of release_tick's ratio, taken out of the Fraction once (its numerator and
        # denominator are Python properties: the 500 Hz loops ask for several release ticks a tick)
        object.__setattr__(self, "_num", NS_PER_S * self.rate_hz.denominator)
        object.__setattr__(self, "_den", self.rate_hz.numerator * self.period_ns)

    @classmethod
    def make(cls, rate_hz: float | Fraction, period_ns: int, deadline_ms: float | None = None) -> Schedule:
        rate = exact_rate(rate_hz)
        if period_ns <= 0:
            raise ScheduleError(f"period_ns must be positive, got {period_ns}")
        if rate * period_ns > NS_PER_S:
            raise ScheduleError(f"rate {float(rate)} Hz is faster than the tick ({NS_PER_S / period_ns:g} Hz)")
        dl = 0
        if deadline_ms is not None and deadline_ms > 0:
            dl = max(1, -(-int(round(deadline_ms * 1e6)) // period_ns))
        return cls(rate, period_ns, dl)

    def release_tick(self, n: int) -> int:
        """Tick of release n (ceil(n * 1e9 / (r * P)))."""
        return -(-(n * self._num) // self._den)

    def index_at_or_after(self, tick: int) -> int:
        """Smallest n with release_tick(n) >= tick."""
        if tick <= 0:
            return 0
        # release_tick(n) >= tick  <=>  n * 1e9 * den_r >= (tick - 1) * num_r * P + 1 ... solve directly
        num, den = self._num, self._den
        n = ((tick - 1) * den) // num
        while -(-(n * num) // den) < tick:
            n += 1
        while n > 0 and -(-((n - 1) * num) // den) >= tick:
            n -= 1
        return n

    def is_release(self, tick: int) -> bool:
        return self.release_tick(self.index_at_or_after(tick)) == tick

    def deadline_of(self, n: int) -> int:
        """Tick at which the outputs of release n become visible."""
        nxt = self.release_tick(n + 1)
        if self.deadline_ticks:
            return min(self.release_tick(n) + self.deadline_ticks, nxt)
        return nxt

    def releases_in(self, start_tick: int, end_tick: int) -> list[int]:
        """Release ticks k with start_tick <= k < end_tick."""
        out: list[int] = []
        n = self.index_at_or_after(start_tick)
        while True:
            k = self.release_tick(n)
            if k >= end_tick:
                return out
            out.append(k)
            n += 1
