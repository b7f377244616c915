"""`tandem up --operator keyboard` on a pseudo-terminal: the implied wall-clock pacing is said, the
teleop started by the launcher draws its HUD on the same terminal and takes the keys from it, and
the run's progress bar stays off that terminal (the HUD owns it)."""

from __future__ import annotations

import os
import pty
import select
import subprocess
import sys
import time

from tests.conftest import REPO, env, free_port


def test_keyboard_hud_under_tandem_up(tmp_path):
    master, slave = pty.openpty()
    p = subprocess.Popen(
        [sys.executable, "-m", "deploy.cli", "up", "--operator", "keyboard", "--kinematic", "--duration", "6"]
        + ["--port", str(free_port()), "--run-dir", str(tmp_path), "--table-every", "1000"],
        stdin=slave,
        stdout=slave,
        stderr=slave,
        cwd=REPO,
        env=env(),
        start_new_session=True,
    )
    os.close(slave)
    buf = b""
    last_key = 0.0
    t_end = time.monotonic() + 400
    try:
        while time.monotonic() < t_end and p.poll() is None:
            r, _, _ = select.select([master], [], [], 0.2)
            if r:
                try:
                    buf += os.read(master, 65536)
                except OSError:
                    break
            if b"keys:" in buf and time.monotonic() - last_key > 0.3:
                os.write(master, b"w")  # hold the deadman, speed up
                last_key = time.monotonic()
        p.wait(timeout=120)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
        os.close(master)
    text = buf.decode(errors="replace")
    assert "Traceback" not in text, text[-3000:]
    assert "--operator keyboard: paced by the wall clock" in text
    frames = [f for f in text.split("\r") if "| you v" in f]
    assert frames, text[-3000:]
    assert any("DEADMAN" in f and "you v +0." in f and "you v +0.00" not in f for f in frames), frames[-5:]
    assert any(" lam " in f and "robot v" in f for f in frames), frames[-5:]  # the planner's side, live
    assert "[run] " not in text  # no progress bar under the HUD
    assert (tmp_path / "summary.json").exists()
