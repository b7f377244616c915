"""python -m services.teleop: the operator's command (joystick, keyboard, simulated) at 50 Hz."""

from __future__ import annotations

import sys


def main(argv: list[str] | None = None) -> int:
    from services.runtime import service_main

    from .node import TeleopConfig, TeleopNode

    return service_main(
        lambda cfg, rt, _args: TeleopNode(cfg, rt), TeleopConfig, argv, name="teleop", description=__doc__
    )


if __name__ == "__main__":
    sys.exit(main())
