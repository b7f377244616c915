"""A plain joint PD to the home pose as a real service (for the process-level sim test).

``python -m tests.sim_bridge.pd_node --summary FILE`` with the runtime flags. Publishes
``go2/low_cmd`` at 500 Hz (deadline one tick) from the visible ``go2/low_state``; records
every ``sim/truth`` it sees and writes a summary at stop.
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass
from typing import Any

import numpy as np

import shared_msgs
from services.go2_model import HOME_JOINT_ANGLES
from services.runtime import Node, RuntimeConfig, service_main
from shared_msgs import CmdVel, Header, LowCmd, topics


@dataclass
class PdCfg:
    kp: float = 60.0
    kd: float = 5.0
    stop_after_s: float = 0.0  # > 0: stop sending commands after this much stack time (watchdog test)
    summary: str = ""
    cmd_v: float = 0.0  # != 0: also publish planner/cmd_vel (v, omega) at 10 Hz (kinematic-mode test)
    cmd_omega: float = 0.0
    wiggle: float = 0.0  # > 0: thigh targets home + wiggle * sin(2 pi 2 Hz t) [rad] (a time-varying command)
    forge: bool = False  # after stop_after_s: put forged copies of the last command every release instead


class PdNode(Node):
    SERVICE = "pd_test"

    def __init__(self, cfg: PdCfg, rt: RuntimeConfig):
        super().__init__(rt, name="pd_test", rate_hz=500.0, deadline_ms=2.0)
        self.cfg = cfg
        self.state = self.latest(topics.LOW_STATE)
        self.truth = self.queue(topics.SIM_TRUTH)
        self.out = self.publisher(topics.LOW_CMD)
        self.vel = self.publisher(topics.CMD_VEL)
        self.seen = 0
        self.fell = False
        self.min_z = 1e9
        self.last = None
        self.lidar = self.queue(topics.LIDAR)
        self.lidar_frames = 0
        self.cmds = 0
        self.forged_releases = 0
        self._raw: Any = None  # a plain Zenoh publisher on go2/low_cmd: headers as the forger writes them

    def on_start(self) -> None:
        if self.cfg.forge:
            self._raw = self.session.declare_publisher(self.key(topics.LOW_CMD))

    def _forge(self, t_ns: int) -> None:
        """A replay of the last command, one stamped 2^62, one stamped 0 by its own source, one
        stamped 0 by a new source: none may keep the bridge out of its watchdog."""
        last = self.out.last_payload
        if last is None or self._raw is None:
            return
        msg = shared_msgs.decode(last, LowCmd)
        n = self.forged_releases
        self._raw.put(last)
        for stamp, seq, source in ((2**62, self.out.seq + n, self.name), (0, self.out.seq + n, self.name)):
            msg.header = Header(stamp_ns=stamp, seq=seq, source=source)
            self._raw.put(shared_msgs.encode(msg))
        msg.header = Header(stamp_ns=0, seq=n, source="intruder")
        self._raw.put(shared_msgs.encode(msg))
        self.forged_releases += 1

    def step(self, t_ns: int) -> None:
        for tr in self.truth.drain():
            self.seen += 1
            self.fell |= tr.fell
            self.min_z = min(self.min_z, float(tr.position[2]))
            self.last = tr
        self.lidar_frames += len(self.lidar.drain())
        if (self.cfg.cmd_v or self.cfg.cmd_omega) and self.tick % 50 == 0:
            self.vel.put(CmdVel(header=Header(), v=self.cfg.cmd_v, omega=self.cfg.cmd_omega))
        if self.cfg.stop_after_s > 0 and t_ns >= self.cfg.stop_after_s * 1e9:
            if self.cfg.forge:
                self._forge(t_ns)
            return
        z = np.zeros(12)
        q = HOME_JOINT_ANGLES.copy()
        if self.cfg.wiggle:
            q[1::3] += self.cfg.wiggle * np.sin(2 * np.pi * 2.0 * t_ns * 1e-9)
        self.out.put(
            LowCmd(header=Header(), q=q, dq=z, kp=np.full(12, self.cfg.kp), kd=np.full(12, self.cfg.kd), tau=z.copy())
        )
        self.cmds += 1

    def on_stop(self) -> None:
        if self.cfg.summary:
            with open(self.cfg.summary, "w") as f:
                json.dump(
                    {
                        "truth_seen": self.seen,
                        "fell": self.fell,
                        "min_z": self.min_z,
                        "cmds": self.cmds,
                        "forged_releases": self.forged_releases,
                        "lidar_frames": self.lidar_frames,
                        "last_tick": None if self.last is None else self.last.tick,
                        "last_position": None if self.last is None else self.last.position.tolist(),
                    },
                    f,
                )


def main(argv=None) -> int:
    return service_main(
        lambda cfg, rt, _args: PdNode(cfg, rt), PdCfg, argv, name="pd_test", description="plain joint PD test service"
    )


if __name__ == "__main__":
    sys.exit(main())
