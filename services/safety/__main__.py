"""python -m services.safety: the robot-side safety stage (CBF filter of every velocity command)."""

from __future__ import annotations

import sys

DESCRIPTION = """Robot-side safety stage: every planner/cmd_vel (whoever sent it) filtered by a zero-horizon
discrete-time CBF on the unicycle against perception's obstacles and walls (the robot's footprint,
gamma and margin as config); stale or missing commands, odometry or obstacles, an e-stop or degraded
odometry slow or stop it. Publishes safety/cmd_vel (what srb_mpc and the kinematic base use).
--safety-enabled false: the paper's behaviour (no filter; staleness and stops only)."""


def main(argv: list[str] | None = None) -> int:
    from services.runtime import service_main

    from .node import SafetyNode, SafetyNodeConfig

    return service_main(
        lambda cfg, rt, _args: SafetyNode(cfg, rt), SafetyNodeConfig, argv, name="safety", description=DESCRIPTION
    )


if __name__ == "__main__":
    sys.exit(main())
