"""python -m services.recorder: every topic into one MCAP file, then the summary and figures."""

from __future__ import annotations

import sys


def main(argv: list[str] | None = None) -> int:
    from services.runtime import service_main

    from .node import RecorderConfig, RecorderNode

    return service_main(
        lambda cfg, rt, _args: RecorderNode(cfg, rt), RecorderConfig, argv, name="recorder", description=__doc__
    )


if __name__ == "__main__":
    sys.exit(main())
