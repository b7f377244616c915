"""Lockstep over a real Zenoh router between real processes: exact releases, exact LET, reproducible."""

from __future__ import annotations

import json
import multiprocessing
import time

from services.runtime import Schedule
from tests.conftest import spawn

SERVICES = {"a": (10, "b,c"), "b": (60, "a,c"), "c": (500, "a,b")}
P = 2_000_000


def _busy(stop_at: float) -> None:
    x = 0
    while time.time() < stop_at:
        x += 1


def run_toys(router, tmp, duration=2.0, realtime=False, extra_master=()):
    procs = []
    flags = ["--connect", router.endpoint] + (["--realtime"] if realtime else [])
    for name, (rate, listen) in SERVICES.items():
        procs.append(
            spawn(
                [
                    "-m",
                    "services.runtime.toy",
                    "--name",
                    name,
                    "--rate-hz",
                    str(rate),
                    "--listen",
                    listen,
                    "--record",
                    str(tmp / f"{name}.json"),
                    *flags,
                ],
                tmp / f"{name}.log",
            )
        )
    master = spawn(
        [
            "-m",
            "services.runtime.toy",
            "--master",
            "--name",
            "m",
            "--expect",
            "a,b,c",
            "--duration",
            str(duration),
            *flags,
            *extra_master,
        ],
        tmp / "m.log",
    )
    assert master.wait(timeout=240) == 0, (tmp / "m.log").read_text()[-2000:]
    for p in procs:
        assert p.wait(timeout=60) == 0
    return {n: json.load(open(tmp / f"{n}.json")) for n in SERVICES}


def expected_view(consumer_tick: int, producer: str) -> list | None:
    """What LET says a consumer released at consumer_tick sees of producer."""
    s = Schedule.make(SERVICES[producer][0], P)
    best = None
    n = 0
    while s.release_tick(n) < consumer_tick + 1:
        if s.deadline_of(n) <= consumer_tick:
            best = n
        n += 1
    if best is None:
        return None
    k = s.release_tick(best)
    return [k, s.deadline_of(best) * P, k * 0.5]


def test_lockstep_exact_releases_let_and_reproducible(router, tmp_path):
    r1 = run_toys(router, tmp_path / "1" if (tmp_path / "1").mkdir() is None else None)
    assert [len(r1[n]["rows"]) for n in "abc"] == [20, 120, 1000]
    for name, rec in r1.items():
        for tick, seen in rec["rows"]:
            for prod, view in seen.items():
                assert view == expected_view(tick, prod), (name, tick, prod)
    # second run with the other core loaded: identical digests
    (tmp_path / "2").mkdir()
    load = multiprocessing.Process(target=_busy, args=(time.time() + 120,))
    load.start()
    try:
        r2 = run_toys(router, tmp_path / "2")
    finally:
        load.terminate()
    assert {n: r1[n]["digest"] for n in "abc"} == {n: r2[n]["digest"] for n in "abc"}


def test_realtime_keeps_rates(router, tmp_path):
    t0 = time.monotonic()
    rec = run_toys(router, tmp_path, duration=3.0, realtime=True)
    wall = time.monotonic() - t0
    assert wall >= 2.9  # paced to the wall clock, not faster
    counts = [len(rec[n]["rows"]) for n in "abc"]
    # loose bounds: pacing, not speed (a loaded machine may skip a few releases, counted as misses)
    for count, target, name in zip(counts, (30, 180, 1500), "abc", strict=True):
        misses = rec[name]["deadline_misses"]
        assert count + misses >= 0.75 * target and count <= target + 1, (name, count, misses)


def test_followers_get_clock_only_at_their_releases(router, tmp_path):
    """clock/hz/<rate> carries exactly the release ticks of that rate, with what was delivered since."""
    import zenoh

    import shared_msgs
    from services.runtime import RuntimeConfig, zenoh_config
    from services.runtime.schedule import exact_rate
    from shared_msgs import topics

    got: dict[str, list] = {"clock": [], "10": [], "60": [], "500": []}  # 500: must stay empty
    sess = zenoh.open(zenoh_config(RuntimeConfig(connect=[router.endpoint])))
    subs = []
    for k in got:
        key = topics.key("go2", topics.CLOCK if k == "clock" else topics.clock_for_rate(exact_rate(float(k))))
        subs.append(
            sess.declare_subscriber(
                key, lambda smp, k=k: got[k].append(shared_msgs.decode(smp.payload.to_bytes(), shared_msgs.Clock))
            )
        )
    try:
        time.sleep(0.5)
        run_toys(router, tmp_path, duration=2.0)
        time.sleep(0.5)
    finally:
        sess.close()
    assert got["500"] == []  # the 500 Hz follower listens to clock itself (the same ticks and deliveries)
    for rate, n in (("10", 20), ("60", 120)):
        s = Schedule.make(float(rate), P)
        ticks = [c.tick for c in got[rate] if not c.stop]
        assert ticks == [s.release_tick(i) for i in range(n)], rate
        assert got[rate][-1].stop and got[rate][-1].tick == 1000
    assert [c.tick for c in got["clock"]] == list(range(1001))
    # what a 10 Hz follower waits for: every service that delivered since its previous release,
    # each with the deadline tick of its newest outputs
    sb, sc = Schedule.make(60, P), Schedule.make(500, P)
    for prev, c in zip(got["10"], got["10"][1:], strict=False):
        if c.stop:
            break
        seen = dict(zip(c.delivered, c.delivered_ticks.tolist(), strict=True))
        want = {}
        for name, s in (("b", sb), ("c", sc)):
            dl = [s.deadline_of(i) for i in range(s.index_at_or_after(0), s.index_at_or_after(c.tick + 1) + 1)]
            dl = [d for d in dl if prev.tick < d <= c.tick]
            if dl:
                want[name] = max(dl)
        assert {k: v for k, v in seen.items() if k in want} == want, c.tick


def test_a_join_no_schedule_can_serve_is_rejected_not_fatal(router, tmp_path):
    """A stray join at 1 MHz (faster than the 500 Hz tick) is counted as bad; the run goes on exactly."""
    import threading

    import zenoh

    import shared_msgs
    from services.runtime import RuntimeConfig, zenoh_config
    from shared_msgs import Header, LockstepJoin, topics

    sess = zenoh.open(zenoh_config(RuntimeConfig(connect=[router.endpoint])))
    pub = sess.declare_publisher(topics.key("go2", topics.LOCKSTEP_JOIN))
    stop = threading.Event()

    def spam():
        while not stop.is_set():
            pub.put(shared_msgs.encode(LockstepJoin(header=Header(source="stray"), service="stray", rate_hz=1e6)))
            stop.wait(0.05)

    th = threading.Thread(target=spam, daemon=True)
    th.start()
    try:
        rec = run_toys(router, tmp_path, duration=2.0)
    finally:
        stop.set()
        th.join()
        sess.close()
    assert [len(rec[n]["rows"]) for n in "abc"] == [20, 120, 1000]
    log = (tmp_path / "m.log").read_text()
    assert "rejected message on lockstep/join" in log and "1000000.0 Hz" in log, log[-2000:]
