"""Push recovery over processes: sim bridge, srb_mpc and wbc in lockstep; a 30 N lateral push
of 0.1 s on the base while trotting at 0.3 m/s."""

from __future__ import annotations

import json
import subprocess
import sys

from tests.conftest import REPO, env


def test_trot_recovers_from_a_30N_push_over_processes():
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "bench.eval_loco",
            "--v",
            "0.3",
            "--omega",
            "0",
            "--duration",
            "8",
            "--push",
            "30",
            "--push-time",
            "4",
            "--json",
        ],
        cwd=REPO,
        env=env(),
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    m = json.loads(r.stdout)
    assert m["path"] == "processes" and m["push_applied"] and m["push_ticks"] == 50
    assert m["fell"] is False and m["wbc_failures"] == 0 and m["srb_failures"] == 0
    assert abs(m["mean_v"] - 0.3) < 0.05
