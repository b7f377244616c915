"""The one timing harness of every bench: warm-up, wall and thread-CPU time, percentiles, JSON.

A bench times *ours* and its *baseline* on the same inputs in the same run (the machines
are noisy: only figures taken side by side compare) and reports the headline keys every
bench shares (``median_ms``, ``p99_ms``, ``baseline_median_ms``, ``ratio``)::

    ours = Timer("ours", warmup=20)
    base = Timer("baseline", warmup=2)
    for x in inputs:
        with ours:
            solve(x)
        with base:
            reference(x)
    out = headline(ours, base) | {"my_key": ...}
    emit(out, as_json=args.json, table=lambda: print_table([ours, base]))

Or, for a function of one input: ``time_calls(fn, inputs, warmup=5)``. Times are [ms].
"""

from __future__ import annotations

import json
import os
import sys
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from types import TracebackType
from typing import Any

import numpy as np

__all__ = ["Timer", "Stats", "stats", "time_calls", "headline", "emit", "print_table", "machine"]


@dataclass(frozen=True)
class Stats:
    """Summary of a list of durations [ms]."""

    n: int
    median_ms: float
    p99_ms: float
    max_ms: float
    min_ms: float
    mean_ms: float

    def as_dict(self, prefix: str = "") -> dict[str, float | int]:
        return {
            f"{prefix}median_ms": self.median_ms,
            f"{prefix}p99_ms": self.p99_ms,
            f"{prefix}max_ms": self.max_ms,
            f"{prefix}min_ms": self.min_ms,
            f"{prefix}mean_ms": self.mean_ms,
            f"{prefix}n": self.n,
        }


def stats(samples_ms: Iterable[float]) -> Stats:
    """Median, p99, max, min and mean of durations [ms]; NaN for an empty list."""
    x = np.asarray(list(samples_ms), dtype=float)
    if x.size == 0:
        nan = float("nan")
        return Stats(0, nan, nan, nan, nan, nan)
    return Stats(
        n=int(x.size),
        median_ms=float(np.median(x)),
        p99_ms=float(np.percentile(x, 99)),
        max_ms=float(np.max(x)),
        min_ms=float(np.min(x)),
        mean_ms=float(np.mean(x)),
    )


@dataclass
class Timer:
    """Context manager that records wall and thread-CPU time per use, after ``warmup`` uses."""

    name: str
    warmup: int = 0
    wall_ms: list[float] = field(default_factory=list)
    cpu_ms: list[float] = field(default_factory=list)
    _uses: int = 0
    _t0: float = 0.0
    _c0: float = 0.0

    def __enter__(self) -> Timer:
        self._c0 = time.thread_time()
        self._t0 = time.perf_counter()
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        wall = 1e3 * (time.perf_counter() - self._t0)
        cpu = 1e3 * (time.thread_time() - self._c0)
        self._uses += 1
        if self._uses > self.warmup:
            self.wall_ms.append(wall)
            self.cpu_ms.append(cpu)

    def add(self, wall_ms: float, cpu_ms: float = float("nan")) -> None:
        """Record a duration measured elsewhere (e.g. a solver's own ``solve_ms``); no warm-up skip."""
        self.wall_ms.append(float(wall_ms))
        self.cpu_ms.append(float(cpu_ms))

    @property
    def wall(self) -> Stats:
        return stats(self.wall_ms)

    @property
    def cpu(self) -> Stats:
        return stats(c for c in self.cpu_ms if c == c)


def time_calls(
    fn: Callable[[Any], Any], inputs: Iterable[Any], warmup: int = 0, name: str = ""
) -> tuple[Timer, list[Any]]:
    """Call ``fn`` on every input in order, timing each call; returns the timer and the results."""
    t = Timer(name or getattr(fn, "__name__", "fn"), warmup=warmup)
    out = []
    for x in inputs:
        with t:
            r = fn(x)
        out.append(r)
    return t, out


def headline(ours: Timer, baseline: Timer) -> dict[str, Any]:
    """The keys every bench's JSON has: ours' wall median/p99, the baseline's median, ratio = baseline / ours."""
    o, b = ours.wall, baseline.wall
    oc, bc = ours.cpu, baseline.cpu
    return {
        "median_ms": o.median_ms,
        "p99_ms": o.p99_ms,
        "max_ms": o.max_ms,
        "baseline_median_ms": b.median_ms,
        "baseline_p99_ms": b.p99_ms,
        "ratio": b.median_ms / o.median_ms if o.median_ms > 0 else float("nan"),
        "cpu_median_ms": oc.median_ms,
        "cpu_p99_ms": oc.p99_ms,
        "baseline_cpu_median_ms": bc.median_ms,
        "baseline_cpu_p99_ms": bc.p99_ms,
    }


def machine() -> dict[str, Any]:
    """What the figures were taken on: cores and load average (the machines are shared)."""
    try:
        load = os.getloadavg()[0]
    except OSError:
        load = float("nan")
    return {"cpu_count": os.cpu_count(), "load_average_1min": load}


def print_table(timers: Iterable[Timer], unit: str = "ms") -> None:
    """One line per timer: wall median / p99 / max, thread CPU median / p99 [ms]."""
    print(f"{'':28s} {'median':>9s} {'p99':>9s} {'max':>9s}   {'cpu median':>10s} {'cpu p99':>9s}  [{unit}]")
    for t in timers:
        w, c = t.wall, t.cpu
        print(f"{t.name:28s} {w.median_ms:9.3f} {w.p99_ms:9.3f} {w.max_ms:9.3f}   {c.median_ms:10.3f} {c.p99_ms:9.3f}")


def emit(result: dict[str, Any], as_json: bool, table: Callable[[], None] | None = None) -> None:
    """``--json``: one JSON object on stdout and nothing else; otherwise the bench's table."""
    if as_json:
        print(json.dumps(result, default=float))
        sys.stdout.flush()
    elif table is not None:
        table()
    else:
        for k, v in result.items():
            print(f"{k:32s} {v}")
