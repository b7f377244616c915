"""The barrier's bookkeeping without Zenoh: the done board and the master's members."""

from __future__ import annotations

import logging
import threading
import time

from services.runtime import Schedule
from services.runtime.barrier import LockstepBoard, Members
from shared_msgs import Header, LockstepDone, LockstepJoin

P = 2_000_000
LOG = logging.getLogger("test")


def done(service: str, deadline_tick: int) -> LockstepDone:
    return LockstepDone(header=Header(), service=service, release_tick=0, deadline_tick=deadline_tick)


def join(service: str, rate_hz: float) -> LockstepJoin:
    return LockstepJoin(header=Header(), service=service, rate_hz=rate_hz, deadline_ticks=0)


def test_members_due_at_their_deadlines_in_join_order():
    a, b = Schedule.make(10, P), Schedule.make(60, P, deadline_ms=2)
    m = Members({"b": b, "a": a})
    seen: dict[str, list[int]] = {"a": [], "b": []}
    for k in range(200):
        for name in m.due(k):
            seen[name].append(k)
            m.advance(name)
    assert seen["a"] == [a.deadline_of(n) for n in range(len(seen["a"]))] == [50, 100, 150]
    assert seen["b"] == [b.deadline_of(n) for n in range(len(seen["b"]))]
    assert seen["b"][:3] == [1, 10, 18]  # one tick after each release (deadline_ms = 2)
    assert Members({"b": a, "a": a}).due(50) == ["b", "a"]


def test_a_dropped_member_is_no_longer_due():
    m = Members({"a": Schedule.make(10, P), "b": Schedule.make(10, P)})
    m.drop("a")
    assert m.due(50) == ["b"] and m.describe() == "b 10 Hz"
    m.drop("b")
    assert m.describe() == "no services"


def test_board_keeps_the_newest_done_and_wait_returns_at_once():
    stop = threading.Event()
    board = LockstepBoard(stop, LOG)
    board.on_done(done("a", 50))
    board.on_done(done("a", 10))  # an older one never lowers what was seen
    assert board.wait_done("a", 50)


def test_board_wait_is_released_by_a_done_from_another_thread():
    board = LockstepBoard(threading.Event(), LOG)
    threading.Timer(0.05, board.on_done, args=(done("a", 7),)).start()
    t0 = time.monotonic()
    assert board.wait_done("a", 7)
    assert time.monotonic() - t0 < 0.4  # woken by the done, not by the 0.5 s re-check


def test_board_wait_gives_up_on_a_dead_service_and_on_stop():
    stop = threading.Event()
    board = LockstepBoard(stop, LOG)
    threading.Timer(0.05, board.on_liveliness, args=("a", False)).start()
    assert not board.wait_done("a", 1) and board.is_dead("a")
    board.on_liveliness("a", True)
    assert not board.is_dead("a")

    def stop_now() -> None:
        stop.set()
        board.wake()

    threading.Timer(0.05, stop_now).start()
    t0 = time.monotonic()
    assert not board.wait_done("a", 1)
    assert time.monotonic() - t0 < 0.4


def test_board_joins_and_rates():
    stop = threading.Event()
    board = LockstepBoard(stop, LOG)
    assert board.rates_since(-1) == (0, set())
    board.on_join(join("a", 10.0))
    board.on_join(join("b", 60.0))
    board.on_join(join("a", 10.0))  # repeated until ticks flow
    assert board.rates_since(3) is None
    assert board.rates_since(0) == (3, {10.0, 60.0})
    assert board.wait_joins(["a", "b"], timeout_s=1.0) == []
    assert list(board.joins(["b", "a"])) == ["b", "a"]
    assert board.wait_joins(["a", "c"], timeout_s=0.05) == ["c"]
    stop.set()
    assert board.wait_joins(["c"], timeout_s=1.0) is None
