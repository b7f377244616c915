"""The perception node in lockstep with the sim bridge (kinematic mode) over a Zenoh router; both exit 0."""

from __future__ import annotations

import json
import math
import subprocess
import sys

from tests.conftest import REPO, env


def _env() -> dict[str, str]:
    e = env()
    e.setdefault("OMP_NUM_THREADS", "1")
    return e


def test_perception_node_in_lockstep_with_the_sim_bridge(router, tmp_path):
    common = ["--connect", router.endpoint, "--zenoh-mode", "client", "--log-level", "WARNING"]
    sim_sum, per_sum = tmp_path / "sim.json", tmp_path / "perception.json"
    per = subprocess.Popen(
        [sys.executable, "-m", "services.perception", "--scenario", "lab_gA", "--summary", str(per_sum), *common],
        cwd=REPO,
        env=_env(),
        stderr=subprocess.PIPE,
        text=True,
    )
    sim = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "services.sim_bridge",
            "--scenario",
            "lab_gA",
            "--kinematic",
            "--expect",
            "perception",
            "--duration",
            "2.0",
            "--summary",
            str(sim_sum),
            *common,
        ],
        cwd=REPO,
        env=_env(),
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        _, sim_err = sim.communicate(timeout=200)
        _, per_err = per.communicate(timeout=60)
    finally:
        for p in (sim, per):
            if p.poll() is None:
                p.kill()
    assert sim.returncode == 0, sim_err[-3000:]
    assert per.returncode == 0, per_err[-3000:]
    s = json.loads(per_sum.read_text())
    assert 18 <= s["frames"] <= 21  # 10 Hz for 2 s of stack time
    assert s["bad_input"] == {}
    x, y, yaw = s["pose"]
    assert math.hypot(x - 0.6, y - 2.7) < 0.03 and abs(yaw) < 0.02  # standing at the start
    near = [(2.0, 1.3), (2.1, 3.9), (3.0, 2.6)]  # lab_gA obstacles within 2.5 m of the start
    for ox, oy in near:
        assert min(math.hypot(ox - o[0], oy - o[1]) for o in s["obstacles"]) < 0.08
    for o in s["obstacles"]:  # nothing that is not one of the scenario's cylinders
        from services.common.scenario import load_scenario

        obs = load_scenario("lab_gA").obstacles_array()
        assert min(math.hypot(o[0] - a[0], o[1] - a[1]) for a in obs) < 0.15
