"""The whole stack in lockstep, as `tandem up` runs it: sim bridge, perception, planner,
srb_mpc, wbc, teleop (simulated Boltzmann operator) and recorder, each its own process over
a real router, on the short scenario (three obstacles, about 15 s of stack time)."""

from __future__ import annotations

import json
import subprocess
import sys

from services.recorder.core import read_run
from tests.conftest import REPO, env, free_port

DESIGN_TOPICS = {
    "clock",
    "go2/low_state",
    "go2/base_state",
    "go2/low_cmd",
    "go2/lidar",
    "perception/odometry",
    "perception/obstacles",
    "teleop/command",
    "planner/cmd_vel",
    "planner/status",
    "loco/plan",
    "sim/truth",
}


def _up(tmp_path, *flags):
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "deploy.cli",
            "up",
            "--scenario",
            "short_corridor",
            "--json",
            "--quiet",
            "--port",
            str(free_port()),
            "--run-dir",
            str(tmp_path),
            *flags,
        ],
        cwd=REPO,
        env=env(),
        capture_output=True,
        text=True,
        timeout=1500,
    )
    assert r.returncode == 0, r.stderr[-4000:]
    return json.loads(r.stdout)


def test_whole_legged_stack_reaches_the_goal_safely(tmp_path):
    s = _up(tmp_path)
    assert s["skipped"] == [], s["skipped"]
    assert s["reached"], s
    assert s["collisions"] == 0 and s["contact_ticks"] == 0
    assert s["fell"] is False
    assert s["ended_by"]["reason"] == "goal reached"
    assert DESIGN_TOPICS <= set(s["recorded_topics"]), DESIGN_TOPICS - set(s["recorded_topics"])
    # the MCAP reads back with every topic, each message valid
    seen = {name for name, _ in read_run(tmp_path / "run.mcap")}
    assert DESIGN_TOPICS <= seen
    for f in ("trajectory.png", "fig3_human_velocity.png", "fig4_min_distance.png", "fig5_theta_hat.png"):
        assert (tmp_path / f).stat().st_size > 10_000


def test_kinematic_profile_reaches_the_goal(tmp_path):
    s = _up(tmp_path, "--kinematic")
    assert s["reached"] and s["collisions"] == 0, s
    assert "loco/plan" not in s["recorded_topics"]
