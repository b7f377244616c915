"""The bridge against Unitree's own SDK code as the robot (cyclonedds 0.10.2, the Go2's DDS).

The robot (tests/go2_bridge/unitree_sdk/sdk_robot.py) runs in a second virtual environment
with Python 3.10, ``unitree-sdk2==1.0.1`` and its pinned ``cyclonedds==0.10.2``, created on
first use (tests/go2_bridge/unitree_sdk/sdk_venv.py, cached in ``.venv-unitree``). It
publishes rt/lowstate at 500 Hz with the SDK's types and CRC, checks every rt/lowcmd with
the SDK's CRC, and answers motion_switcher and sport requests through the SDK's RPC server.
The project's side is the real ``python -m services.go2_bridge`` process behind a Zenoh
router, on a loopback DDS domain of its own (60-69).
"""

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import zenoh

from services.go2_bridge.bridge import Go2Bridge
from services.go2_bridge.config import Go2BridgeConfig
from services.go2_bridge.core.safety import Mode
from services.go2_bridge.dds import DdsConfig, cyclonedds_xml
from shared_msgs import decode, encode, topics
from shared_msgs.codec import Header
from shared_msgs.go2 import LowCmd, LowState
from shared_msgs.system import Health
from tests.go2_bridge.unitree_sdk.sdk_venv import NoPython310, ensure_sdk_venv

ROOT = Path(__file__).resolve().parents[2]
SDK_DIR = Path(__file__).parent / "unitree_sdk"
Q_TARGET = np.tile([0.0, 0.9, -1.8], 4)
KP = 20.0


@pytest.fixture(scope="module")
def sdk_python() -> Path:
    try:
        return ensure_sdk_venv()
    except NoPython310 as exc:
        pytest.fail(str(exc))


def _env() -> dict:
    return dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""), PYTHONUNBUFFERED="1")


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class SdkRobot:
    def __init__(self, py: Path, domain: int, tmp: Path, *flags: str) -> None:
        self.report = tmp / f"sdk_robot_{domain}.json"
        self.log = tmp / f"sdk_robot_{domain}.log"
        xml = cyclonedds_xml(DdsConfig(domain_id=domain, loopback=True))
        self.proc = subprocess.Popen(
            [str(py), str(SDK_DIR / "sdk_robot.py"), "--domain-id", str(domain), "--dds-xml", xml]
            + ["--report", str(self.report), "--max-s", "100", *flags],
            stdout=subprocess.PIPE,
            stderr=open(self.log, "w"),
            text=True,
            cwd=ROOT,
        )
        t_end = time.monotonic() + 120  # generous: the 2-core CI machine may be loaded
        while time.monotonic() < t_end:
            line = self.proc.stdout.readline()
            if "SDK ROBOT READY" in line:
                return
            if not line and self.proc.poll() is not None:
                break
        raise RuntimeError(f"the SDK robot did not start:\n{self.log.read_text()[-3000:]}")

    def stop(self) -> dict:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
        self.proc.wait(timeout=30)
        assert self.proc.returncode == 0, self.log.read_text()[-3000:]
        return json.loads(self.report.read_text())


def _py(*args: str, timeout: float = 240) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", *args], capture_output=True, text=True, cwd=ROOT, env=_env(), timeout=timeout
    )


