"""The bridge against the fake Go2 (a separate process) over loopback DDS.

Phases wait for events (armed, released) with generous timeouts rather than fixed times, so
the tests hold on a loaded machine; no assertion is about speed.
"""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np

from services.go2_bridge.bridge import Go2Bridge
from services.go2_bridge.config import Go2BridgeConfig
from services.go2_bridge.core.safety import Mode
from shared_msgs.codec import Header
from shared_msgs.go2 import LowCmd

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
Q_TARGET = np.tile([0.0, 0.9, -1.8], 4)
TIMEOUT_S = 30.0


def _domain(offset: int) -> int:
    return 100 + (os.getpid() * 7 + offset) % 120


def _fake(tmp_path, domain, *extra):
    rep = tmp_path / f"fake_{domain}.json"
    env = dict(os.environ, PYTHONPATH=ROOT + os.pathsep + os.environ.get("PYTHONPATH", ""))
    p = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "services.go2_bridge.fake_robot",
            "--domain-id",
            str(domain),
            "--loopback",
            "--duration-s",
            "120",
            "--report",
            str(rep),
            *extra,
        ],
        env=env,
        cwd=ROOT,
    )
    return p, rep


def _report(p, rep):
    p.send_signal(signal.SIGTERM)
    assert p.wait(timeout=30) == 0
    return json.loads(rep.read_text())


class Driver:
    """Ticks the bridge at 500 Hz of wall time; records (phase, mode, low_cmd age, result)."""

    def __init__(self, bridge):
        self.b = bridge
        self.rec = []
        self.last_stamp = None
        self.k = 0

    def run(self, phase, seconds=None, until=None, commanding=False):
        t0 = time.time_ns()
        limit = (seconds if seconds is not None else TIMEOUT_S) * 1e9
        while (t := time.time_ns()) - t0 < limit:
            if commanding:
                self.last_stamp = t
            cmd = age = None
            if self.last_stamp is not None:
                cmd = LowCmd(
                    header=Header(stamp_ns=self.last_stamp, seq=self.k),
                    q=Q_TARGET,
                    dq=np.zeros(12),
                    kp=np.full(12, 20.0),
                    kd=np.full(12, 1.0),
                    tau=np.zeros(12),
                )
                age = (t - self.last_stamp) / 1e6
            r = self.b.tick(t, cmd, age)
            self.rec.append((phase, r.decision.mode, age, r))
            self.k += 1
            if until is not None and until(r):
                return True
            time.sleep(max(0.0, (t + 2_000_000 - time.time_ns()) / 1e9))
        return until is None

    def modes(self, phase):
        return [m for ph, m, _, _ in self.rec if ph == phase]


def armed(r):
    return r.decision.mode != Mode.WAIT


def test_round_trip_sport_mode_malformed_stale_damping(tmp_path):
    dom = _domain(0)
    p, rep = _fake(
        tmp_path,
        dom,
        "--sport-mode-until-s",
        "1.0",
        "--malformed-every",
        "40",
        "--remote-buttons",
        "L1",
        "--remote-ly",
        "0.6",
        "--foot-force",
        "40",
    )
    b = Go2Bridge(Go2BridgeConfig(domain_id=dom, loopback=True))
    d = Driver(b)
    try:
        assert d.run("wait", until=armed), d.rec[-1][3].decision.reason if d.rec else "no ticks"
        near = lambda r: r.low_state is not None and np.abs(r.low_state.q - Q_TARGET).max() < 0.05  # noqa: E731
        assert d.run("cmd", until=near, commanding=True)  # the PD command reached the fake's joints
        d.run("cmd", seconds=0.2, commanding=True)
        assert d.run("stale", until=lambda r: r.decision.reason.startswith("go2/low_cmd stale"))
        d.run("stale", seconds=0.2)
    finally:
        b.close()
        r = _report(p, rep)
    # every command the robot saw is well formed, and none came while the sport service ran
    assert r["violations"] == {} and r["lowcmd_received"] == r["lowcmd_valid"] > 0
    assert r["first_lowcmd_s"] >= r["sport_released_at_s"]
    assert r["lowcmd_active"] > 0 and r["lowcmd_damping"] > 0
    assert r["lowcmd_writers_seen"] == 1  # positive control for the dry-run test's discovery check
    assert np.abs(np.array(r["final_q"]) - Q_TARGET).max() < 0.1  # the PD command reached the joints
    h = b.health()
    assert h["state_malformed"] > 0 and h["state_samples"] > 0
    assert any("sport mode not released" in x[3].decision.reason for x in d.rec if x[0] == "wait")
    assert d.modes("cmd")[-1] == Mode.ACTIVE
    # stale low_cmd (> 50 ms) -> damping, never active; fresh -> active
    stale = [(m, a) for _, m, a, _ in d.rec if a is not None and a > 50.0]
    assert stale and all(m == Mode.DAMPING for m, _ in stale)
    assert d.modes("stale")[-1] == Mode.DAMPING
    fresh = [m for ph, m, a, _ in d.rec if ph == "cmd" and a is not None and a <= 50.0]
    assert fresh and all(m == Mode.ACTIVE for m in fresh)
    # the Go2 remote became teleop/command; low_state and base_state flowed
    tel = [x.teleop for *_, x in d.rec if x.teleop is not None]
    assert tel and all(t.deadman and t.v > 0 and t.device == "go2_remote" for t in tel)
    assert any(x.low_state is not None for *_, x in d.rec) and any(x.base_state is not None for *_, x in d.rec)


