"""Admission and freshness on the receiver's clock, without Zenoh: future, backwards, replay,
restart, arrival-based age, lockstep unchanged."""

from __future__ import annotations

import numpy as np
import pytest

import shared_msgs
from services.runtime import RuntimeConfig, RuntimeConfigError
from services.runtime.freshness import Admission, ArrivalClock, SourceHistory
from services.runtime.io import LatestInput, QueueInput
from shared_msgs import Header, LowCmd, topics

MS = 1_000_000


class Clocks:
    """Hand-driven wall and monotonic clocks [ns]."""

    def __init__(self) -> None:
        self.wall = 1_700_000_000 * 10**9
        self.mono = 5 * 10**9

    def advance_ms(self, ms: float) -> None:
        self.wall += int(ms * MS)
        self.mono += int(ms * MS)


def low_cmd(stamp_ns: int, seq: int, source: str = "wbc") -> bytes:
    return shared_msgs.encode(
        LowCmd(
            header=Header(stamp_ns=stamp_ns, seq=seq, source=source),
            q=np.zeros(12),
            dq=np.zeros(12),
            kp=np.full(12, 20.0),
            kd=np.ones(12),
            tau=np.zeros(12),
        )
    )


class Bad:
    def __init__(self) -> None:
        self.why: list[str] = []

    def __call__(self, topic: str, why: str) -> None:
        self.why.append(f"{topic}: {why}")


def paced_input(clk: Clocks, tolerance_ms: float = 50.0) -> tuple[LatestInput[LowCmd], Bad, ArrivalClock]:
    ac = ArrivalClock("paced", wall_ns=lambda: clk.wall, mono_ns=lambda: clk.mono)
    bad = Bad()
    inp: LatestInput[LowCmd] = LatestInput(topics.LOW_CMD, bad, max_age_ms=50.0, admission=Admission(ac, tolerance_ms))
    return inp, bad, ac


# ---- the pure rules ---------------------------------------------------------------------------


def test_history_rejects_backwards_and_replays_and_counts_a_restart():
    h = SourceHistory()
    assert h.check("wbc", 10, 0) is None
    h.accept("wbc", 10, 0)
    assert h.check("wbc", 12, 1) is None
    h.accept("wbc", 12, 1)
    back = h.check("wbc", 11, 2)
    assert back is not None and back.kind == "backwards" and "'wbc'" in back.why
    dup = h.check("wbc", 12, 1)
    assert dup is not None and dup.kind == "replay"
    assert h.check("wbc", 12, 2) is None  # two messages of one release: same stamp, next seq
    assert h.check("planner", 0, 0) is None  # another source has its own history
    assert h.accept("wbc", 20, 0) is True  # seq back to 0 with a newer stamp: a restarted source
    assert h.restarts == 1
    assert h.check("wbc", 12, 5) is not None  # the old session's messages stay out


def test_history_forgets_the_least_recently_heard_source_beyond_its_bound():
    h = SourceHistory(max_sources=3)
    for i, s in enumerate("abcd"):
        h.accept(s, 100 + i, 0)
    assert h.check("a", 0, 0) is None  # forgotten
    assert h.check("d", 0, 0) is not None


def test_admission_rejects_a_future_stamp_without_touching_the_history():
    ac = ArrivalClock("lockstep")
    adm = Admission(ac, 50.0)
    ac.on_tick(1_000 * MS)
    far = adm.admit("wbc", 2**62, 7, ac.now() or 0)
    assert far is not None and far.kind == "future" and "ahead" in far.why and "tolerance 50 ms" in far.why
    assert adm.admit("wbc", 1_050 * MS, 0, 1_000 * MS) is None  # at the tolerance: admitted
    assert adm.admit("wbc", 1_050 * MS + 1, 1, 1_000 * MS) is not None
    # the rejected 2^62 never became the source's newest: the next honest message passes
    assert adm.admit("wbc", 1_002 * MS, 1, 1_002 * MS) is not None  # ...but 1_050 did: backwards
    assert adm.admit("wbc", 1_052 * MS, 2, 1_052 * MS) is None
    assert adm.counters() == {"future": 2, "backwards": 1, "replay": 0, "restarts": 0}


