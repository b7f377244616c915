"""Pulled inputs: samples wait in a Zenoh ring and are taken on the node's thread at the release,
decoded, admitted and made visible exactly as a callback would (real router, real sessions)."""

from __future__ import annotations

import logging
import time
from typing import Any

import numpy as np
import pytest
import zenoh

import shared_msgs
from services.runtime import LatestInput, Publisher, QueueInput, RuntimeConfig
from services.runtime.health import HealthCounters
from services.runtime.session import StackSession
from shared_msgs import Header, topics

KEY = "tandem/test/go2/low_state"


def _state(q0: float) -> Any:
    return shared_msgs.LowState(
        header=Header(),
        q=np.full(12, q0),
        dq=np.zeros(12),
        tau_est=np.zeros(12),
        imu_quat=np.array([1.0, 0, 0, 0]),
        gyro=np.zeros(3),
        accel=np.zeros(3),
        foot_force=np.zeros(4),
    )


def _wait_for(inp: LatestInput[Any] | QueueInput[Any], cut_ns: int, n: int) -> None:
    t_end = time.monotonic() + 10
    while inp.received + inp.bad < n and time.monotonic() < t_end:
        inp.set_cut(cut_ns, cut_ns)
        time.sleep(0.02)


@pytest.fixture
def sessions(router):
    """(counters, receiving session, sending session) on the test router, closed afterwards."""
    rt = RuntimeConfig(connect=[router.endpoint])
    counters = HealthCounters(logging.getLogger("pull"))
    recv = StackSession(rt, counters)
    send = StackSession(rt, counters)
    try:
        yield counters, recv, send
    finally:
        recv.close()
        send.close()


def test_pulled_input_gives_what_a_callback_would_in_lockstep(sessions):
    counters, recv, send = sessions
    pulled: LatestInput[Any] = LatestInput(topics.LOW_STATE, counters.count_bad, pull=True)
    pushed: LatestInput[Any] = LatestInput(topics.LOW_STATE, counters.count_bad)
    pulled.bind_channel(recv.subscribe_pull(KEY, pulled.ring))
    recv.subscribe(KEY, pushed.on_payload)
    time.sleep(0.5)
    stamp = [0]
    pub: Publisher[Any] = Publisher(topics.LOW_STATE, send.publisher(KEY), "bridge", lambda: stamp[0])
    for k in range(5):  # ticks 0..4 of 2 ms
        stamp[0] = k * 2_000_000
        pub.put(_state(float(k)))
    send.publisher(KEY).put(b"not a message")
    _wait_for(pushed, 4_000_000, 6)
    _wait_for(pulled, 4_000_000, 6)
    assert pulled.received == pushed.received == 5 and pulled.bad == pushed.bad == 1
    for cut in (0, 4_000_000, 8_000_000):  # LET: at tick 2 (4 ms) the message stamped 4 ms, not later
        pulled.set_cut(cut, cut)
        pushed.set_cut(cut, cut)
        a, b = pulled.get(), pushed.get()
        assert a is not None and b is not None
        assert a.header.stamp_ns == b.header.stamp_ns == min(cut, 8_000_000) and float(a.q[0]) == b.q[0]
    assert pulled.pull_now() == 0  # the ring is empty once taken


def test_a_pulled_queue_counts_what_its_full_ring_dropped(sessions):
    counters, recv, send = sessions
    q: QueueInput[Any] = QueueInput(topics.LOW_STATE, counters.count_bad, maxlen=4, pull=True)
    q.ring = 4  # a ring as small as the queue, to make it overflow
    q.bind_channel(recv.subscribe_pull(KEY, q.ring))
    time.sleep(0.5)
    stamp = [0]
    pub: Publisher[Any] = Publisher(topics.LOW_STATE, send.publisher(KEY), "bridge", lambda: stamp[0])
    pub.put(_state(0.0))
    _wait_for(q, 0, 1)
    assert [m.header.seq for m in q.drain()] == [0]
    for k in range(1, 11):  # ten more before the next release: the ring keeps the newest four
        stamp[0] = k * 2_000_000
        pub.put(_state(float(k)))
    time.sleep(1.0)
    q.set_cut(None, 20_000_000)
    assert [m.header.seq for m in q.drain()] == [7, 8, 9, 10]
    assert q.dropped == 6  # from the seq gap
    assert q.overflows == 1 and q.bad == 1  # the release found the ring full: said, not silent


def test_in_real_time_a_pulled_latest_value_decodes_only_the_newest_it_can_admit(sessions):
    from services.runtime.freshness import Admission, ArrivalClock

    counters, recv, send = sessions
    clock = ArrivalClock("paced")
    clock.on_tick(0)
    inp: LatestInput[Any] = LatestInput(
        topics.LOW_STATE, counters.count_bad, pull=True, admission=Admission(clock, 50.0)
    )
    inp.bind_channel(recv.subscribe_pull(KEY, inp.ring))
    time.sleep(0.5)
    stamp = [0]
    pub: Publisher[Any] = Publisher(topics.LOW_STATE, send.publisher(KEY), "bridge", lambda: stamp[0])
    for k in range(6):
        stamp[0] = k * 2_000_000
        pub.put(_state(float(k)))
    send.publisher(KEY).put(b"garbage last")  # the newest sample is bad: the one before it is used
    time.sleep(1.0)
    assert inp.pull_now() == 7
    got = inp.get()
    assert got is not None and got.header.seq == 5
    assert inp.bad == 1 and inp.received == 1 and inp.superseded == 5  # five never decoded


def test_a_flood_between_two_releases_is_read_and_counted_whole(sessions):
    """Ten thousand malformed messages and one real one between two releases, on the ring a pulled
    input gets by default: every malformed one is read and counted, the real one is used."""
    counters, recv, send = sessions
    q: QueueInput[Any] = QueueInput(topics.LOW_STATE, counters.count_bad, maxlen=50, pull=True)
    inp: LatestInput[Any] = LatestInput(topics.LOW_STATE, counters.count_bad, depth=8, pull=True)
    q.bind_channel(recv.subscribe_pull(KEY, q.ring))
    inp.bind_channel(recv.subscribe_pull(KEY, inp.ring))
    time.sleep(0.5)
    raw = send.zenoh.declare_publisher(KEY, congestion_control=zenoh.CongestionControl.BLOCK)
    rng = np.random.default_rng(3)
    for _ in range(10_000):
        raw.put(rng.bytes(int(rng.integers(1, 200))))
    pub: Publisher[Any] = Publisher(topics.LOW_STATE, raw, "bridge", lambda: 0)
    pub.put(_state(1.0))
    t_end = time.monotonic() + 20
    while q.bad + q.received < 10_001 and time.monotonic() < t_end:
        time.sleep(0.2)
        q.set_cut(0, 0)
        inp.set_cut(0, 0)
    assert q.bad == 10_000 and q.received == 1 and q.overflows == 0
    assert inp.bad == 10_000 and inp.received == 1 and inp.overflows == 0
    got = inp.get()
    assert got is not None and float(got.q[0]) == 1.0
    assert [float(m.q[0]) for m in q.drain()] == [1.0]
