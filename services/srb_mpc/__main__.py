"""``python -m services.srb_mpc``: the SRB NMPC service (60 Hz)."""

from __future__ import annotations

import sys

from services.runtime import service_main

from .node import SrbMpcConfig, SrbMpcNode

DESCRIPTION = """Single-rigid-body NMPC (paper Sec. IV): trot scheduler, base reference from planner/cmd_vel,
RTI-SQP on the SRB dynamics (CasADi + proxsuite); publishes loco/plan at 60 Hz.
Reads go2/low_state, go2/base_state, planner/cmd_vel (or --cmd-schedule)."""


def main(argv: list[str] | None = None) -> int:
    return service_main(
        lambda cfg, rt, _args: SrbMpcNode(cfg, rt), SrbMpcConfig, argv, name="srb_mpc", description=DESCRIPTION
    )


if __name__ == "__main__":
    sys.exit(main())