def test_arrival_clock_kinds():
    clk = Clocks()
    paced = ArrivalClock("paced", wall_ns=lambda: clk.wall, mono_ns=lambda: clk.mono)
    assert paced.now() is None  # real time: unknown until the first tick
    paced.on_tick(40 * MS)
    clk.advance_ms(7)
    assert paced.now() == 47 * MS
    paced.on_tick(20 * MS)  # an older tick teaches nothing
    assert paced.now() == 47 * MS
    clk.advance_ms(53 + 30)  # tick 100 ms was due 53 ms later and is handled 30 ms after that
    paced.on_tick(100 * MS)  # (the receive thread waited for the GIL): it does not pull the
    assert paced.now() == 130 * MS  # estimate back
    lock = ArrivalClock("lockstep", mono_ns=lambda: clk.mono)
    assert lock.now() == 0
    lock.on_tick(40 * MS)
    clk.advance_ms(500)
    assert lock.now() == 40 * MS  # lockstep: no wall time in it
    wall = ArrivalClock("wall", wall_ns=lambda: clk.wall)
    assert wall.now() == clk.wall


def test_a_burst_after_a_late_tick_is_not_taken_for_future_stamps():
    """A 10 Hz service computes for 100 ms holding the GIL: the clock of tick k and the 50 base
    states stamped after it are handled in one burst. Each must pass."""
    clk = Clocks()
    inp, bad, ac = paced_input(clk)
    for k in range(3):  # ticks handled on time: stack time = monotonic - 5 s
        clk.mono = 5 * 10**9 + k * 100 * MS
        ac.on_tick(k * 100 * MS)
    clk.mono = 5 * 10**9 + 300 * MS + 100 * MS  # tick 300 ms, handled 100 ms late ...
    ac.on_tick(300 * MS)
    for i in range(50):  # ... with the base states of the 100 ms after it, in the same burst
        inp.on_payload(low_cmd(300 * MS + 2 * MS * i, i))
    assert bad.why == []


def test_effective_time_is_the_earlier_of_stamp_and_arrival_except_in_lockstep():
    clk = Clocks()
    rt = Admission(ArrivalClock("paced", mono_ns=lambda: clk.mono), 50.0)
    assert rt.effective_ns(100, 80) == 80
    assert rt.effective_ns(60, 80) == 60
    ls = Admission(ArrivalClock("lockstep"), 1000.0)
    assert ls.effective_ns(100, 80) == 100


# ---- the inputs -------------------------------------------------------------------------------


def test_a_command_stamped_2_62_is_rejected_and_the_last_valid_one_goes_stale_on_time():
    clk = Clocks()
    inp, bad, ac = paced_input(clk)
    inp.set_cut(None, 0)  # the first release at tick 0
    inp.on_payload(low_cmd(0, 0))
    clk.advance_ms(2)
    inp.on_payload(low_cmd(2**62, 1))  # a forged future stamp
    assert len(bad.why) == 1 and "ahead of the receiver's stack time" in bad.why[0] and "go2/low_cmd" in bad.why[0]
    for ms in (10, 30, 50):
        clk.mono = 5 * 10**9 + ms * MS
        inp.set_cut(None, ms * MS)
        got = inp.get()
        assert inp.fresh() and got is not None and got.header.seq == 0
    clk.mono = 5 * 10**9 + 52 * MS
    inp.set_cut(None, 52 * MS)
    assert not inp.fresh()  # 50 ms after the last valid command received, whatever was sent since
    assert inp.admission.counters()["future"] == 1


def test_a_stamp_slightly_ahead_cannot_make_a_message_fresher_than_its_arrival():
    clk = Clocks()
    inp, bad, ac = paced_input(clk)
    inp.set_cut(None, 100 * MS)
    inp.on_payload(low_cmd(140 * MS, 0))  # 40 ms ahead: within the tolerance, admitted
    assert bad.why == []
    inp.set_cut(None, 151 * MS)
    clk.advance_ms(51)
    assert inp.age_ms() == pytest.approx(51.0)  # from its arrival at 100 ms, not its stamp at 140
    assert not inp.fresh()


def test_a_delayed_message_is_as_old_as_its_stamp():
    clk = Clocks()
    inp, _, ac = paced_input(clk)
    inp.set_cut(None, 200 * MS)
    inp.on_payload(low_cmd(100 * MS, 0))  # arrives 100 ms after it was stamped
    assert inp.age_ms() == pytest.approx(100.0) and not inp.fresh()


