"""python -m services.ros2_bridge: ROS 2 topics (DDS, ROS 2 names and types) for the stack."""

from __future__ import annotations

import sys


def main(argv: list[str] | None = None) -> int:
    from services.runtime import service_main

    from .node import Ros2BridgeConfig, Ros2BridgeNode

    return service_main(
        lambda cfg, rt, _args: Ros2BridgeNode(cfg, rt),
        Ros2BridgeConfig,
        argv,
        name="ros2_bridge",
        description=__doc__,
    )


if __name__ == "__main__":
    sys.exit(main())
