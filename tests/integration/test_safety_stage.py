"""The robot-side safety stage against a forged command, end to end in lockstep: a real
router, the kinematic sim bridge, perception, the safety stage and the recorder as processes (the launcher,
`tandem up --stack FILE`), and a rogue process publishing planner/cmd_vel v = 0.4 m/s straight
at a cylinder at 100 Hz, as the planner would. With the stage the robot stops short of the
cylinder (0 contacts, sim truth) and the stage counts what it changed; with the filter off
(the paper's behaviour) the same rogue drives into it."""

from __future__ import annotations

import json
import subprocess
import sys

from tests.conftest import REPO, env, free_port

SCENARIO = """
name = "rogue-cylinder"
[world]
size = [6.0, 3.0]
walls = true
obstacles = [[3.0, 1.5, 0.125]]
[robot]
start = [0.8, 1.5, 0.0]
[goal]
pose = [5.2, 1.5, 0.0]
[run]
time_limit = 9.0
"""

STACK = """
name = "rogue"
router = {{ listen = ["tcp/127.0.0.1:7447"] }}
[[service]]
name = "sim_bridge"
module = "services.sim_bridge"
args = ["--scenario", "{{scenario}}", "{{kinematic}}"]
host = "robot"
clock_master = true
[[service]]
name = "perception"
module = "services.perception"
args = ["--scenario", "{{scenario}}"]
host = "robot"
[[service]]
name = "safety"
module = "services.safety"
args = ["--scenario", "{{scenario}}", "--summary", "{summary}", "--safety-enabled", "{enabled}"]
host = "robot"
[[service]]
name = "planner"
module = "tests.integration.rogue_planner"
args = ["--v", "0.4", "--omega", "0.0", "--rate-hz", "100"]
host = "workstation"
[[service]]
name = "recorder"
module = "services.recorder"
args = ["--run-dir", "{{run_dir}}", "--scenario", "{{scenario}}"]
host = "robot"
"""


def _run(tmp_path, enabled: bool) -> tuple[dict, dict]:
    tag = "on" if enabled else "off"
    sc = tmp_path / "rogue_cylinder.toml"
    sc.write_text(SCENARIO)
    summary = tmp_path / f"safety_{tag}.json"
    stack = tmp_path / f"rogue_{tag}.toml"
    stack.write_text(STACK.format(summary=summary, enabled=str(enabled).lower()))
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "deploy.cli",
            "up",
            "--stack",
            str(stack),
            "--scenario",
            str(sc),
            "--kinematic",
            "--duration",
            "8",
            "--json",
            "--quiet",
            "--port",
            str(free_port()),
            "--run-dir",
            str(tmp_path / tag),
        ],
        cwd=REPO,
        env=env(),
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert r.stdout.strip(), r.stderr[-4000:]
    return json.loads(r.stdout), json.loads(summary.read_text())


def test_forged_cmd_vel_toward_a_cylinder_is_stopped_by_the_safety_stage(tmp_path):
    s, safety = _run(tmp_path, enabled=True)
    assert s["exit_codes"]["safety"] == 0 and s["exit_codes"]["sim_bridge"] == 0, s
    assert s["stack_time_s"] >= 7.9, s  # the whole run happened
    # sim truth: the rogue command never touched the cylinder
    assert s["contact_ticks"] == 0 and s["collisions"] == 0, s
    # it was driven towards it (not stopped for another reason far away) and kept the margin
    assert s["path_length_m"] > 1.0, s
    assert s["min_obstacle_distance_m"] < 0.9, s
    # the stage used the rogue's commands, and counted every one it changed
    assert safety["sources"].get("planner", 0) > 300, safety
    acts = safety["actions"]
    assert acts.get("modified:cbf", 0) > 100, acts
    assert safety["min_barrier"] is not None and safety["min_barrier"] > -0.01, safety
    # the footprint (sim truth, services/go2_model/footprint.py) kept clear of the cylinder
    assert s["min_clearance_m"] > 0.03, s

    # the same rogue with the filter off (the paper's behaviour: no robot-side filter)
    s_off, safety_off = _run(tmp_path, enabled=False)
    assert safety_off["actions"].get("pass:filter_off", 0) > 300, safety_off
    assert s_off["contact_ticks"] > 0 and s_off["min_clearance_m"] < 0.0, s_off
