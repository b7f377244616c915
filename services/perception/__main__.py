"""``python -m services.perception --scenario lab_gA``: KISS-ICP odometry and obstacle detection."""

from __future__ import annotations

import sys

from services.runtime import service_main

from .node import PerceptionNode, PerceptionNodeCfg

DESCRIPTION = """LiDAR odometry (KISS-ICP, fused with the base_state motion) and obstacle detection
(open3d: ground plane, height band, voxel grid, DBSCAN, circle fits; walls as segments).

Reads go2/lidar and go2/base_state; publishes perception/odometry and perception/obstacles
at the frame rate (10 Hz). --scenario aligns the odometry frame with its robot.start.
"""


def main(argv: list[str] | None = None) -> int:
    return service_main(
        lambda cfg, rt, _args: PerceptionNode(cfg, rt),
        PerceptionNodeCfg,
        argv,
        name="perception",
        description=DESCRIPTION,
    )


if __name__ == "__main__":
    sys.exit(main())