def test_zero_stamped_and_replayed_commands_do_not_keep_an_input_fresh():
    clk = Clocks()
    inp, bad, ac = paced_input(clk)
    inp.set_cut(None, 1_000 * MS)
    good = low_cmd(1_000 * MS, 5)
    inp.on_payload(good)
    for i in range(30):  # 60 ms of replays of the last good command, and zero stamps of its source
        clk.advance_ms(2)
        inp.on_payload(good)
        inp.on_payload(low_cmd(0, 6 + i))
    inp.set_cut(None, 1_060 * MS)
    assert not inp.fresh()
    assert inp.admission.counters() == {"future": 0, "backwards": 30, "replay": 30, "restarts": 0}
    assert len(bad.why) == 60


def test_an_intruder_with_its_own_zero_stamps_gets_a_stale_input_not_a_fresh_one():
    clk = Clocks()
    inp, bad, ac = paced_input(clk)
    inp.set_cut(None, 1_000 * MS)
    inp.on_payload(low_cmd(0, 0, source="intruder"))
    assert inp.get() is not None and not inp.fresh()


def test_messages_before_the_first_tick_are_judged_at_the_first_release():
    clk = Clocks()
    inp, bad, ac = paced_input(clk)
    inp.on_payload(low_cmd(2**62, 0))
    inp.on_payload(low_cmd(10 * MS, 1))
    assert bad.why == [] and inp.get() is None  # held: the stack time is not known yet
    inp.set_cut(None, 10 * MS)
    assert len(bad.why) == 1 and "ahead" in bad.why[0]
    got = inp.get()
    assert got is not None and got.header.seq == 1 and inp.fresh()


def test_a_restarted_source_is_accepted_and_counted():
    clk = Clocks()
    inp, bad, ac = paced_input(clk)
    inp.set_cut(None, 100 * MS)
    for i in range(3):
        inp.on_payload(low_cmd(100 * MS + i, 1000 + i))
    inp.set_cut(None, 500 * MS)
    clk.advance_ms(400)
    inp.on_payload(low_cmd(500 * MS, 0))  # the service came back, counting from 0
    assert bad.why == [] and inp.fresh() and inp.admission.counters()["restarts"] == 1


def test_lockstep_ages_and_visibility_are_the_stamps_as_before():
    inp: LatestInput[LowCmd] = LatestInput(topics.LOW_CMD, Bad(), max_age_ms=50.0)  # lockstep admission
    inp.set_cut(0, 0)
    inp.on_payload(low_cmd(4 * MS, 0))  # the sender's deadline: visible from 4 ms on
    inp.set_cut(2 * MS, 2 * MS)
    assert inp.get() is None
    inp.set_cut(10 * MS, 10 * MS)
    assert inp.age_ms() == pytest.approx(6.0)


def test_lockstep_rejects_a_lead_beyond_its_bound():
    bad = Bad()
    inp: LatestInput[LowCmd] = LatestInput(topics.LOW_CMD, bad, max_age_ms=50.0)
    inp.set_cut(0, 0)
    inp.on_payload(low_cmd(900 * MS, 0))  # within 2 s of stack time: a deadline, admitted (invisible)
    inp.on_payload(low_cmd(2**62, 1))
    assert len(bad.why) == 1 and "tolerance 2000 ms" in bad.why[0]


def test_a_queue_applies_the_same_rules():
    clk = Clocks()
    ac = ArrivalClock("paced", mono_ns=lambda: clk.mono)
    bad = Bad()
    q: QueueInput[LowCmd] = QueueInput(topics.LOW_CMD, bad, admission=Admission(ac, 50.0))
    q.set_cut(None, 0)
    for p in (low_cmd(0, 0), low_cmd(0, 0), low_cmd(2**62, 1), low_cmd(1 * MS, 1)):
        q.on_payload(p)
    assert [m.header.seq for m in q.drain()] == [0, 1]
    assert len(bad.why) == 2


def test_runtime_config_bounds_the_tolerances():
    for bad_value in (-1.0, float("nan"), 1e9):
        with pytest.raises(RuntimeConfigError, match="future_tolerance_ms"):
            RuntimeConfig(future_tolerance_ms=bad_value).validate()
    RuntimeConfig(future_tolerance_ms=0.0, lockstep_lead_ms=200.0).validate()
