"""The LAN split on loopback: `tandem up --profile robot` runs the router and the robot-side
services, `tandem up --profile workstation --connect` runs the rest against that router."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

from tests.conftest import REPO, env, free_port

STACK = """
name = "split"
[[service]]
name = "onboard"
module = "services.runtime.toy"
args = ["--name", "onboard", "--rate-hz", "50", "--listen", "offboard", "--record", "{run_dir}/onboard.json"]
host = "robot"
[[service]]
name = "offboard"
module = "services.runtime.toy"
args = ["--name", "offboard", "--rate-hz", "10", "--listen", "onboard", "--record", "{run_dir}/offboard.json"]
host = "workstation"
"""


def wait_running(log: Path, timeout_s: float = 90.0) -> None:
    """Until the service's log says it runs (starting takes seconds on a loaded machine)."""
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        if log.is_file() and "running (rate" in log.read_text(errors="replace"):
            return
        time.sleep(0.2)
    raise AssertionError(f"{log.name}: the service did not start in {timeout_s:g} s")


def test_robot_and_workstation_profiles_talk_through_the_robots_router(tmp_path):
    (tmp_path / "split.toml").write_text(STACK)
    ep = f"tcp/127.0.0.1:{free_port()}"

    def up(*a: str) -> subprocess.Popen[str]:
        return subprocess.Popen(
            [sys.executable, "-m", "deploy.cli", "up", "--stack", str(tmp_path / "split.toml"), *a],
            cwd=REPO,
            env=env(),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )

    robot = up("--profile", "robot", "--listen", ep, "--run-dir", str(tmp_path / "robot"))
    wait_running(tmp_path / "robot" / "logs" / "onboard.log")
    ws = up("--profile", "workstation", "--connect", ep, "--run-dir", str(tmp_path / "ws"))
    wait_running(tmp_path / "ws" / "logs" / "offboard.log")
    time.sleep(4.0)
    for p in (ws, robot):
        p.send_signal(signal.SIGINT)
    out_r = robot.communicate(timeout=120)
    out_w = ws.communicate(timeout=120)
    assert robot.returncode == 0, out_r[1][-3000:]
    assert ws.returncode == 0, out_w[1][-3000:]
    assert "router up" in out_r[1] and "router up" not in out_w[1]
    onboard = json.load(open(tmp_path / "robot" / "onboard.json"))["rows"]
    offboard = json.load(open(tmp_path / "ws" / "offboard.json"))["rows"]
    assert any(seen["offboard"] is not None for _, seen in onboard)
    assert any(seen["onboard"] is not None for _, seen in offboard)
