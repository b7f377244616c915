"""Faults between real processes: a flood of malformed payloads, kill -9 of a service."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import zenoh

import shared_msgs
from services.runtime import RuntimeConfig, zenoh_config
from tests.conftest import REPO, env, free_port, spawn


def test_flood_of_malformed_payloads_is_counted_and_harmless(router, tmp_path):
    b = spawn(
        [
            "-m",
            "services.runtime.toy",
            "--name",
            "b",
            "--rate-hz",
            "60",
            "--listen",
            "a",
            "--work-ms",
            "15",
            "--record",
            str(tmp_path / "b.json"),
            "--connect",
            router.endpoint,
        ],
        tmp_path / "b.log",
    )
    master = spawn(
        [
            "-m",
            "services.runtime.toy",
            "--master",
            "--name",
            "m",
            "--expect",
            "b",
            "--duration",
            "6",
            "--connect",
            router.endpoint,
        ],
        tmp_path / "m.log",
    )
    s = zenoh.open(zenoh_config(RuntimeConfig(connect=[router.endpoint])))
    pub = s.declare_publisher("tandem/go2/toy/a", congestion_control=zenoh.CongestionControl.BLOCK)
    releases = []
    s.declare_subscriber(
        "tandem/go2/health/b",
        lambda smp: releases.append(shared_msgs.decode(smp.payload.to_bytes(), shared_msgs.Health).releases),
    )
    t_end = time.monotonic() + 60
    while not (releases and releases[-1] > 0) and time.monotonic() < t_end:
        time.sleep(0.05)
    assert releases and releases[-1] > 0, "b never started releasing"
    junk = [b"", b"\x00", b"\xc1", b"\x93\xa5ToyMs", os.urandom(64)]
    for i in range(10_000):
        pub.put(junk[i % len(junk)] + i.to_bytes(4, "little"))
    assert master.poll() is None  # the flood lands while the service is being released
    assert master.wait(timeout=240) == 0
    assert b.wait(timeout=60) == 0
    s.close()
    rec = json.load(open(tmp_path / "b.json"))
    assert len(rec["rows"]) == 360  # 60 Hz for 6 s of stack time: release rate kept exactly
    assert rec["bad_messages"] == 10_000
    assert "Traceback" not in (tmp_path / "b.log").read_text()


def test_kill_9_is_seen_and_reported_by_tandem_up(tmp_path):
    port = free_port()
    up = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "deploy.cli",
            "up",
            "--stack",
            "toy",
            "--duration",
            "120",
            "--port",
            str(port),
            "--run-dir",
            str(tmp_path),
        ],
        cwd=REPO,
        env=env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    # wait until the router listens, then until b is alive
    import socket

    t_end = time.monotonic() + 60
    while time.monotonic() < t_end:
        try:
            socket.create_connection(("127.0.0.1", port), timeout=0.5).close()
            break
        except OSError:
            time.sleep(0.2)
    s = zenoh.open(zenoh_config(RuntimeConfig(connect=[f"tcp/127.0.0.1:{port}"])))
    gone = []
    seen = []
    s.liveliness().declare_subscriber(
        "tandem/go2/alive/*",
        lambda smp: (
            gone.append(str(smp.key_expr)) if smp.kind == zenoh.SampleKind.DELETE else seen.append(str(smp.key_expr))
        ),
        history=True,
    )
    try:
        _kill_b_and_check(up, s, seen, gone, port, tmp_path)
    finally:
        if up.poll() is None:
            up.kill()
        s.close()


def _kill_b_and_check(up, s, seen, gone, port, tmp_path):
    t_end = time.monotonic() + 60
    while "tandem/go2/alive/b" not in seen and time.monotonic() < t_end:
        time.sleep(0.1)
    assert "tandem/go2/alive/b" in seen
    time.sleep(1.0)
    pid = int(subprocess.check_output(["pgrep", "-f", "--", f"--name b .*127.0.0.1:{port}"]).split()[0])
    t_kill = time.monotonic()
    os.kill(pid, signal.SIGKILL)
    while "tandem/go2/alive/b" not in gone and time.monotonic() < t_kill + 15:
        time.sleep(0.01)
    lease_s = time.monotonic() - t_kill
    assert "tandem/go2/alive/b" in gone and lease_s < 10.0  # within the default 10 s lease
    out, err = up.communicate(timeout=60)
    assert up.returncode != 0
    assert "service b died (signal 9)" in err
    a_log = (tmp_path / "logs" / "a.log").read_text()
    assert "service b is gone" in a_log


def test_tandem_up_toy_stack_stops_cleanly(tmp_path):
    port = free_port()
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "deploy.cli",
            "up",
            "--stack",
            "toy",
            "--duration",
            "2",
            "--port",
            str(port),
            "--run-dir",
            str(tmp_path),
            "--json",
        ],
        cwd=REPO,
        env=env(),
        capture_output=True,
        text=True,
        timeout=180,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    summary = json.loads(r.stdout)
    assert summary["exit_codes"] == {"a": 0, "b": 0, "c": 0, "toy_master": 0}
    assert summary["failures"] == []
    rows = json.load(open(tmp_path / "c.json"))["rows"]
    assert len(rows) == 1000


def test_sigterm_gives_exit_0_and_no_traceback(router, tmp_path):
    p = spawn(
        [
            "-m",
            "services.runtime.toy",
            "--name",
            "x",
            "--rate-hz",
            "10",
            "--connect",
            router.endpoint,
            "--clock",
            "wall",
        ],
        tmp_path / "x.log",
    )
    time.sleep(2.0)
    p.send_signal(signal.SIGTERM)
    assert p.wait(timeout=20) == 0
    log = (tmp_path / "x.log").read_text()
    assert "Traceback" not in log and "stopped after" in log
