"""kill -9 of the viewer during a lockstep run: it comes back, the run goes on to its end and
succeeds (a view only; it is outside the barrier), and the summary lists the restart."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

from tests.conftest import REPO, env, free_port


def test_a_killed_viewer_comes_back_and_the_run_succeeds(tmp_path):
    run = tmp_path / "run"
    up = subprocess.Popen(
        [sys.executable, "-m", "deploy.cli", "up", "--scenario", "short_corridor", "--kinematic", "--duration", "30",
         "--port", str(free_port()), "--run-dir", str(run), "--quiet", "--json",
         "--foxglove", f"ws://127.0.0.1:{free_port()}"],
        cwd=REPO, env=env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    log = run / "logs" / "viewer.log"
    t_end = time.monotonic() + 120
    pid = None
    while time.monotonic() < t_end and pid is None:
        if log.exists() and "running" in log.read_text():
            mine = [int(d) for d in os.listdir("/proc") if d.isdigit() and _child_of(int(d), up.pid)]
            pid = next((q for q in mine if "services.viewer" in _cmdline(q)), None)
        time.sleep(0.2)
    assert pid is not None, "the viewer did not start"
    os.kill(pid, signal.SIGKILL)
    out, err = up.communicate(timeout=300)
    assert up.returncode == 0, err[-3000:]
    summary = json.loads(out.strip().splitlines()[-1])
    assert any(r["service"] == "viewer" for r in summary.get("restarts", [])), summary.get("restarts")
    assert summary["reached"] is True


def _cmdline(pid: int) -> str:
    try:
        return open(f"/proc/{pid}/cmdline").read().replace("\0", " ")
    except OSError:
        return ""


def _child_of(pid: int, parent: int) -> bool:
    try:
        return int(open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()[1]) == parent
    except (OSError, ValueError, IndexError):
        return False
