"""``python -m services.go2_bridge``: the real Go2's low-level bridge (see docs/hardware.md)."""

import sys

from services.runtime import service_main

from .config import Go2BridgeConfig
from .node import Go2BridgeNode


def main(argv: list[str] | None = None) -> int:
    return service_main(
        lambda cfg, rt, _args: Go2BridgeNode(cfg, rt),
        Go2BridgeConfig,
        argv,
        name="go2_bridge",
        description="Unitree Go2 low-level bridge over DDS (rt/lowcmd, rt/lowstate) and state estimator.\n"
        "Runs on the wall clock. Start with --dry-run on a hung robot first (docs/hardware.md).",
        runtime_overrides=lambda a: {"clock": "wall"},
    )


if __name__ == "__main__":
    sys.exit(main())
