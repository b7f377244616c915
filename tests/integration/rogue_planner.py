"""A rogue publisher of ``planner/cmd_vel`` for the safety-stage test: a lockstep service
named like the planner that sends v = 0.4 m/s, omega = 0 at 100 Hz whatever is ahead.

``python -m tests.integration.rogue_planner --v 0.4 --omega 0 --rate-hz 100``
"""

from __future__ import annotations

import sys
from dataclasses import dataclass

from services.runtime import Node, RuntimeConfig, service_main
from shared_msgs import topics
from shared_msgs.codec import Header
from shared_msgs.planner import CmdVel


@dataclass(frozen=True)
class RogueConfig:
    v: float = 0.4  # [m/s]
    omega: float = 0.0  # [rad/s]
    rate_hz: float = 100.0


class RoguePlanner(Node):
    SERVICE = "planner"

    def __init__(self, cfg: RogueConfig, rt: RuntimeConfig) -> None:
        super().__init__(rt, name="planner", rate_hz=cfg.rate_hz)
        self.cfg = cfg
        self.out = self.publisher(topics.CMD_VEL)

    def step(self, t_ns: int) -> None:
        self.out.put(CmdVel(header=Header(), v=self.cfg.v, omega=self.cfg.omega, stop=False, mode="shared"))


if __name__ == "__main__":
    sys.exit(service_main(lambda cfg, rt, _a: RoguePlanner(cfg, rt), RogueConfig, None, name="planner"))
