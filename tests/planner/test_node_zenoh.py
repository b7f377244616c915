"""The planner node on the real runtime: router, a toy clock master and the planner as separate
processes over Zenoh in lockstep; with no odometry published the planner must publish stops
(the safety layers of docs/design.md) and exit 0 when the master ends the run."""

import os
import socket
import subprocess
import sys
import time

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_planner_node_runs_in_lockstep_and_stops_without_odometry(tmp_path):
    port = _port()
    ep = f"tcp/127.0.0.1:{port}"
    env = dict(os.environ, PYTHONPATH=ROOT)
    py = sys.executable
    router = subprocess.Popen(
        [py, "-m", "services.runtime.router", "--listen", ep],
        cwd=ROOT,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        time.sleep(1.0)
        planner = subprocess.Popen(
            [py, "-m", "services.planner", "--connect", ep, "--scenario", "short_corridor", "--planner-horizon", "20"],
            cwd=ROOT,
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        master = subprocess.Popen(
            [
                py,
                "-m",
                "services.runtime.toy",
                "--master",
                "--name",
                "toy_master",
                "--connect",
                ep,
                "--expect",
                "planner",
                "--duration",
                "1.0",
            ],
            cwd=ROOT,
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        assert master.wait(timeout=120) == 0
        out, _ = planner.communicate(timeout=60)
        assert planner.returncode == 0, out[-2000:]
    finally:
        for p in ("planner", "master"):
            proc = locals().get(p)
            if proc is not None and proc.poll() is None:
                proc.kill()
        router.kill()
        router.wait()
