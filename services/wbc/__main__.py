"""``python -m services.wbc``: the whole-body QP service (500 Hz)."""

from __future__ import annotations

import sys

from services.runtime import service_main

from .node import WbcNode, WbcNodeConfig

DESCRIPTION = """Whole-body controller (paper Sec. IV): Pinocchio floating-base dynamics, one proxsuite QP per
tick (qdd, contact forces, torques), swing-foot tracking, GRFs towards loco/plan; publishes
go2/low_cmd (tau_ff + joint PD targets) at 500 Hz. Reads go2/low_state, go2/base_state, loco/plan."""


def main(argv: list[str] | None = None) -> int:
    return service_main(
        lambda cfg, rt, _args: WbcNode(cfg, rt), WbcNodeConfig, argv, name="wbc", description=DESCRIPTION
    )


if __name__ == "__main__":
    sys.exit(main())
