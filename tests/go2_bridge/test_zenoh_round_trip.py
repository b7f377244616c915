"""Round trip through Zenoh: test session <-> router <-> go2_bridge node <-> loopback DDS <-> fake Go2."""

import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time

import numpy as np
import zenoh

from shared_msgs import decode, encode, topics
from shared_msgs.codec import Header
from shared_msgs.go2 import BaseState, LowCmd, LowState
from shared_msgs.system import Health

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
Q_TARGET = np.tile([0.0, 0.9, -1.8], 4)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _spawn(log, *args):
    env = dict(os.environ, PYTHONPATH=ROOT + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return subprocess.Popen(
        [sys.executable, "-m", *args], env=env, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=open(log, "w")
    )


def test_bridge_round_trip_through_zenoh(tmp_path):
    port = _free_port()
    ep = f"tcp/127.0.0.1:{port}"
    dom = 100 + (os.getpid() * 7 + 3) % 120
    robot = f"rt{os.getpid()}"
    rep = tmp_path / "fake.json"
    router = _spawn(tmp_path / "router.log", "services.runtime.router", "--listen", ep)
    fake = _spawn(
        tmp_path / "fake.log",
        "services.go2_bridge.fake_robot",
        "--domain-id",
        str(dom),
        "--loopback",
        "--duration-s",
        "9",
        "--report",
        str(rep),
        "--foot-force",
        "40",
    )
    node = None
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
        conf.insert_json5("mode", '"peer"')
        conf.insert_json5("connect/endpoints", json.dumps([ep]))
        conf.insert_json5("scouting/multicast/enabled", "false")
        got = {"low": [], "base": [], "health": []}
        lock = threading.Lock()

        def on(kind, cls):
            def cb(s):
                with lock:
                    got[kind].append(decode(bytes(s.payload.to_bytes()), cls))

            return cb

        with zenoh.open(conf) as z:
            subs = [
                z.declare_subscriber(topics.key(robot, topics.LOW_STATE), on("low", LowState)),
                z.declare_subscriber(topics.key(robot, topics.BASE_STATE), on("base", BaseState)),
                z.declare_subscriber(topics.health_key(robot, "go2_bridge"), on("health", Health)),
            ]
            pub = z.declare_publisher(topics.key(robot, topics.LOW_CMD))
            t_end = time.time() + 20
            while time.time() < t_end:  # wait for the node to come up and arm (state flowing)
                with lock:
                    if len(got["low"]) > 200:
                        break
                time.sleep(0.05)
            assert got["low"], "no go2/low_state through Zenoh"

            def health_mode():
                with lock:
                    return json.loads(got["health"][-1].detail_json).get("mode") if got["health"] else None

            t0 = time.time()
            seq = 0
            while time.time() - t0 < 20.0:  # go2/low_cmd for >= 1 s, until health reports "active"
                pub.put(
                    encode(
                        LowCmd(
                            header=Header(stamp_ns=time.time_ns(), seq=seq, source="test"),
                            q=Q_TARGET,
                            dq=np.zeros(12),
                            kp=np.full(12, 20.0),
                            kd=np.full(12, 1.0),
                            tau=np.zeros(12),
                        )
                    )
                )
                seq += 1
                with lock:
                    near = bool(got["low"]) and np.abs(np.array(got["low"][-1].q) - Q_TARGET).max() < 0.1
                if time.time() - t0 > 1.0 and near and health_mode() == "active":
                    break
                time.sleep(0.002)
            with lock:
                q_active = np.array(got["low"][-1].q)
            t1 = time.time()
            while time.time() - t1 < 20.0 and health_mode() != "damping":  # stale -> damping
                time.sleep(0.05)
            with lock:
                low = list(got["low"])
                base = list(got["base"])
                health = list(got["health"])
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
        fake.wait(timeout=30)
        router.send_signal(signal.SIGTERM)
        router.wait(timeout=10)
    err = (tmp_path / "node.log").read_text()
    assert node_rc == 0, err[-2000:]
    r = json.loads(rep.read_text())
    assert r["violations"] == {}, r["violation_examples"]
    assert r["lowcmd_active"] > 0 and r["lowcmd_damping"] > 0
    assert np.abs(q_active - Q_TARGET).max() < 0.1  # the command reached the joints and back
    assert base and all(b.source == "estimator" for b in base)
    modes = [json.loads(h.detail_json).get("mode") for h in health]
    assert "active" in modes and modes[-1] == "damping"
    assert low
