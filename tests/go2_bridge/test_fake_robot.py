"""The bridge against the fake Go2 (a separate process) over loopback DDS."""

import json
import os
import subprocess
import sys
import time

import numpy as np
import pytest

from services.go2_bridge.bridge import Go2Bridge
from services.go2_bridge.config import Go2BridgeConfig
from services.go2_bridge.core.safety import Mode
from shared_msgs.codec import Header
from shared_msgs.go2 import LowCmd

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
Q_TARGET = np.tile([0.0, 0.9, -1.8], 4)


def _domain(offset: int) -> int:
    return 100 + (os.getpid() * 7 + offset) % 120


def _fake(tmp_path, domain, duration, *extra):
    rep = tmp_path / f"fake_{domain}.json"
    env = dict(os.environ, PYTHONPATH=ROOT + os.pathsep + os.environ.get("PYTHONPATH", ""))
    p = subprocess.Popen([sys.executable, "-m", "services.go2_bridge.fake_robot", "--domain-id", str(domain),
                          "--loopback", "--duration-s", str(duration), "--report", str(rep), *extra], env=env, cwd=ROOT)
    return p, rep


def _report(p, rep):
    assert p.wait(timeout=30) == 0
    return json.loads(rep.read_text())


def _run(bridge, duration_s, cmd_window):
    """Drive the bridge at 500 Hz of wall time; low_cmd is published during cmd_window (s from start)."""
    t0 = time.time_ns()
    k = 0
    last_stamp = None
    rec = []
    while (t := time.time_ns()) - t0 < duration_s * 1e9:
        ts = (t - t0) / 1e9
        if cmd_window[0] <= ts < cmd_window[1]:
            last_stamp = t
        cmd = age = None
        if last_stamp is not None:
            cmd = LowCmd(header=Header(stamp_ns=last_stamp, seq=k), q=Q_TARGET, dq=np.zeros(12), kp=np.full(12, 20.0),
                         kd=np.full(12, 1.0), tau=np.zeros(12))
            age = (t - last_stamp) / 1e6
        r = bridge.tick(t, cmd, age)
        rec.append((ts, r.decision.mode, age, r))
        k += 1
        time.sleep(max(0.0, (t0 + k * 2_000_000 - time.time_ns()) / 1e9))
    return rec


def test_round_trip_sport_mode_malformed_stale_damping(tmp_path):
    dom = _domain(0)
    p, rep = _fake(tmp_path, dom, 4.5, "--sport-mode-until-s", "0.8", "--malformed-every", "40",
                   "--remote-buttons", "L1", "--remote-ly", "0.6", "--foot-force", "40")
    b = Go2Bridge(Go2BridgeConfig(domain_id=dom, loopback=True))
    try:
        rec = _run(b, 4.0, (2.0, 3.0))
    finally:
        b.close()
    r = _report(p, rep)
    # every command the robot saw is well formed
    assert r["violations"] == {} and r["lowcmd_received"] == r["lowcmd_valid"] > 100
    assert r["lowcmd_writers_seen"] == 1  # positive control for the dry-run test's discovery check
    assert r["lowcmd_active"] > 0 and r["lowcmd_damping"] > 0
    # nothing was commanded while the sport service ran
    assert r["first_lowcmd_s"] >= r["sport_released_at_s"]
    # the PD command reached the joints
    assert np.abs(np.array(r["final_q"]) - Q_TARGET).max() < 0.1
    h = b.health()
    assert h["state_malformed"] > 0 and h["state_samples"] > 500
    modes = [m for _, m, _, _ in rec]
    assert modes[0] == Mode.WAIT and Mode.ACTIVE in modes and modes[-1] == Mode.DAMPING
    # stale low_cmd (> 50 ms) -> damping, never active
    stale = [(m, a) for _, m, a, _ in rec if a is not None and a > 50.0]
    assert stale and all(m == Mode.DAMPING for m, _ in stale)
    fresh_after_arm = [m for ts, m, a, _ in rec if a is not None and a <= 50.0 and ts > 2.1]
    assert fresh_after_arm and all(m == Mode.ACTIVE for m in fresh_after_arm)
    # the Go2 remote became teleop/command
    tel = [x.teleop for *_, x in rec if x.teleop is not None]
    assert tel and all(t.deadman and t.v > 0 and t.device == "go2_remote" for t in tel)
    # low_state and base_state flowed
    assert any(x.low_state is not None for *_, x in rec) and any(x.base_state is not None for *_, x in rec)


def test_dry_run_never_publishes(tmp_path):
    dom = _domain(1)
    p, rep = _fake(tmp_path, dom, 2.5)
    b = Go2Bridge(Go2BridgeConfig(domain_id=dom, loopback=True, dry_run=True))
    try:
        assert b.link.writer is None
        rec = _run(b, 2.0, (0.5, 2.0))
    finally:
        b.close()
    r = _report(p, rep)
    assert r["lowcmd_received"] == 0 and r["lowcmd_writers_seen"] == 0
    assert b.health()["lowcmd_suppressed_dry_run"] > 0 and b.health()["lowcmd_written"] == 0
    assert not any(x.published for *_, x in rec)


def test_remote_estop_latches_damping(tmp_path):
    dom = _domain(2)
    p, rep = _fake(tmp_path, dom, 3.5, "--remote-estop-at-s", "2.0")
    b = Go2Bridge(Go2BridgeConfig(domain_id=dom, loopback=True, publish_base_state=False))
    try:
        rec = _run(b, 3.2, (0.0, 3.2))  # fresh commands throughout
    finally:
        b.close()
    r = _report(p, rep)
    assert r["violations"] == {}
    modes = [m for _, m, _, _ in rec]
    assert Mode.ACTIVE in modes
    first = modes.index(Mode.ESTOP)
    assert all(m == Mode.ESTOP for m in modes[first:])  # latched although low_cmd stays fresh
    assert r["lowcmd_damping"] > 0 and b.safety.estop_latched
