"""Forged go2/low_cmd through a real router: a stamp of 2^62, replays and zero stamps must not
keep the hardware bridge active (router <-> go2_bridge <-> loopback DDS <-> fake Go2).

The bridge runs on the wall clock as on the robot. A controller ("wbc") commands it until it is
active; then only a forger speaks: first commands stamped 2^62 (one of them used to hold the
bridge active for as long as one liked), then, after the controller took over again, replays
of its last command, zero stamps under its name and zero stamps of a new source. Each time the
bridge must damp, and every rejected message must be counted in its health.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import zenoh

from shared_msgs import decode, encode, topics
from shared_msgs.codec import Header
from shared_msgs.go2 import LowCmd, LowState
from shared_msgs.system import Health
from tests.conftest import REPO, env

Q_TARGET = np.tile([0.0, 0.9, -1.8], 4)
PERIOD_S = 0.002


def _spawn(log: Path, *args: str) -> subprocess.Popen[bytes]:
    return subprocess.Popen(
        [sys.executable, "-m", *args], env=env(), cwd=REPO, stdout=subprocess.DEVNULL, stderr=open(log, "w")
    )


def _cmd(stamp_ns: int, seq: int, source: str) -> bytes:
    return encode(
        LowCmd(
            header=Header(stamp_ns=stamp_ns, seq=seq, source=source),
            q=Q_TARGET,
            dq=np.zeros(12),
            kp=np.full(12, 20.0),
            kd=np.full(12, 1.0),
            tau=np.zeros(12),
        )
    )


class Watch:
    """The bridge's health and low_state as seen by the test."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.health: list[Health] = []
        self.low = 0

    def on_health(self, s: zenoh.Sample) -> None:
        with self.lock:
            self.health.append(decode(s.payload.to_bytes(), Health))

    def on_low(self, s: zenoh.Sample) -> None:
        decode(s.payload.to_bytes(), LowState)
        with self.lock:
            self.low += 1

    def last(self) -> Health | None:
        with self.lock:
            return self.health[-1] if self.health else None

    def mode(self) -> str | None:
        h = self.last()
        return None if h is None else json.loads(h.detail_json).get("mode")

    def count(self) -> int:
        with self.lock:
            return len(self.health)


def _until(pred: Callable[[], bool], timeout_s: float, each: Callable[[], None] = lambda: None) -> bool:
    """Call ``each`` every 2 ms until ``pred`` holds (True) or ``timeout_s`` of wall time passed."""
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        each()
        if pred():
            return True
        time.sleep(PERIOD_S)
    return False


