"""Overload, the safe way down: a wbc that stops answering (SIGSTOP: alive to the OS, silent on the
bus) makes the bridge damp within its watchdog, in lockstep (stack time: nothing here depends on
the machine's speed). Real router, real sim bridge, srb_mpc and wbc processes.

The clock master waits for the stopped wbc's ``done`` until its Zenoh session lapses and its
liveliness token vanishes; from then on the stack runs without it, and no fresh ``go2/low_cmd``
arrives: the bridge must switch to damping exactly ``watchdog_ms`` of stack time after the last
command it accepted (damping lets the robot sink down: the Go2's safe state).
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import time
from collections.abc import Callable, Iterator

import pytest
import zenoh

from services.runtime import RuntimeConfig, zenoh_config
from tests.conftest import spawn

WATCHDOG_MS = 50.0  # the bridge's default (services/sim_bridge/core/config.py)
TICK_MS = 2.0


def _start_legged(router, tmp_path, duration_s: float) -> tuple[subprocess.Popen, subprocess.Popen, subprocess.Popen]:
    """srb_mpc and wbc (start after 0.3 s), then the sim bridge as the lockstep master (lab gA,
    ``duration_s`` of stack time, its summary in ``tmp_path/sim.json``); logs in ``tmp_path``."""
    common = ["--connect", router.endpoint, "--log-level", "WARNING"]
    srb = spawn(["-m", "services.srb_mpc", *common, "--start-after-s", "0.3"], tmp_path / "srb.log")
    wbc = spawn(["-m", "services.wbc", *common, "--start-after-s", "0.3"], tmp_path / "wbc.log")
    sim_args = ["--scenario", "lab_gA", "--expect", "srb_mpc,wbc", "--duration", str(duration_s)]
    sim = spawn(
        ["-m", "services.sim_bridge", *sim_args, "--summary", str(tmp_path / "sim.json"), *common],
        tmp_path / "sim.log",
    )
    return sim, srb, wbc


def _kill_all(*procs: subprocess.Popen) -> None:
    for p in procs:
        if p.poll() is None:
            p.kill()
            p.wait(10)


@contextlib.contextmanager
def _legged_with_one_stopped(
    router, tmp_path, duration_s: float, victim: str, ready: Callable[[], bool], why: str
) -> Iterator[tuple[subprocess.Popen, subprocess.Popen, subprocess.Popen]]:
    """The legged trio (``_start_legged``); once ``ready()``, ``victim`` ("srb" or "wbc") is stopped with
    SIGSTOP (alive, holding its session, silent); yields (sim, srb, wbc); at the end it is continued and
    every process that is left is killed."""
    sim, srb, wbc = _start_legged(router, tmp_path, duration_s)
    proc = {"srb": srb, "wbc": wbc}[victim]
    stopped = False
    try:
        t_end = time.monotonic() + 300
        while not ready() and sim.poll() is None and time.monotonic() < t_end:
            time.sleep(0.01)
        assert ready(), why
        os.kill(proc.pid, signal.SIGSTOP)
        stopped = True
        yield sim, srb, wbc
    finally:
        if stopped:
            os.kill(proc.pid, signal.SIGCONT)
        _kill_all(sim, srb, wbc)


@pytest.mark.slow
def test_a_wbc_that_stops_answering_makes_the_bridge_damp_within_its_watchdog(router, tmp_path):
    seen = {"low_cmd": 0}
    session = zenoh.open(zenoh_config(RuntimeConfig(connect=[router.endpoint])))

    def on_cmd(_smp: zenoh.Sample) -> None:
        seen["low_cmd"] += 1

    sub = session.declare_subscriber("tandem/go2/go2/low_cmd", zenoh.handlers.Callback(on_cmd, indirect=False))
    try:
        with _legged_with_one_stopped(
            router, tmp_path, 2.0, "wbc", lambda: seen["low_cmd"] >= 200, "the wbc never commanded the bridge"
        ) as (sim, srb, _wbc):
            at_stop = seen["low_cmd"]
            assert sim.wait(timeout=300) == 0
            assert srb.wait(timeout=60) == 0
    finally:
        sub.undeclare()
        session.close()  # type: ignore[no-untyped-call]
    s = json.loads((tmp_path / "sim.json").read_text())
    c = s["counters"]
    sim_log = (tmp_path / "sim.log").read_text()
    assert "wbc died; continuing without it" in sim_log, sim_log[-2000:]
    # at most the commands already on their way when the wbc was stopped arrived after it
    assert c["cmds_accepted"] <= at_stop + 2
    assert c["watchdog_trips"] == 1 and c["mode"] in ("watchdog", "damping"), c
    # damping from the first tick at which the last accepted command is one watchdog old (stack time)
    assert c["watchdog_after_ms"] == WATCHDOG_MS, c
    assert c["watchdog_at_t_s"] is not None and c["watchdog_at_t_s"] < 2.0
    # the run went on to its end without the wbc (damping lets the robot sink: that is the safe state)
    assert s["final_truth"]["tick"] == 999


@pytest.mark.slow
def test_an_srb_mpc_that_stops_answering_leaves_the_robot_held_by_the_wbc(router, tmp_path):
    """The SRB NMPC stopped (SIGSTOP): the wbc follows its last plan while it is young enough, then holds
    the stand; it never stops commanding, so the bridge never damps and the robot stays up."""
    from shared_msgs import decode
    from shared_msgs.system import Health

    seen: dict = {"plans": 0, "wbc": None}
    session = zenoh.open(zenoh_config(RuntimeConfig(connect=[router.endpoint])))

    def on_plan(_smp: zenoh.Sample) -> None:
        seen["plans"] += 1

    def on_health(smp: zenoh.Sample) -> None:
        seen["wbc"] = decode(smp.payload.to_bytes(), Health)

    subs = [
        session.declare_subscriber("tandem/go2/loco/plan", zenoh.handlers.Callback(on_plan, indirect=False)),
        session.declare_subscriber("tandem/go2/health/wbc", zenoh.handlers.Callback(on_health, indirect=False)),
    ]
    try:
        with _legged_with_one_stopped(
            router, tmp_path, 3.0, "srb", lambda: seen["plans"] >= 20, "srb_mpc never planned"
        ) as (sim, _srb, wbc):
            assert sim.wait(timeout=300) == 0
            assert wbc.wait(timeout=60) == 0
    finally:
        for sub in subs:
            sub.undeclare()
        session.close()  # type: ignore[no-untyped-call]
    s = json.loads((tmp_path / "sim.json").read_text())
    c = s["counters"]
    sim_log = (tmp_path / "sim.log").read_text()
    assert "srb_mpc died; continuing without it" in sim_log, sim_log[-2000:]
    assert c["watchdog_trips"] == 0 and c["mode"] == "pd", c  # the wbc never went silent
    assert not s["final_truth"]["fell_latched"], s["final_truth"]
    assert s["final_truth"]["position"][2] > 0.2, s["final_truth"]
    h = seen["wbc"]
    assert h is not None
    detail = json.loads(h.detail_json)
    assert detail["stale_plan_ticks"] > 0 and detail["no_plan_ticks"] >= detail["stale_plan_ticks"], detail
    assert detail["plan_age_ms"] > 300.0, detail
