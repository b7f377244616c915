"""Health counters and the health message without Zenoh: nothing is swallowed."""

from __future__ import annotations

import json
import logging
import threading
from typing import Any

import pytest

import shared_msgs
from services.runtime.health import HealthCounters, HealthReporter, health_message
from services.runtime.io import LatestInput
from services.runtime.stats import RollingStats
from shared_msgs import Header, topics


class Source:
    now_ns = 4_000_000

    def __init__(self, detail: Any = None) -> None:
        self.detail = detail

    def health_detail(self) -> dict[str, Any]:
        if isinstance(self.detail, Exception):
            raise self.detail
        return self.detail or {"solves": 3}

    def health_state(self) -> str:
        return "degraded"


def test_bad_messages_are_counted_and_logged_first_then_every_thousandth(caplog: pytest.LogCaptureFixture):
    c = HealthCounters(logging.getLogger("svc"))
    with caplog.at_level(logging.WARNING):
        for _ in range(2000):
            c.count_bad("toy/a", "junk")
    assert c.bad_messages == 2000
    assert len(caplog.records) == 5 + 2  # 1..5, 1000, 2000


def test_a_caught_exception_is_logged_with_its_traceback_and_counted(caplog: pytest.LogCaptureFixture):
    c = HealthCounters(logging.getLogger("svc"))
    try:
        raise ValueError("boom")
    except ValueError as exc:
        with caplog.at_level(logging.ERROR):
            c.count_error("step failed at tick 3", exc)
    assert c.internal_errors == 1
    (rec,) = caplog.records
    assert "step failed at tick 3" in rec.getMessage() and rec.exc_info is not None


def test_health_message_carries_counters_inputs_and_detail():
    c = HealthCounters(logging.getLogger("svc"))
    c.deadline_misses, c.bad_messages = 2, 5
    stats = RollingStats()
    stats.add(0, 1.0)
    stats.add(2_000_000, 3.0)
    odom = LatestInput(topics.ODOMETRY, c.count_bad)
    h = health_message(Source(), "svc", 10.0, stats, c, [odom])
    assert (h.service, h.state, h.releases, h.deadline_misses, h.bad_messages) == ("svc", "degraded", 2, 2, 5)
    assert h.input_names == ["perception/odometry"] and h.input_ages_ms.tolist() == [-1.0]
    assert json.loads(h.detail_json) == {
        "solves": 3,
        "internal_errors": 0,
        "late": 0,
        "late_max_ms": 0.0,
        "jitter_ms": {"p50": 0.0, "p99": 0.0, "max": 0.0},
    }
    assert health_message(Source(), "svc", 10.0, stats, c, [], state="stopped").state == "stopped"
    shared_msgs.encode(h)


def test_a_failing_health_detail_is_reported_logged_and_counted():
    c = HealthCounters(logging.getLogger("svc"))
    h = health_message(Source(RuntimeError("no detail")), "svc", 10.0, RollingStats(), c, [])
    d = json.loads(h.detail_json)
    assert (d["health_detail_error"], d["internal_errors"]) == ("no detail", 1)
    assert c.internal_errors == 1


def test_reporter_publishes_periodically_and_survives_a_failing_put():
    c = HealthCounters(logging.getLogger("svc"))
    stop = threading.Event()
    got: list[bytes] = []

    def put(payload: bytes) -> None:
        if not got:
            got.append(b"")
            raise OSError("link down")
        got.append(payload)
        if len(got) >= 3:
            stop.set()

    def build(state: str | None) -> shared_msgs.Health:
        return health_message(Source(), "svc", 10.0, RollingStats(), c, [], state)

    r = HealthReporter(build, put, c, 0.01, stop, "svc")
    r.start()
    assert stop.wait(5.0)
    r.join()
    r.publish("stopped")
    assert c.internal_errors == 1
    last = shared_msgs.decode(got[-1], shared_msgs.Health)
    assert last.state == "stopped" and last.header == Header(stamp_ns=4_000_000, seq=0, source="svc")


def test_late_releases_and_jitter_reach_the_health_detail():
    c = HealthCounters(logging.getLogger("svc"))
    c.count_late(0.25)
    c.count_late(1.5)
    c.count_late(0.75)
    stats = RollingStats()
    # releases 2 ms of stack time apart, started 2.0, 2.5 and 1.9 ms of wall time apart
    for stamp_ms, wall_ms in ((0, 0.0), (2, 2.0), (4, 4.5), (6, 6.4)):
        stats.add_start(stamp_ms * 1_000_000, int(wall_ms * 1e6))
    d = json.loads(health_message(Source(), "svc", 500.0, stats, c, []).detail_json)
    assert d["late"] == 3 and d["late_max_ms"] == 1.5
    assert d["jitter_ms"]["max"] == 0.5 and d["jitter_ms"]["p50"] == 0.1
