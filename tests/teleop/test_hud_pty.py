"""A real keyboard teleop process on a pseudo-terminal: keys in, the HUD line out on the same
terminal, with the planner's takeover (from a real planner/status over a real router) in words."""

from __future__ import annotations

import os
import pty
import re
import select
import subprocess
import sys
import time

import numpy as np
import zenoh

import shared_msgs
from shared_msgs import Header, topics
from shared_msgs.planner import CmdVel, PlannerStatus
from tests.conftest import REPO, env


def _read_until(fd: int, pattern: str, timeout: float, buf: list[str]) -> bool:
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        r, _, _ = select.select([fd], [], [], 0.2)
        if r:
            try:
                buf.append(os.read(fd, 65536).decode(errors="replace"))
            except OSError:
                return False
            if re.search(pattern, "".join(buf)):
                return True
    return False


def test_keyboard_hud_on_its_terminal(router, tmp_path):
    master, slave = pty.openpty()
    log = open(tmp_path / "teleop.log", "w")
    p = subprocess.Popen(
        [sys.executable, "-m", "services.teleop", "--operator", "keyboard", "--clock", "wall"]
        + ["--connect", router.endpoint],
        stdin=slave,
        stdout=log,
        stderr=subprocess.STDOUT,
        cwd=REPO,
        env=env(),
        start_new_session=True,
    )
    os.close(slave)
    buf: list[str] = []
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", f'["{router.endpoint}"]')
    s = zenoh.open(conf)
    try:
        assert _read_until(master, r"keys: w/s speed", 60, buf), "".join(buf)[-2000:]  # the terminal is raw now
        assert _read_until(master, r"waiting for the planner", 10, buf), "".join(buf)[-2000:]
        os.write(master, b"w")
        time.sleep(0.2)
        os.write(master, b"w")  # two steps of a quarter of 0.4 m/s
        assert _read_until(master, r"you v \+0\.20 w \+0\.00 DEADMAN", 10, buf), "".join(buf)[-2000:]
        assert not re.search(r"\bt +\d+\.\d", "".join(buf)), "wall clock: no stack time shown"
        # a planner that took over: status and command published on the bus
        st_key = topics.key("go2", topics.PLANNER_STATUS)
        cmd_key = topics.key("go2", topics.CMD_VEL)
        seen = False
        t_end = time.monotonic() + 15
        while time.monotonic() < t_end and not seen:
            os.write(master, b"w")  # keep the deadman held
            st = PlannerStatus(
                header=Header(stamp_ns=time.time_ns()),
                u=np.array([0.1, 0.2]),
                mode="autonomy",
                lam=1.0,
                takeover=True,
                min_barrier=0.3,
            )
            s.put(st_key, shared_msgs.encode(st))
            s.put(cmd_key, shared_msgs.encode(CmdVel(header=Header(stamp_ns=time.time_ns()), v=0.1, omega=0.2)))
            seen = _read_until(master, r"autonomy lam 1\.00 \| robot v \+0\.10 w \+0\.20 .*TAKEOVER", 0.1, buf)
        assert seen, "".join(buf)[-2000:]
        os.write(master, b" ")  # e-stop
        assert _read_until(master, r"E-STOP latched", 10, buf)
    finally:
        s.close()
        p.terminate()
        try:
            p.wait(timeout=20)
        finally:
            os.close(master)
            log.close()
    assert p.returncode in (0, -15), (tmp_path / "teleop.log").read_text()[-2000:]
    text = "".join(buf)
    assert "Traceback" not in text
    # one line redrawn in place: carriage returns, no stream of newlines
    assert text.count("\r\x1b[K") + text.count("\x1b[K\r") >= 3 and text.count("\n") < 5