def test_bridge_and_unitree_sdk_robot_exchange_both_ways(sdk_python, tmp_path):
    dom = 60
    robot = SdkRobot(sdk_python, dom, tmp_path, "--stand-down-fails", "1")
    port = _free_port()
    ep = f"tcp/127.0.0.1:{port}"
    rid = f"sdk{os.getpid()}"
    procs = []
    got: dict[str, list] = {"low": [], "health": []}
    lock = threading.Lock()
    node_rc = None
    try:
        procs.append(
            subprocess.Popen(
                [sys.executable, "-m", "services.runtime.router", "--listen", ep],
                cwd=ROOT,
                env=_env(),
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
            )
        )
        node = subprocess.Popen(
            [sys.executable, "-m", "services.go2_bridge", "--domain-id", str(dom), "--loopback", "true"]
            + ["--connect", ep, "--robot", rid],
            cwd=ROOT,
            env=_env(),
            stdout=subprocess.DEVNULL,
            stderr=open(tmp_path / "node.log", "w"),
        )
        # the read-only check while the bridge comes up (it waits: sport mode is active)
        chk = _py("deploy.cli", "go2", "check", "--loopback", "--domain-id", str(dom), "--seconds", "2")
        print(chk.stdout)
        assert chk.returncode == 0, chk.stdout + chk.stderr
        for line in ("type information", "CRC", "battery", "motor temperatures"):
            row = next(x for x in chk.stdout.splitlines() if x.startswith(line))
            assert " OK " in row, row
        assert "mode 'normal'" in chk.stdout and "verdict: OK" in chk.stdout

        conf = zenoh.Config()
        conf.insert_json5("mode", '"peer"')
        conf.insert_json5("connect/endpoints", json.dumps([ep]))
        conf.insert_json5("scouting/multicast/enabled", "false")

        def on(kind, cls):
            def cb(s):
                with lock:
                    got[kind].append(decode(bytes(s.payload.to_bytes()), cls))

            return cb

        def health() -> dict:
            with lock:
                return json.loads(got["health"][-1].detail_json) if got["health"] else {}

        def wait(cond, seconds: float, what: str) -> None:
            t_end = time.monotonic() + seconds
            while time.monotonic() < t_end:
                if cond():
                    return
                time.sleep(0.05)
            raise AssertionError(f"timed out waiting for {what}; health {health()}")

        with zenoh.open(conf) as z:
            subs = [
                z.declare_subscriber(topics.key(rid, topics.LOW_STATE), on("low", LowState)),
                z.declare_subscriber(topics.health_key(rid, "go2_bridge"), on("health", Health)),
            ]
            pub = z.declare_publisher(topics.key(rid, topics.LOW_CMD))
            # rt/lowstate from the SDK reaches the bridge; the bridge refuses while sport mode is active
            wait(lambda: health().get("state_samples", 0) > 500, 90, "rt/lowstate samples")
            h_wait = health()
            assert h_wait["mode"] == "wait_preconditions" and "mode 'normal'" in h_wait["reason"], h_wait
            # sport mode handed over as Unitree does (StandDown, ReleaseMode, CheckMode); the first
            # StandDown is refused by the robot, so the first release must refuse too
            release = ("services.go2_bridge.motion_switcher", "release", "--loopback", "--domain-id", str(dom))
            rel = _py(*release, "--stand-down-wait-s", "0.3")
            assert rel.returncode == 1 and "ReleaseMode NOT sent" in rel.stdout, rel.stdout + rel.stderr
            time.sleep(1.0)
            assert health()["mode"] == "wait_preconditions", health()
            rel = _py(*release, "--stand-down-wait-s", "0.3")
            assert rel.returncode == 0 and "released" in rel.stdout, rel.stdout + rel.stderr
            wait(lambda: health().get("mode") == "damping", 20, "the bridge to arm (damping)")
            t0, seq = time.monotonic(), 0
            while time.monotonic() - t0 < 20:  # a PD command for >= 1.5 s, until health says active
                hdr = Header(stamp_ns=time.time_ns(), seq=seq, source="test")
                cmd = LowCmd(
                    header=hdr, q=Q_TARGET, dq=np.zeros(12), kp=np.full(12, KP), kd=np.ones(12), tau=np.zeros(12)
                )
                pub.put(encode(cmd))
                seq += 1
                if time.monotonic() - t0 > 1.5 and health().get("mode") == "active":
                    break
                time.sleep(0.004)
            wait(lambda: health().get("mode") == "damping", 20, "damping after go2/low_cmd stops")
            h_end = health()
            for s in subs:
                s.undeclare()
        node.send_signal(signal.SIGTERM)
        node_rc = node.wait(timeout=20)
    finally:
        for p in [*procs, locals().get("node")]:
            if p is not None and p.poll() is None:
                p.kill()
                p.wait()
        rep = robot.stop()
    assert node_rc == 0, (tmp_path / "node.log").read_text()[-3000:]
    summary = {
        k: rep[k]
        for k in (
            "cyclonedds",
            "lowstate_published",
            "lowstate_rate_hz",
            "lowcmd_received",
            "lowcmd_crc_failures",
            "lowcmd_distinct",
            "lowcmd_active",
            "lowcmd_damping",
        )
    }
    summary |= {k: h_end[k] for k in ("state_samples", "state_malformed", "state_crc_failed", "lowcmd_written")}
    print("SDK interop:", json.dumps(summary))
    # rt/lowstate: Unitree -> bridge, every sample decoded with a valid CRC
    assert h_end["state_samples"] > 1000 and h_end["state_malformed"] == 0 and h_end["state_crc_failed"] == 0
    assert h_end["alert"] == ""
    # rt/lowcmd: bridge -> Unitree, every sample with the SDK's CRC valid and well formed
    assert rep["cyclonedds"] == "0.10.2"
    assert rep["lowcmd_received"] > 100 and rep["lowcmd_crc_failures"] == 0, rep
    assert rep["violations"] == {}, rep["violation_examples"]
    assert rep["lowcmd_while_sport_mode"] == 0
    assert rep["lowcmd_active"] > 0 and rep["lowcmd_damping"] > 0
    assert np.allclose(rep["lowcmd_last_active_q"], Q_TARGET, atol=1e-6)
    assert np.allclose(rep["lowcmd_last_active_kp"], KP)
    # the hand-over: "{}" parameters, StandDown before ReleaseMode, the mode checked afterwards
    reqs = rep["requests"]
    assert reqs and all(r["parameter"] == "{}" for r in reqs), reqs[:5]
    apis = [(r["service"], r["api"]) for r in reqs]
    downs = [i for i, x in enumerate(apis) if x == ("sport", 1005)]
    rels = [i for i, x in enumerate(apis) if x == ("motion_switcher", 1003)]
    assert len(downs) == 2 and len(rels) == 1  # no ReleaseMode after the refused StandDown
    assert downs[0] < downs[1] < rels[0] and ("motion_switcher", 1001) in apis[rels[0] + 1 :]
    assert rep["mode"] == "" and not rep["standing"]


