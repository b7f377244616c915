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


def test_the_sim_split_in_real_time_runs_on_the_robots_stack_clock_and_the_operator_is_heard(tmp_path):
    """The sim stack split in real time: the robot (router, sim bridge, perception, recorder)
    and the workstation (planner, teleop with the scenario's simulated operator). Both sides
    follow the sim bridge's stack clock, so the workstation's stamps are the robot's time: the
    operator sees fresh truth and acts, the planner hears it, nothing is rejected as stale or
    from the future, and the operator ends the trial at the goal."""
    ep = f"tcp/127.0.0.1:{free_port()}"
    common = ["--scenario", "short_corridor", "--kinematic", "--priorities", "off"]

    def up(*a: str) -> subprocess.Popen[str]:
        return subprocess.Popen(
            [sys.executable, "-m", "deploy.cli", "up", *common, *a],
            cwd=REPO,
            env=env(),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )

    # the operator ends the trial at the goal; the sim's clock ends it at 90 s of stack time if it
    # does not get there (the scenario's 30 s limit is for lockstep: a loaded machine is slower)
    robot = up(
        "--profile", "robot", "--listen", ep, "--run-dir", str(tmp_path / "robot"), "--json", "--duration", "90"
    )  # fmt: skip
    time.sleep(3.0)
    ws = up("--profile", "workstation", "--connect", ep, "--run-dir", str(tmp_path / "ws"))
    try:
        out_r = robot.communicate(timeout=600)
        out_w = ws.communicate(timeout=120)  # the robot's clock master ended the run: so does the workstation
    finally:
        for p in (ws, robot):  # on a failure: stop the launchers, which stop their services
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        for p in (ws, robot):
            try:
                p.wait(timeout=90)
            except subprocess.TimeoutExpired:
                p.kill()
    assert robot.returncode == 0, out_r[1][-3000:]
    assert ws.returncode == 0, out_w[1][-3000:]
    assert "--clock follow" in out_w[1] and "--clock follow" in out_r[1]
    assert "every service finished after the clock master's stop" in out_w[1]
    summary = json.loads(out_r[0])
    bad = summary["bad_messages"]
    print("bad messages", bad)
    # the sim bridge judges the workstation's cmd_vel, the planner the robot's odometry, obstacles
    # and the operator's commands: all on the one stack clock, none rejected
    assert bad["sim_bridge"] == 0 and bad["planner"] == 0, bad
    sim_log = (tmp_path / "robot" / "logs" / "sim_bridge.log").read_text()
    assert "mission stop from teleop" in sim_log and "goal reached" in sim_log

    from services.recorder.core.mcap_io import read_run

    trace, heard = "", 0
    for name, m in read_run(tmp_path / "robot" / "run.mcap", {"teleop/command", "planner/status"}):
        if name == "teleop/command":
            trace += "A" if (m.deadman or m.v or m.omega) else "."
        else:
            heard += bool(any(abs(float(x)) > 0 for x in m.u_h_meas))
    # the operator lets go at the goal and idles until the stack stops: count up to its last command
    until_goal = trace.rstrip(".")
    commands, acting = len(until_goal), until_goal.count("A")
    print(
        f"operator commands {len(trace)} ({commands} until the goal), acting {acting}; "
        f"planner status with the operator's command {heard}"
    )
    assert commands > 100 and acting > 0.9 * commands and heard > 10
