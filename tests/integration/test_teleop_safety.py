"""Deadman and e-stop end to end: a joystick device (a FIFO speaking the Linux js protocol)
-> teleop process -> planner process -> planner/cmd_vel, over a real router, wall clock."""

from __future__ import annotations

import os
import struct
import time

import numpy as np
import zenoh

import shared_msgs as m
from services.runtime import RuntimeConfig, zenoh_config
from tests.conftest import spawn


def _ev(value, typ, num):
    return struct.pack("<IhBB", 0, value, typ, num)


def test_deadman_and_estop_through_teleop_and_planner(router, tmp_path):
    js = tmp_path / "js0"
    os.mkfifo(js)
    fd = os.open(js, os.O_RDWR | os.O_NONBLOCK)
    teleop = spawn(
        [
            "-m",
            "services.teleop",
            "--operator",
            "joystick",
            "--device",
            str(js),
            "--clock",
            "wall",
            "--connect",
            router.endpoint,
        ],
        tmp_path / "teleop.log",
    )
    planner = spawn(
        ["-m", "services.planner", "--clock", "wall", "--connect", router.endpoint], tmp_path / "planner.log"
    )
    s = zenoh.open(zenoh_config(RuntimeConfig(connect=[router.endpoint])))
    cmds: list = []
    teleops: list = []
    s.declare_subscriber(
        "tandem/go2/planner/cmd_vel", lambda smp: cmds.append(m.decode(smp.payload.to_bytes(), m.CmdVel))
    )
    s.declare_subscriber(
        "tandem/go2/teleop/command", lambda smp: teleops.append(m.decode(smp.payload.to_bytes(), m.TeleopCommand))
    )
    pubs = {
        k: s.declare_publisher(f"tandem/go2/{k}")
        for k in ("perception/odometry", "perception/obstacles", "mission/goal")
    }
    seq = [0]

    def feed(seconds: float) -> None:
        t_end = time.monotonic() + seconds
        while time.monotonic() < t_end:
            h = m.Header(stamp_ns=time.time_ns(), seq=seq[0], source="test")
            seq[0] += 1
            pubs["perception/odometry"].put(
                m.encode(m.Odometry(header=h, x=1.0, y=1.0, yaw=0.0, covariance=np.eye(3) * 1e-4))
            )
            pubs["perception/obstacles"].put(
                m.encode(
                    m.Obstacles(
                        header=h,
                        centres=np.array([[3.0, 2.5]]),
                        radii=np.array([0.125]),
                        ids=np.array([1]),
                        confidence=np.array([1.0]),
                    )
                )
            )
            pubs["mission/goal"].put(m.encode(m.MissionGoal(header=h, x=4.0, y=1.0, yaw=0.0)))
            time.sleep(0.05)

    try:
        feed(6.0)  # services start, the planner builds its solver
        os.write(fd, _ev(-32767, 2, 1))  # left stick full forward
        os.write(fd, _ev(1, 1, 4))  # L1: deadman held
        n0 = len(cmds)
        feed(2.0)
        held = [t for t in teleops[-20:]]
        assert len(held) >= 10, (tmp_path / "teleop.log").read_text()[-2000:]
        assert all(t.deadman and abs(t.v - 0.4) < 1e-9 and not t.estop for t in held[-10:])
        moving = cmds[n0 + 5 :]
        assert moving and all(not c.stop for c in moving) and all(c.v > 0.05 for c in moving[-5:])
        os.write(fd, _ev(0, 1, 4))  # deadman released: the joystick sends nothing
        feed(1.0)
        assert len(teleops) >= 10 and all(not t.deadman and t.v == 0.0 for t in teleops[-10:])
        os.write(fd, _ev(1, 1, 4))
        os.write(fd, _ev(1, 1, 1))  # Circle: e-stop
        n1 = len(cmds)
        feed(1.5)
        stopped = cmds[n1 + 3 :]
        assert stopped and all(c.stop and c.v == 0.0 and c.omega == 0.0 for c in stopped)
        assert all(t.estop for t in teleops[-10:])
    finally:
        s.close()
        for p in (teleop, planner):
            p.terminate()
            p.wait(timeout=30)
        os.close(fd)
    assert teleop.returncode == 0 and planner.returncode == 0