def test_future_stamped_replayed_and_zero_stamped_low_cmd_do_not_keep_the_bridge_active(router, tmp_path):
    ep = router.endpoint
    dom = 100 + (os.getpid() * 11 + 5) % 120
    robot = f"fg{os.getpid()}"
    fake = _spawn(
        tmp_path / "fake.log",
        "services.go2_bridge.fake_robot",
        "--domain-id",
        str(dom),
        "--loopback",
        "--duration-s",
        "60",
        "--report",
        str(tmp_path / "fake.json"),
    )
    node = None
    node_rc: int | None = None
    w = Watch()
    sent = {"future": 0, "replay": 0, "zero_own": 0, "zero_new": 0}
    try:
        time.sleep(0.5)
        node = _spawn(
            tmp_path / "node.log",
            "services.go2_bridge",
            "--domain-id",
            str(dom),
            "--loopback",
            "true",
            "--connect",
            ep,
            "--robot",
            robot,
        )
        conf = zenoh.Config()
        conf.insert_json5("mode", '"client"')
        conf.insert_json5("connect/endpoints", json.dumps([ep]))
        with zenoh.open(conf) as z:
            subs = [
                z.declare_subscriber(topics.health_key(robot, "go2_bridge"), w.on_health),
                z.declare_subscriber(topics.key(robot, topics.LOW_STATE), w.on_low),
            ]
            pub = z.declare_publisher(
                topics.key(robot, topics.LOW_CMD), congestion_control=zenoh.CongestionControl.BLOCK
            )
            assert _until(lambda: w.low > 200, 30.0), "no go2/low_state through Zenoh"
            seq = [0]
            last_valid: list[bytes] = []

            def valid() -> None:
                last_valid[:] = [_cmd(time.time_ns(), seq[0], "wbc")]
                pub.put(last_valid[0])
                seq[0] += 1

            def active_for_a_while() -> bool:
                return w.mode() == "active" and w.count() >= 2

            assert _until(active_for_a_while, 30.0, valid), f"never active: {w.mode()}"

            # 1. the controller stops; the forger stamps its commands 2^62 (valid otherwise)
            def future() -> None:
                pub.put(_cmd(2**62, seq[0] + sent["future"], "wbc"))
                sent["future"] += 1

            n0 = w.count()
            t0 = time.monotonic()
            assert _until(lambda: w.count() > n0 + 1 and w.mode() == "damping", 10.0, future), w.mode()
            t_future = time.monotonic() - t0
            h = w.last()
            assert h is not None
            reason_future = json.loads(h.detail_json)["reason"]

            # 2. the controller takes over again: the rejected future stamps left nothing behind
            n1 = w.count()
            assert _until(lambda: w.count() > n1 + 1 and w.mode() == "active", 10.0, valid), w.mode()

            # 3. replays of its last command, zero stamps under its name and under a new name
            replay = last_valid[0]

            def stale() -> None:
                pub.put(replay)
                pub.put(_cmd(0, seq[0] + sent["zero_own"], "wbc"))
                pub.put(_cmd(0, sent["zero_new"], "intruder"))
                sent["replay"] += 1
                sent["zero_own"] += 1
                sent["zero_new"] += 1

            n2 = w.count()
            assert _until(lambda: w.count() > n2 + 1 and w.mode() == "damping", 10.0, stale), w.mode()
            node.send_signal(signal.SIGTERM)  # its last health ("stopped") has the final counts
            _until(lambda: (h := w.last()) is not None and h.state == "stopped", 15.0)
            for s in subs:
                s.undeclare()
    finally:
        if node is not None:
            node.send_signal(signal.SIGTERM)
            try:
                node_rc = node.wait(timeout=15)
            except subprocess.TimeoutExpired:
                node.kill()
                node_rc = None
        fake.send_signal(signal.SIGTERM)
        fake.wait(timeout=30)
    log = (tmp_path / "node.log").read_text()
    assert node_rc == 0, log[-2000:]
    # the bridge damped on its own clock at its first release more than 50 ms after the last valid
    # command it received (later than 52 ms only if its 500 Hz loop missed releases: a loaded
    # test machine, not the robot with its real-time priorities)
    ages = [int(a) for a in re.findall(r"mode damping: go2/low_cmd stale \((\d+) ms\)", log)]
    print(f"damping {t_future:.2f} s of wall time into the 2^62 stamps ({reason_future}); ages at damping {ages}")
    assert ages and 50 <= ages[0] < 1000, log[-3000:]  # the log prints whole ms (50.4 ms reads "50 ms")
    assert "stale" in reason_future
    # every rejected message counted, with its reason in the log; the new source's zero stamps
    # are admitted and stale on arrival
    assert w.health and w.health[-1].state == "stopped"
    final = json.loads(w.health[-1].detail_json)
    got = final.get("admission", {}).get("go2/low_cmd", {})
    print("sent", sent, "rejected", got, "bad_messages", w.health[-1].bad_messages if w.health else None)
    assert got.get("future") == sent["future"]
    assert got.get("replay") == sent["replay"]
    assert got.get("backwards") == sent["zero_own"]
    assert w.health[-1].bad_messages == sent["future"] + sent["replay"] + sent["zero_own"]
    assert "rejected message on go2/low_cmd (1 so far): stamp 4611686018427387904 ns from 'wbc'" in log
    assert "ahead of the receiver's stack time" in log
