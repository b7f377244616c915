"""A follower's ``at_my_rate`` input reads the clock master's copy at its rate; the copies the master
puts are the very bytes of the tick's message."""

from __future__ import annotations

from fractions import Fraction

import pytest

from services.runtime import Node, NodeError, RuntimeConfig
from services.runtime.io import pack_batch, unpack_batch
from shared_msgs import Header, LowState, topics


class _Follower(Node):
    def __init__(self, clock: str, rate_hz: float) -> None:
        super().__init__(RuntimeConfig(clock=clock), name="f", rate_hz=rate_hz)
        self.copy = self.latest(topics.LOW_STATE, pull=True, at_my_rate=True)
        self.full = self.latest(topics.BASE_STATE, pull=True)


@pytest.mark.parametrize("clock", ["lockstep", "follow"])
def test_a_follower_reads_the_copy_at_its_own_rate(clock):
    n = _Follower(clock, 60.0)
    assert n._input_key(n.copy) == "tandem/go2/go2/low_state/hz/60"
    assert n._input_key(n.full) == "tandem/go2/go2/base_state"
    odd = _Follower(clock, 200 / 3)
    assert odd._input_key(odd.copy) == "tandem/go2/go2/low_state/hz/200_3"


def test_on_the_wall_clock_there_is_no_master_and_the_full_stream_is_read():
    n = _Follower("wall", 60.0)
    assert n._input_key(n.copy) == "tandem/go2/go2/low_state"


def test_rate_copy_names_match_the_clock_names():
    for r in (Fraction(60), Fraction(10), Fraction(200, 3)):
        assert topics.rate_copy(topics.SIM_TRUTH, r).name.removeprefix("sim/truth/") == topics.clock_for_rate(
            r
        ).name.removeprefix("clock/")


class _Master(Node):
    def __init__(self) -> None:
        super().__init__(RuntimeConfig(clock="lockstep", clock_master=True), name="m", rate_hz=500.0)
        self.pub = self.publisher(topics.LOW_STATE, rate_copies=True)
        self.other = self.publisher(topics.BASE_STATE)


class _Sess:
    def __init__(self) -> None:
        self.sent: list[tuple[str, bytes]] = []

    def put_for(self, key: str):
        return lambda payload: self.sent.append((key, payload))


class _ZPub:
    def __init__(self) -> None:
        self.puts: list[bytes] = []

    def put(self, payload: bytes) -> None:
        self.puts.append(payload)


def test_the_master_copies_every_message_since_the_rates_previous_release():
    """A rate's first copy is the tick's message; each later one every message put since the rate's
    previous copy, in order, the very bytes put on the full stream; nothing new, nothing sent."""
    m = _Master()
    sess = _Sess()
    m._sess = sess  # type: ignore[assignment]
    z = _ZPub()
    m.pub.bind(z)
    m.other.bind(_ZPub())
    P = 2_000_000
    W = {"go2/low_state"}  # what the followers of the rate asked for

    def put_at(k: int) -> None:
        m._out_stamp_ns = k * P
        m.pub.put(LowState(header=Header(), tick=k))
        m.other.put(topics.BASE_STATE.type(header=Header()))

    for k in range(5, 11):
        put_at(k)
    m._put_rate_copies(10, P, [("clock/hz/60", W), ("clock/hz/10", W)])
    one = pack_batch([z.puts[5]])
    assert sess.sent == [("tandem/go2/go2/low_state/hz/60", one), ("tandem/go2/go2/low_state/hz/10", one)]
    sess.sent.clear()
    for k in (11, 12):
        put_at(k)
    m._put_rate_copies(12, P, [("clock/hz/60", W)])
    assert sess.sent == [("tandem/go2/go2/low_state/hz/60", pack_batch(z.puts[6:8]))]
    sess.sent.clear()
    m._put_rate_copies(13, P, [("clock/hz/60", W)])  # nothing put since: nothing copied
    assert sess.sent == []
    put_at(14)
    m._put_rate_copies(14, P, [("clock/hz/10", W), ("clock/hz/60", {"go2/base_state"})])  # 10 Hz owes 11..14
    assert [unpack_batch(p) for _, p in sess.sent] == [z.puts[6:10]]  # base_state is not rate-copied
    sess.sent.clear()
    put_at(15)
    m._put_rate_copies(15, P, [("clock/hz/10", set())])  # no follower asked: nothing sent
    assert sess.sent == []


def test_a_rate_copy_needs_a_pulled_input():
    class Bad(Node):
        def __init__(self) -> None:
            super().__init__(RuntimeConfig(clock="lockstep"), name="b", rate_hz=60.0)
            self.latest(topics.LOW_STATE, at_my_rate=True)

    with pytest.raises(NodeError, match="pull=True"):
        Bad()


@pytest.mark.parametrize("junk", [b"", b"\xc1", b"\x90", b"\x92\x01\x02", b"\x91\xa3abc", b"\x81\xa1a\x01"])
def test_a_malformed_batch_is_refused_as_a_decode_error(junk):
    from shared_msgs import DecodeError

    with pytest.raises(DecodeError, match="not a batch of messages"):
        unpack_batch(junk)


def test_a_batched_input_decodes_every_message_of_a_sample_and_counts_a_bad_one():
    from services.runtime.freshness import Admission, ArrivalClock
    from services.runtime.io import QueueInput
    from shared_msgs import encode

    bad: list[str] = []
    q = QueueInput(
        topics.BASE_STATE,
        lambda t, why: bad.append(why),
        admission=Admission(ArrivalClock("lockstep"), 2000.0),
        pull=True,
    )
    q.batched = True
    msgs = [encode(topics.BASE_STATE.type(header=Header(stamp_ns=k * 2_000_000, seq=k, source="b"))) for k in range(3)]

    class Smp:
        def __init__(self, b: bytes) -> None:
            self.payload = self
            self._b = b

        def to_bytes(self) -> bytes:
            return self._b

    class Ch:
        def __init__(self, items: list[bytes]) -> None:
            self.items = [Smp(b) for b in items]

        def try_recv(self):
            return self.items.pop(0) if self.items else None

    q.bind_channel(Ch([pack_batch(msgs), b"junk"]))
    q.set_cut(None, 10 * 2_000_000)
    assert [m.header.seq for m in q.drain()] == [0, 1, 2]
    assert len(bad) == 1 and "not a batch of messages" in bad[0]
