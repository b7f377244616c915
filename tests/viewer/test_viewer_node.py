"""The viewer process alone on a real router: forged and malformed payloads are counted, never
fatal; a newer payload replaces an undrawn one (drop, don't block); the clock master's stop ends
it with exit 0; a port already taken is refused at once with the reason."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import time

import numpy as np
import pytest

import shared_msgs
from shared_msgs import Header
from tests.conftest import REPO, env, free_port

from .foxglove_client import collect, decode

pytest.importorskip("websockets")


def _viewer(router_ep: str, ws_port: int) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "services.viewer", "--listen", f"ws://127.0.0.1:{ws_port}", "--scenario",
         "short_corridor", "--connect", router_ep],
        cwd=REPO, env=env(), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip


def test_bad_payloads_are_counted_and_the_stop_clock_ends_it(router):
    import zenoh

    ws_port = free_port()
    p = _viewer(router.endpoint, ws_port)
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps([router.endpoint]))
    health: list[shared_msgs.Health] = []
    with zenoh.open(conf) as s:
        s.declare_subscriber(
            "tandem/go2/health/viewer",
            lambda smp: health.append(shared_msgs.decode(smp.payload.to_bytes(), shared_msgs.Health)),
        )
        obs = s.declare_publisher("tandem/go2/perception/obstacles")
        tele = s.declare_publisher("tandem/go2/teleop/command")

        def publish() -> None:
            for k in range(30):
                obs.put(b"\x00garbage")  # not a message
                tele.put(
                    shared_msgs.encode(shared_msgs.CmdVel(header=Header(stamp_ns=k, seq=k, source="x")))
                )  # wrong type
                good = shared_msgs.Obstacles(
                    header=Header(stamp_ns=k * 100_000_000, seq=k, source="perception"),
                    centres=np.array([[1.9, 0.9]]), radii=np.array([0.125]), ids=np.array([7]),
                    confidence=np.array([1.0]), walls=np.zeros((0, 4)),
                )  # fmt: skip
                obs.put(shared_msgs.encode(good))
                time.sleep(0.05)

        def seen(rec) -> bool:
            if not rec.channels:
                return False
            if "/scene/obstacles" not in rec.messages:
                publish()
                return False
            return True

        rec = collect(f"ws://127.0.0.1:{ws_port}", seen, timeout_s=60.0)
        (ent,) = decode(rec.channels["/scene/obstacles"], rec.messages["/scene/obstacles"][-1][1]).entities
        assert [(c.pose.position.x, c.pose.position.y) for c in ent.cylinders] == [(1.9, 0.9)]
        t_end = time.monotonic() + 30
        while time.monotonic() < t_end and not (health and health[-1].bad_messages > 0):
            time.sleep(0.2)
        assert health and health[-1].bad_messages > 0, "the bad payloads were not counted"
        detail = json.loads(health[-1].detail_json)
        assert detail["received"] >= 3 and "superseded" in detail
        assert p.poll() is None, "the viewer died of bad input"
        # the clock master's stop clock ends the viewer, exit 0
        s.put(
            "tandem/go2/clock/hz/1",
            shared_msgs.encode(shared_msgs.Clock(header=Header(source="sim_bridge"), stop=True)),
        )
        assert p.wait(timeout=30) == 0
    err = p.stderr.read() if p.stderr else ""
    assert "undecodable" in err or "bad" in err.lower(), err[-2000:]
    assert "Traceback" not in err, err[-3000:]


def test_a_taken_port_is_refused_with_its_reason(router):
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        p = _viewer(router.endpoint, taken.getsockname()[1])
        assert p.wait(timeout=60) == 2
        err = p.stderr.read() if p.stderr else ""
    assert "cannot serve Foxglove on ws://127.0.0.1:" in err and "Address already in use" in err
    assert "Traceback" not in err
