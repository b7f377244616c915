"""The impairment relay: its schedule (pure) and the proxy over real sockets."""

from __future__ import annotations

import socket
import subprocess
import sys
import threading
import time

import pytest

from deploy.relay import Cut, Direction, Impairment, RelayError, parse_cut
from tests.conftest import REPO, env, free_port


def test_every_chunk_is_delayed_and_the_drawn_fraction_more():
    imp = Impairment(delay_ms=50, delay_fraction=0.2, extra_delay_ms=300, seed=3)
    d = Direction(imp)
    outs = [d.schedule(t, 10) - t for t in (i * 1.0 for i in range(2000))]  # 1 s apart: no queueing
    assert min(outs) == pytest.approx(0.05)
    extra = sum(1 for o in outs if o > 0.3)
    assert extra == d.extra_delayed
    assert 0.17 < extra / 2000 < 0.23  # the fraction asked for, from the seeded draw
    assert max(outs) == pytest.approx(0.35)
    # the same seed, the same chunks delayed
    d2 = Direction(Impairment(delay_ms=50, delay_fraction=0.2, extra_delay_ms=300, seed=3))
    assert [d2.schedule(i * 1.0, 10) - i for i in range(2000)] == outs


def test_the_stream_stays_in_order_behind_a_held_chunk():
    imp = Impairment(delay_ms=10, delay_fraction=1.0, extra_delay_ms=500, seed=0)
    d = Direction(imp)
    first = d.schedule(0.0, 1)
    imp.delay_fraction = 0.0  # the next chunks would leave at once, but may not overtake
    later = [d.schedule(0.001 * k, 1) for k in range(1, 5)]
    assert first == pytest.approx(0.51)
    assert all(t == first for t in later)
    assert d.schedule(1.0, 1) == pytest.approx(1.01)


def test_a_cut_holds_what_arrives_and_what_is_on_the_wire_until_it_ends():
    imp = Impairment(delay_ms=50, cuts=(Cut(5.0, 2.0), Cut(7.0, 1.0)))  # two cuts back to back
    d = Direction(imp)
    assert d.schedule(1.0, 1) == pytest.approx(1.05)
    assert d.schedule(4.98, 1) == pytest.approx(8.0)  # departure would fall in the cut
    assert d.schedule(6.0, 1) == pytest.approx(8.05)  # arrived in the cut: waits for its (chained) end
    assert d.held_by_cut == 1
    assert d.schedule(9.0, 1) == pytest.approx(9.05)
    assert imp.cut_at(7.5) == Cut(7.0, 1.0) and imp.cut_at(8.0) is None


def test_a_cut_added_while_running_holds_from_then_on():
    imp = Impairment(delay_ms=20)
    d = Direction(imp)
    assert d.schedule(1.0, 1) == pytest.approx(1.02)
    imp.add_cut(2.0, 1.5)
    assert d.schedule(2.5, 1) == pytest.approx(3.52)
    with pytest.raises(RelayError, match="duration"):
        imp.add_cut(3.0, 0.0)


@pytest.mark.parametrize("bad", ["5", "a:2", "5:0", "-1:2", "5:x"])
def test_bad_cut_is_rejected_naming_it(bad):
    with pytest.raises(RelayError, match="--cut"):
        parse_cut(bad)


def test_bad_settings_are_rejected_with_the_range():
    with pytest.raises(RelayError, match=r"--delay-fraction 1.5: must be in \[0, 1\]"):
        Impairment(delay_fraction=1.5)
    with pytest.raises(RelayError, match="--delay-ms"):
        Impairment(delay_ms=float("nan"))


def test_relay_process_delays_and_cuts_a_real_tcp_stream(tmp_path):
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(1)
    echo_port = srv.getsockname()[1]

    def echo():
        c, _ = srv.accept()
        with c:
            while data := c.recv(4096):
                c.sendall(data)

    threading.Thread(target=echo, daemon=True).start()
    port = free_port()
    relay = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "deploy.relay",
            "--listen",
            f"127.0.0.1:{port}",
            "--target",
            f"127.0.0.1:{echo_port}",
            "--delay-ms",
            "100",
            "--cut",
            "3:1.5",
            "--stats",
            str(tmp_path / "stats.json"),
        ],
        cwd=REPO,
        env=env(),
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert "RELAY READY" in relay.stdout.readline()
        t_start = time.monotonic()
        c = socket.create_connection(("127.0.0.1", port))
        rtts = []
        for i in range(3):
            t = time.monotonic()
            c.sendall(b"ping%d" % i)
            assert c.recv(100) == b"ping%d" % i
            rtts.append(time.monotonic() - t)
        assert all(0.19 < r < 1.0 for r in rtts), rtts  # 100 ms each way
        time.sleep(max(0.0, 3.2 - (time.monotonic() - t_start)))
        t = time.monotonic()
        c.sendall(b"in the cut")
        assert c.recv(100) == b"in the cut"
        waited = time.monotonic() - t
        assert waited > 1.0, waited  # held until the cut's end, then delivered in order
        c.close()
    finally:
        relay.terminate()
        relay.wait(timeout=10)
    import json

    st = json.loads((tmp_path / "stats.json").read_text())
    assert st["connections"] == 1
    assert st["client_to_target"]["chunks"] == 4 and st["client_to_target"]["held_by_cut"] == 1