def test_dry_run_never_publishes(tmp_path):
    dom = _domain(1)
    p, rep = _fake(tmp_path, dom)
    b = Go2Bridge(Go2BridgeConfig(domain_id=dom, loopback=True, dry_run=True, publish_base_state=False))
    d = Driver(b)
    try:
        assert b.link.writer is None
        assert d.run("wait", until=armed)
        d.run("cmd", seconds=1.0, commanding=True)
    finally:
        b.close()
        r = _report(p, rep)
    assert Mode.ACTIVE in d.modes("cmd")  # it would have commanded ...
    assert r["lowcmd_received"] == 0 and r["lowcmd_writers_seen"] == 0  # ... but no writer ever existed
    assert b.health()["lowcmd_suppressed_dry_run"] > 0 and b.health()["lowcmd_written"] == 0
    assert not any(x.published for *_, x in d.rec)


def test_remote_estop_latches_damping(tmp_path):
    dom = _domain(2)
    p, rep = _fake(tmp_path, dom, "--remote-estop-at-s", "1e9")
    b = Go2Bridge(Go2BridgeConfig(domain_id=dom, loopback=True, publish_base_state=False))
    d = Driver(b)
    try:
        assert d.run("wait", until=armed)
        assert d.run("cmd", until=lambda r: r.decision.mode == Mode.ACTIVE, commanding=True)
        p.send_signal(signal.SIGUSR1)  # the fake holds L2 + B from now on
        assert d.run("estop", until=lambda r: r.decision.mode == Mode.ESTOP, commanding=True)
        d.run("after", seconds=0.5, commanding=True)  # low_cmd stays fresh
    finally:
        b.close()
        r = _report(p, rep)
    assert r["violations"] == {}
    assert all(m == Mode.ESTOP for m in d.modes("after")) and b.safety.estop_latched
    assert r["lowcmd_damping"] > 0


def test_motion_switcher_check_and_release(tmp_path):
    from services.go2_bridge.core.unitree_api import API_RELEASE_MODE

    dom = _domain(3)
    p, rep = _fake(tmp_path, dom, "--sport-mode-until-s", "1000")
    b = Go2Bridge(Go2BridgeConfig(domain_id=dom, loopback=True, publish_base_state=False))
    d = Driver(b)
    try:
        assert d.run("wait", until=lambda r: b.health()["motion_switcher_mode"] == "normal")
        d.run("wait", seconds=0.5)
        assert all(m == Mode.WAIT for m in d.modes("wait"))
        b.motion_switcher.send(API_RELEASE_MODE)  # what `python -m services.go2_bridge.motion_switcher release` does
        assert d.run("released", until=armed)
    finally:
        b.close()
        r = _report(p, rep)
    assert d.modes("released")[-1] == Mode.DAMPING and b.health()["motion_switcher_mode"] == ""
    assert r["sport_released_at_s"] is not None and r["first_lowcmd_s"] >= r["sport_released_at_s"]


def test_silent_motion_switcher_refuses_unless_discovery_only(tmp_path):
    dom = _domain(4)
    p, rep = _fake(tmp_path, dom, "--no-motion-switcher")
    b1 = Go2Bridge(Go2BridgeConfig(domain_id=dom, loopback=True, publish_base_state=False))
    d1 = Driver(b1)
    try:
        assert d1.run("wait", until=lambda r: r.low_state is not None)
        d1.run("wait", seconds=1.5)
    finally:
        b1.close()
    b2 = Go2Bridge(
        Go2BridgeConfig(domain_id=dom, loopback=True, publish_base_state=False, sport_mode_check="discovery")
    )
    d2 = Driver(b2)
    try:
        assert d2.run("wait", until=armed)
    finally:
        b2.close()
        r = _report(p, rep)
    assert all(m == Mode.WAIT for m in d1.modes("wait")) and "not answered" in d1.rec[-1][3].decision.reason
    assert r["violations"] == {}
