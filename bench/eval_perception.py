"""``tandem eval perception --scenario FILE [--json]``: odometry drift and obstacle accuracy.

The robot drives a ~20 m loop through the lab's gaps at 0.35 m/s (a waypoint follower
giving unicycle commands); every 0.1 s the LiDAR frame goes through the perception core,
with the base_state at the frame end as its prior. Figures:

* drift_percent: final planar position error / distance travelled x 100
* yaw_drift_deg: |final yaw error|
* centre_error_cm_max, radius_error_cm_max: over the obstacles that came within 4 m,
  the published map at the end of the run against the scenario
* missed: obstacles not published within 2 frames of the frame they were first within
  4 m and visible (>= 3 returns on them): latency 0, 1 or 2 frames is in time
* false_obstacles: distinct track ids published at some frame while farther than 0.3 m
  from every real obstacle
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
from numpy.typing import NDArray

from bench._perception_sim import Frame
from bench.harness import Timer, emit
from services.common.geometry import planar_from_matrix, pose_to_matrix, wrap_angle
from services.common.scenario import Scenario, load_scenario
from services.perception.core import BasePrior, PerceptionConfig, PerceptionCore
from services.perception.core.config import OdometryCfg

__all__ = ["main", "run_eval"]

DETECT_RANGE = 4.0  # [m]
MATCH = 0.30  # [m] a track within this of a true centre is that obstacle
MAX_LATENCY = 2  # [frames] "detected within 2 frames"


def _visible_counts(points_w: NDArray[np.float64], obstacles: NDArray[np.float64], height: float) -> NDArray[np.int64]:
    """Returns per obstacle: points within 4 cm of its surface (truth-pose world points)."""
    if len(points_w) == 0:
        return np.zeros(len(obstacles), dtype=int)
    ok = (points_w[:, 2] > 0.05) & (points_w[:, 2] < height)
    p = points_w[ok, :2]
    d = np.linalg.norm(p[:, None] - obstacles[None, :, :2], axis=2) - obstacles[None, :, 2]
    return (np.abs(d) < 0.04).sum(axis=0)


def synthetic_source(
    sc: Scenario, distance: float, speed: float, noise: float
) -> tuple[BasePrior, Iterator[Frame], str]:
    """Frames from the analytic L1-like ray caster (services/perception/synthetic.py)."""
    from services.perception.synthetic import (
        LAB_LOOP,
        L1Pattern,
        LabScene,
        simulate_frame,
        unicycle_trajectory,
        waypoint_follower,
    )

    scene = LabScene.from_scenario(sc)
    duration = distance / speed + 6.0
    traj = unicycle_trajectory(waypoint_follower(LAB_LOOP, speed=speed), duration, sc.robot.start)
    pat = L1Pattern()
    # stop at the requested distance
    d = np.concatenate([[0], np.cumsum(np.hypot(np.diff(traj.x), np.diff(traj.y)))])
    t_end = float(np.interp(distance, d, traj.t))
    n = int(t_end / pat.period)
    rng = np.random.default_rng(0)

    def frames() -> Iterator[Frame]:
        for k in range(n):
            f = simulate_frame(scene, traj, k, pat, noise=noise, rng=rng)
            yield f.points, f.time_offsets, f.sensor_in_base, f.period, f.prior, f.truth

    return traj.prior(0.0), frames(), "synthetic analytic ray caster (services/perception/synthetic.py)"


def run_eval(
    scenario: str,
    distance: float = 20.0,
    speed: float = 0.35,
    noise: float = 0.01,
    source: str = "sim",
    cfg: PerceptionConfig | None = None,
    log: Callable[[str], None] | None = None,
    seed: int = 0,
) -> dict[str, Any]:
    """Drive the loop, run every frame through the perception core, return the figures."""
    sc = load_scenario(scenario)
    cfg = cfg or PerceptionConfig(odometry=OdometryCfg(start=sc.robot.start))
    cfg.odometry.start = sc.robot.start
    core = PerceptionCore(cfg)
    if source == "synthetic":
        ref, frames, desc = synthetic_source(sc, distance, speed, noise)
    else:
        from bench._perception_sim import sim_source

        ref, frames, desc = sim_source(sc, distance, speed, seed=seed)
    core.set_reference(ref)
    obs = sc.obstacles_array()
    first_visible = np.full(len(obs), -1)
    first_detected = np.full(len(obs), -1)
    false_ids: set[int] = set()
    travelled = 0.0
    prev: tuple[float, float, float] | None = None
    degraded = 0
    timer = Timer("process")
    k = -1
    for k, (pts, toff, sib, period, prior, truth) in enumerate(frames):
        with timer:
            res = core.process(pts, toff, sib, period, prior)
        degraded += int(res.odometry.degraded and res.odometry.reason not in ("bootstrap",))
        x, y, yaw = planar_from_matrix(truth)
        if prev is not None:
            travelled += math.hypot(x - prev[0], y - prev[1])
        prev = (x, y, yaw)
        # visibility from truth
        T = truth @ pose_to_matrix(sib)
        pw = np.asarray(pts, float) @ T[:3, :3].T + T[:3, 3]
        vis = _visible_counts(pw, obs, sc.world.obstacle_height)
        near = np.hypot(obs[:, 0] - x, obs[:, 1] - y) <= DETECT_RANGE
        newly = (first_visible < 0) & near & (vis >= 3)
        first_visible[newly] = k
        for tr in res.obstacles:
            dd = np.hypot(obs[:, 0] - tr.centre[0], obs[:, 1] - tr.centre[1])
            j = int(np.argmin(dd))
            if dd[j] <= MATCH:
                if first_detected[j] < 0:
                    first_detected[j] = k
            else:
                false_ids.add(tr.id)
        if log and k % 100 == 0:
            log(
                f"frame {k}: odom err {math.hypot(res.odometry.x - x, res.odometry.y - y):.3f} m, "
                f"{len(res.obstacles)} obstacles, {len(res.walls)} walls"
            )
    frames_n = k + 1
    assert prev is not None, f"{scenario}: the drive gave no LiDAR frame (distance {distance} m)"
    # the base_state alone (the robot's own estimate), aligned like the odometry frame
    bx, by, byaw = (
        planar_from_matrix(core.odometry._align @ prior.matrix())
        if prior is not None and core.odometry._align is not None
        else (float("nan"),) * 3
    )
    ex, ey = res.odometry.x - prev[0], res.odometry.y - prev[1]
    pos_err = math.hypot(ex, ey)
    yaw_err = abs(math.degrees(wrap_angle(res.odometry.yaw - prev[2])))
    relevant = np.flatnonzero(first_visible >= 0)
    latency = {
        int(j): (int(first_detected[j] - first_visible[j]) if first_detected[j] >= 0 else None) for j in relevant
    }
    missed = [j for j, lat in latency.items() if lat is None or lat > MAX_LATENCY]
    centre_err: dict[int, float] = {}
    radius_err: dict[int, float] = {}
    final = res.obstacles
    for j in relevant.tolist():
        best = None
        for tr in final:
            d = math.hypot(obs[j, 0] - tr.centre[0], obs[j, 1] - tr.centre[1])
            if d <= MATCH and (best is None or d < best[0]):
                best = (d, tr)
        if best is not None:
            centre_err[int(j)] = round(float(best[0]) * 100, 2)
            radius_err[int(j)] = round(float(abs(best[1].radius - obs[j, 2])) * 100, 2)
    not_in_final = [int(j) for j in relevant if int(j) not in centre_err]
    return {
        "scenario": sc.name,
        "lidar": desc,
        "frames": frames_n,
        "distance_m": round(travelled, 3),
        "final_position_error_m": round(pos_err, 4),
        "drift_percent": round(100 * pos_err / max(travelled, 1e-9), 3),
        "yaw_drift_deg": round(yaw_err, 3),
        "base_state_drift_percent": round(100 * math.hypot(bx - prev[0], by - prev[1]) / max(travelled, 1e-9), 3),
        "base_state_yaw_drift_deg": round(abs(math.degrees(wrap_angle(byaw - prev[2]))), 3),
        "obstacles_within_4m": int(len(relevant)),
        "centre_error_cm_max": max(centre_err.values()) if centre_err else None,
        "radius_error_cm_max": max(radius_err.values()) if radius_err else None,
        "centre_error_cm": centre_err,
        "radius_error_cm": radius_err,
        "detection_latency_frames": latency,
        "max_latency_frames": max([v for v in latency.values() if v is not None], default=None),
        "missed": len(missed) + len([j for j in not_in_final if j not in missed]),
        "missed_ids": sorted(set(int(j) for j in missed) | set(not_in_final)),
        "false_obstacles": len(false_ids),
        "degraded_frames": degraded,
        "bad_input": dict(core.bad_input),
        "walls_reported": int(len(res.walls)),
        "map_stats": dict(core.map.stats),
        "process_median_ms": round(timer.wall.median_ms, 2),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="tandem eval perception", description=__doc__.split("\n")[0])
    ap.add_argument("--scenario", default="lab_gA", help="scenario file or shipped name")
    ap.add_argument("--distance", type=float, default=20.0, help="path length [m]")
    ap.add_argument("--speed", type=float, default=0.35, help="[m/s]")
    ap.add_argument(
        "--lidar",
        choices=["sim", "synthetic"],
        default="sim",
        help="sim: the sim bridge core (default); synthetic: our analytic ray caster",
    )
    ap.add_argument("--noise", type=float, default=0.01, help="synthetic range noise 1-sigma [m]")
    ap.add_argument("--seed", type=int, default=0, help="sim bridge noise seed (LiDAR, estimator)")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    r = run_eval(
        a.scenario, a.distance, a.speed, a.noise, a.lidar, log=lambda s: print(s, file=sys.stderr), seed=a.seed
    )

    def table() -> None:
        for kk, v in r.items():
            print(f"{kk:28s} {v}")

    emit(r, as_json=a.json, table=table)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
