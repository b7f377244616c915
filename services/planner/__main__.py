"""python -m services.planner: the high-level planner service (CBF-based ANMPC, 10 Hz)."""

from __future__ import annotations

import sys


def main(argv: list[str] | None = None) -> int:
    from services.runtime import service_main

    from .node import PlannerNode, PlannerNodeConfig

    return service_main(
        lambda cfg, rt, _args: PlannerNode(cfg, rt),
        PlannerNodeConfig,
        argv,
        name="planner",
        description="Teleoperator-aware CBF-based adaptive NMPC planner (paper Sec. II-III)",
    )


if __name__ == "__main__":
    sys.exit(main())
