"""Frames for the perception eval from the sim bridge's core (in-process, kinematic mode).

``SimCore`` (services/sim_bridge, docs/sim_bridge.md) in kinematic mode: the base is the
unicycle of eq. (3) following our waypoint follower's (v, omega) each 2 ms tick; every
50th tick brings an L1 frame (mj_multiRay on the MuJoCo lab) and the bridge's
``go2/base_state`` (truth through its estimator-noise model) of the same tick.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from services.common.geometry import matrix_from_xyz_quat
from services.common.scenario import Scenario
from services.perception.core import BasePrior

Frame = tuple[Any, Any, Any, float, BasePrior, NDArray[np.float64]]  # points, times, sensor pose, period, prior, truth

__all__ = ["sim_source", "prior_from_base_state"]


def prior_from_base_state(bs: Any) -> BasePrior:
    """The perception prior of a ``BaseState`` message."""
    return BasePrior(
        np.asarray(bs.position, float),
        np.asarray(bs.quat, float),
        np.asarray(bs.lin_vel, float),
        np.asarray(bs.ang_vel, float),
    )


def sim_source(
    sc: Scenario,
    distance: float,
    speed: float,
    seed: int = 0,
    waypoints: Sequence[tuple[float, float]] | None = None,
) -> tuple[BasePrior, Iterator[Frame], str]:
    """(prior at the start, the frames until ``distance`` [m] is driven at ``speed`` [m/s], a description)."""
    from services.perception.synthetic import LAB_LOOP, waypoint_follower
    from services.sim_bridge.core import KinematicCfg, SimCfg, SimCore

    core = SimCore(sc, SimCfg(seed=seed, kinematic=KinematicCfg(enabled=True)))
    cmd = waypoint_follower(waypoints or LAB_LOOP, speed=speed)
    first = core.step(cmd_vel=(0.0, 0.0))  # the robot at the start, before it moves
    ref = prior_from_base_state(first.base_state)

    def frames() -> Iterator[Frame]:
        travelled = 0.0
        prev = None
        out = first
        while travelled < distance:
            tr: Any = out.truth
            yaw = float(tr.yaw)
            out = core.step(cmd_vel=cmd(core.t, (float(tr.position[0]), float(tr.position[1]), yaw)))
            now: Any = out.truth
            p = now.position
            if prev is not None:
                travelled += math.hypot(p[0] - prev[0], p[1] - prev[1])
            prev = (float(p[0]), float(p[1]))
            if out.lidar is not None:
                s = out.lidar
                truth = matrix_from_xyz_quat(now.position, now.quat)
                yield (
                    s.points,
                    s.time_offsets,
                    s.sensor_in_base,
                    s.frame_period,
                    prior_from_base_state(out.base_state),
                    truth,
                )

    return ref, frames(), f"sim_bridge SimCore L1 (mj_multiRay on the MuJoCo lab), kinematic mode, seed {seed}"


def plan_loop(
    sc: Scenario,
    clearance: float = 0.45,
    wall_clearance: float = 0.5,
    prefer: float = 0.9,
    resolution: float = 0.05,
    spacing: float = 0.3,
    laps: int = 3,
) -> list[tuple[float, float]]:
    """Waypoints of a collision-free drive through any walled lab: from the start onto a ring.

    The ring visits eight points on an ellipse around the room's middle (semi-axes 0.32 and
    0.27 of the room, counter-clockwise from the point nearest the start); each leg is the
    cheapest 8-connected grid path (``resolution``) over cells at least ``clearance`` [m]
    from every obstacle surface and ``wall_clearance`` [m] from the walls, with a cost that
    grows inside ``prefer`` [m] of a surface (so passages are taken down their middle).
    A target inside a keep-out snaps to the nearest reachable free cell. The path is
    resampled every ``spacing`` [m] and the ring repeated ``laps`` times.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra

    sx, sy = sc.world.size
    nx, ny = int(round(sx / resolution)) + 1, int(round(sy / resolution)) + 1
    gx, gy = np.meshgrid(np.arange(nx) * resolution, np.arange(ny) * resolution, indexing="ij")
    d = np.full(gx.shape, np.inf)
    for cx, cy, r in sc.obstacles_array():
        d = np.minimum(d, np.hypot(gx - cx, gy - cy) - r)
    dwall = np.minimum(np.minimum(gx, sx - gx), np.minimum(gy, sy - gy))
    free = (d >= clearance) & ((dwall >= wall_clearance) | (not sc.world.walls))
    cost = 1.0 + 4.0 * np.clip((prefer - d) / max(prefer - clearance, 1e-9), 0.0, None)
    idx = np.arange(nx * ny).reshape(nx, ny)
    rows, cols, w = [], [], []
    for di, dj in ((1, 0), (0, 1), (1, 1), (1, -1)):
        a = (slice(0, nx - di), slice(max(0, -dj), ny - max(0, dj)))
        b = (slice(di, nx), slice(max(0, dj), ny + min(0, dj)))
        ok = free[a] & free[b]
        rows.append(idx[a][ok])
        cols.append(idx[b][ok])
        w.append((math.hypot(di, dj) * 0.5 * (cost[a] + cost[b]))[ok])
    n = nx * ny
    graph = coo_matrix((np.concatenate(w), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n)).tocsr()

    def cell(x: float, y: float) -> int:
        return int(idx[int(np.clip(round(x / resolution), 0, nx - 1)), int(np.clip(round(y / resolution), 0, ny - 1))])

    start = cell(sc.robot.start[0], sc.robot.start[1])
    dist0 = dijkstra(graph, directed=False, indices=start)
    reach = np.isfinite(dist0).reshape(nx, ny)
    if reach.sum() <= 1:  # the start is inside a keep-out: nothing this tool can drive
        return [(float(sc.robot.start[0]), float(sc.robot.start[1]))]

    def snap(x: float, y: float) -> int:
        return int(np.argmin(np.where(reach, np.hypot(gx - x, gy - y), np.inf)))

    cx0, cy0 = sx / 2, sy / 2
    a0 = math.atan2(sc.robot.start[1] - cy0, sc.robot.start[0] - cx0)
    ring = [
        snap(cx0 + 0.32 * sx * math.cos(a0 + k * math.pi / 4), cy0 + 0.27 * sy * math.sin(a0 + k * math.pi / 4))
        for k in range(8)
    ]
    _, pred = dijkstra(graph, directed=False, indices=[start, *ring], return_predecessors=True)

    def leg(k: int, dst: int) -> list[int]:
        src = start if k == 0 else ring[k - 1]
        out = [dst]
        while out[-1] != src:
            out.append(int(pred[k, out[-1]]))
        return out[::-1]

    cells = leg(0, ring[0])
    loop: list[int] = []
    for k in range(8):
        loop += leg(k + 1, ring[(k + 1) % 8])[1:]
    cells += loop * laps
    xy = np.column_stack([gx.ravel()[cells], gy.ravel()[cells]])
    s_cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
    s = np.arange(spacing, s_cum[-1] + 1e-9, spacing)
    return [
        (round(float(x), 3), round(float(y), 3))
        for x, y in zip(np.interp(s, s_cum, xy[:, 0]), np.interp(s, s_cum, xy[:, 1]), strict=True)
    ]