def test_robot_with_another_state_crc_is_refused_and_reported(sdk_python, tmp_path):
    """A robot whose LowState CRC differs: the check FAILs it; the bridge counts, alerts, never arms."""
    dom = 61
    robot = SdkRobot(sdk_python, dom, tmp_path, "--released", "--wrong-state-crc")
    b = None
    decisions = []
    try:
        chk = _py("deploy.cli", "go2", "check", "--loopback", "--domain-id", str(dom), "--seconds", "2")
        print(chk.stdout)
        assert chk.returncode == 1, chk.stdout + chk.stderr
        row = next(x for x in chk.stdout.splitlines() if x.startswith("CRC"))
        assert "FAIL" in row and "verdict: FAIL" in chk.stdout
        b = Go2Bridge(Go2BridgeConfig(domain_id=dom, loopback=True, publish_base_state=False))
        t0, t_seen = time.monotonic(), None
        while time.monotonic() - t0 < 60.0 and (t_seen is None or time.monotonic() - t_seen < 2.0):
            decisions.append(b.tick(time.monotonic_ns(), None, None).decision)
            if t_seen is None and b.n.state_crc_failed > 100:
                t_seen = time.monotonic()  # discovery done, failures flowing: 2 s more
            time.sleep(0.002)
        h = b.health()
    finally:
        if b is not None:
            b.close()
        rep = robot.stop()
    print("wrong CRC:", {k: h[k] for k in ("state_samples", "state_crc_failed", "state_crc_fail_run", "alert")})
    assert h["state_crc_failed"] > 100 and h["state_samples"] == 0
    assert "not arming" in h["alert"]
    assert all(d.mode == Mode.WAIT for d in decisions)
    assert "CRC" in decisions[-1].reason and "refusing to arm" in decisions[-1].reason
    assert rep["lowcmd_received"] == 0  # nothing commanded, by the check or the bridge
    assert {r["api"] for r in rep["requests"]} == {1001}  # only CheckMode queries
