"""python -m services.viewer: the stack live in Foxglove (a WebSocket server, Foxglove's schemas).

Outside the lockstep barrier, on the wall clock whatever the stack's clock: it only listens.
Open Foxglove, "Open connection", Foxglove WebSocket, the --listen URL (docs/foxglove.md).
"""

from __future__ import annotations

import sys


def main(argv: list[str] | None = None) -> int:
    from services.runtime import service_main

    from .node import ViewerConfig, ViewerNode

    return service_main(
        lambda cfg, rt, _args: ViewerNode(cfg, rt),
        ViewerConfig,
        argv,
        name="viewer",
        description=__doc__,
        runtime_overrides=lambda _a: {"clock": "wall"},
    )


if __name__ == "__main__":
    sys.exit(main())
