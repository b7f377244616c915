"""``python -m services.sim_bridge --scenario services/common/scenarios/lab_gA.toml [--kinematic] [--viewer]``."""

from __future__ import annotations

import sys

from services.runtime import service_main

from .node import SimBridgeCfg, SimBridgeNode

DESCRIPTION = """MuJoCo Go2 in the scenario's lab, the simulated L1 LiDAR, and the stack clock (master).

Publishes go2/low_state, go2/base_state, sim/truth (500 Hz), go2/lidar (10 Hz) and clock;
reads go2/low_cmd (and planner/cmd_vel with --kinematic). Lockstep by default; --realtime
paces the clock to the wall clock. --expect lists the services whose joins tick 0 waits for.
"""


def main(argv: list[str] | None = None) -> int:
    def extra(p):
        p.add_argument(
            "--kinematic",
            action="store_true",
            help="the base follows planner/cmd_vel as the unicycle of eq. (3), legs in the home pose",
        )
        p.add_argument("--viewer", action="store_true", help="open MuJoCo's passive viewer (headless by default)")
        p.add_argument(
            "--join-timeout", type=float, default=60.0, help="give up if expected services have not joined [s]"
        )

    def overrides(a):
        return {"clock_master": True, "join_timeout_s": a.join_timeout}

    return service_main(
        lambda cfg, rt, args: SimBridgeNode(cfg, rt, args),  # --kinematic and --viewer come from args
        SimBridgeCfg,
        argv,
        name="sim_bridge",
        description=DESCRIPTION,
        extra_args=extra,
        runtime_overrides=overrides,
    )


if __name__ == "__main__":
    sys.exit(main())
