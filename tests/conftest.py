"""Shared fixtures: a real Zenoh router on a free loopback port, process helpers."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
PY = sys.executable


# The start of a child-process script: a real Zenoh router on $PORT and two client sessions through
# it, ``s`` and ``s2`` (a message from one to the other crosses the router over TCP).
CHILD_ROUTER_AND_TWO_CLIENTS = """
import os, time, zenoh
port = int(os.environ["PORT"])
r = zenoh.Config()
r.insert_json5("mode", '"router"')
r.insert_json5("listen/endpoints", f'["tcp/127.0.0.1:{port}"]')
r.insert_json5("scouting/multicast/enabled", "false")
router = zenoh.open(r)
c = zenoh.Config()
c.insert_json5("mode", '"client"')
c.insert_json5("connect/endpoints", f'["tcp/127.0.0.1:{port}"]')
s, s2 = zenoh.open(c), zenoh.open(c)
"""


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def env() -> dict:
    e = dict(os.environ)
    e["PYTHONPATH"] = str(REPO) + os.pathsep + e.get("PYTHONPATH", "")
    e["PYTHONUNBUFFERED"] = "1"
    return e


class Router:
    def __init__(self) -> None:
        self.port = free_port()
        self.endpoint = f"tcp/127.0.0.1:{self.port}"
        self.proc = subprocess.Popen(
            [PY, "-m", "services.runtime.router", "--listen", self.endpoint],
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            text=True,
            cwd=REPO,
            env=env(),
        )
        t_end = time.monotonic() + 20
        while time.monotonic() < t_end:
            if "ROUTER READY" in self.proc.stdout.readline():
                return
        raise RuntimeError("router did not start")

    def stop(self) -> None:
        self.proc.terminate()
        self.proc.wait(timeout=10)


@pytest.fixture
def router():
    r = Router()
    yield r
    r.stop()


def spawn(args: list[str], log: Path) -> subprocess.Popen:
    f = open(log, "w")
    return subprocess.Popen([PY, *args], stdout=f, stderr=subprocess.STDOUT, cwd=REPO, env=env())
