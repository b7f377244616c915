"""Health: the counters a node keeps, and its ``health/<service>`` message.

:class:`HealthCounters` holds what goes wrong while a node runs: deadline misses, rejected
messages, and the exceptions the runtime caught (in ``step``, ``advance``, ``on_stop``, the
service's health hooks, the Zenoh calls at shutdown). Every caught exception is logged with
its traceback and counted; a node never swallows one. :class:`HealthReporter` publishes the
counters with the compute statistics and the input ages at ``health_period_s`` of wall time
from its own thread, and once more with state ``stopped`` at the end.
"""

from __future__ import annotations

import json
import logging
import threading
from collections.abc import Callable, Sequence
from typing import Any, Protocol

import numpy as np

import shared_msgs
from shared_msgs import Header, Health

from .io import InputBase
from .stats import RollingStats

__all__ = ["HealthCounters", "HealthSource", "HealthReporter", "health_message"]

LOG_FIRST = 5  # log the first few occurrences of a counted event ...
LOG_EVERY = 1000  # ... then every this many


def _worth_logging(count: int) -> bool:
    return count <= LOG_FIRST or count % LOG_EVERY == 0


class HealthCounters:
    """Counters of one node, written by the runtime's threads and read by health and the logs."""

    def __init__(self, log: logging.Logger) -> None:
        self.log = log
        self.deadline_misses = 0  # releases skipped or finished after their deadline
        self.bad_messages = 0  # payloads rejected by the codec or by the service's validation
        self.internal_errors = 0  # exceptions the runtime caught, logged and survived (or stopped on)
        self.late_episodes = 0  # clock master, real time: runs of ticks more than a period late
        self.lag_max_ms = 0.0  # clock master, real time: the largest lag behind the wall clock [ms]
        # real time: releases that finished after their deadline on the wall clock (the clock master:
        # ticks that started after their wall time), and the worst lateness [ms]; 0 in lockstep
        self.late = 0
        self.late_max_ms = 0.0

    def count_late(self, lateness_ms: float) -> None:
        """A release ``lateness_ms`` > 0 after its deadline: counted, the worst kept; logged the first times."""
        self.late += 1
        if lateness_ms > self.late_max_ms:
            self.late_max_ms = lateness_ms
        if _worth_logging(self.late):
            self.log.warning(
                "release %.3f ms late (%d late so far, worst %.3f ms)", lateness_ms, self.late, self.late_max_ms
            )

    def count_bad(self, topic: str, why: str) -> None:
        """A rejected message on ``topic``: counted; logged the first times, then every thousandth."""
        self.bad_messages += 1
        if _worth_logging(self.bad_messages):
            self.log.warning("rejected message on %s (%d so far): %s", topic, self.bad_messages, why)

    def count_error(self, what: str, exc: BaseException) -> None:
        """An exception the runtime caught: counted and logged with its traceback (rate-limited)."""
        self.internal_errors += 1
        if _worth_logging(self.internal_errors):
            self.log.error("%s (%d internal errors so far)", what, self.internal_errors, exc_info=exc)


class HealthSource(Protocol):
    """The node as health sees it: the service's hooks and the stack time of its last release."""

    now_ns: int

    def health_detail(self) -> dict[str, Any]: ...

    def health_state(self) -> str: ...


def health_message(
    source: HealthSource,
    service: str,
    rate_hz: float,
    stats: RollingStats,
    counters: HealthCounters,
    inputs: Sequence[InputBase[Any]],
    state: str | None = None,
) -> Health:
    """The health message of a node now; ``state`` None asks the service (``health_state``)."""
    p50, p99, mx, rate = stats.summary()
    try:
        detail: dict[str, Any] = dict(source.health_detail())
    except Exception as exc:  # a service hook: the error goes into the message, the log and the count
        counters.count_error(f"{service}: health_detail failed", exc)
        detail = {"health_detail_error": str(exc)}
    detail["internal_errors"] = counters.internal_errors
    detail["late"] = counters.late
    detail["late_max_ms"] = round(counters.late_max_ms, 4)
    j50, j99, jmax = stats.jitter_summary()
    detail["jitter_ms"] = {"p50": round(j50, 4), "p99": round(j99, 4), "max": round(jmax, 4)}
    arrival = {i.topic.name: c for i in inputs if any((c := i.admission.counters()).values())}
    if arrival:  # rejected on arrival (future, backwards, replay) and sources restarted, per input
        detail["admission"] = arrival
    dropped = {i.topic.name: n for i in inputs if (n := getattr(i, "dropped", 0))}
    if dropped:  # queue inputs: messages dropped because the queue (or a pulled input's ring) was full
        detail["dropped"] = dropped
    overflows = {i.topic.name: n for i in inputs if (n := i.overflows)}
    if overflows:  # pulled inputs: releases that found the Zenoh ring full (older samples lost unread)
        detail["ring_overflows"] = overflows
    superseded = {i.topic.name: n for i in inputs if (n := getattr(i, "superseded", 0))}
    if superseded:  # pulled latest values in real time: older samples never decoded (a newer one was)
        detail["superseded"] = superseded
    return Health(
        header=Header(stamp_ns=source.now_ns, source=service),
        service=service,
        state=state or source.health_state(),
        rate_hz_target=rate_hz,
        rate_hz=rate,
        releases=stats.releases,
        compute_ms_p50=p50,
        compute_ms_p99=p99,
        compute_ms_max=mx,
        deadline_misses=counters.deadline_misses,
        bad_messages=counters.bad_messages,
        input_names=[i.key_name for i in inputs],  # the key read: a rate copy's (<topic>/hz/<rate>) if so
        input_ages_ms=np.array([i.age_ms() for i in inputs], dtype="<f8"),
        stack_time_ns=source.now_ns,
        detail_json=json.dumps(detail, default=float),
    )


class HealthReporter:
    """Publishes a node's health every ``period_s`` of wall time until ``stop`` is set."""

    def __init__(
        self,
        build: Callable[[str | None], Health],
        put: Callable[[bytes], None],
        counters: HealthCounters,
        period_s: float,
        stop: threading.Event,
        name: str,
    ) -> None:
        self._build = build
        self._put = put
        self._counters = counters
        self._period_s = period_s
        self._stop = stop
        self._thread = threading.Thread(target=self._loop, name=f"{name}-health", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def publish(self, state: str | None = None) -> None:
        """One health message now; a failure is logged and counted, never raised."""
        try:
            self._put(shared_msgs.encode(self._build(state)))
        except Exception as exc:  # health must never take the node down
            self._counters.count_error("health publication failed", exc)

    def join(self, timeout_s: float = 2.0) -> None:
        """Wait for the loop to see ``stop`` (so that it never publishes into a closing session)."""
        if self._thread.is_alive():
            self._thread.join(timeout_s)

    def _loop(self) -> None:
        while not self._stop.wait(self._period_s):
            self.publish()
