"""The bridge's 500 Hz hop meter: state of tick k out, command stamped k in; nothing else matches."""

from __future__ import annotations

from types import SimpleNamespace

from services.sim_bridge.hop import HopMeter


def _cmd(stamp_ns: int) -> SimpleNamespace:
    return SimpleNamespace(header=SimpleNamespace(stamp_ns=stamp_ns))


def test_hop_is_command_arrival_minus_state_publication_of_the_same_tick():
    now = [0]
    m = HopMeter(now_ns=lambda: now[0])
    assert m.summary() == {"n": 0, "p50": None, "p99": None, "max": None}
    for k in range(10):
        now[0] = k * 2_000_000
        m.on_state(k * 2_000_000)
        m.on_command(_cmd(k * 2_000_000), k * 2_000_000 + (300_000 if k < 9 else 1_500_000))
    m.on_command(_cmd(11 * 2_000_000), 0)  # a lockstep command (stamped with its deadline): no state, ignored
    m.on_command(_cmd(4 * 2_000_000 + 1), 0)  # a stamp between ticks: ignored
    s = m.summary()
    assert s["n"] == 10 and s["p50"] == 0.3 and s["max"] == 1.5
