"""``tandem bench perception [--json]``: per-frame cost of KISS-ICP odometry, detection, total.

Frames: the sim bridge's L1 (2,160 rays per 10 Hz frame, mj_multiRay on the MuJoCo lab of
services/common/scenarios/lab_gA.toml, kinematic base along the eval loop), generated before timing;
``--lidar synthetic``: our analytic ray caster with ~2,160 returns per frame. Ours: validation,
per-point deskew and KISS-ICP registration with the base_state guess (``odometry_step``),
then ground/band/voxel/walls/DBSCAN/circle fits and the map update (``detection_step``).
Baseline, same process, same frames: KISS-ICP's own pipeline ``KissICP.register_frame``
(its deskew, voxelisation, registration, map update) with the same KISS config. Both on
one thread (``max_num_threads = 1``, OMP_NUM_THREADS = 1). Headline = total per frame.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import sys  # noqa: E402
from typing import TYPE_CHECKING, Any, NamedTuple  # noqa: E402

import numpy as np  # noqa: E402
from numpy.typing import NDArray  # noqa: E402

from bench.harness import Stats, Timer, emit  # noqa: E402

if TYPE_CHECKING:
    from services.common.scenario import Scenario
    from services.perception.core import BasePrior
    from services.perception.synthetic import Trajectory

__all__ = ["main"]


class _F(NamedTuple):
    """One LiDAR frame as the perception core takes it."""

    points: NDArray[Any]  # (N, 3) sensor frame [m]
    time_offsets: NDArray[Any]  # (N,) [s]
    sensor_in_base: NDArray[np.float64]  # (7,)
    period: float  # [s]
    prior: BasePrior


def _sim_frames(n: int) -> tuple[Scenario, BasePrior, list[_F]]:
    from bench._perception_sim import sim_source
    from services.common.scenario import load_scenario

    sc = load_scenario("lab_gA")
    ref, frames, _ = sim_source(sc, 1e9, 0.35)
    out = []
    for pts, toff, sib, period, prior, _truth in frames:
        out.append(_F(np.array(pts), np.array(toff), np.array(sib), period, prior))
        if len(out) >= n:
            break
    return sc, ref, out


def _frames(n: int, target_points: int) -> tuple[Scenario, Trajectory, list[_F]]:
    from services.common.scenario import load_scenario
    from services.perception.synthetic import (
        LAB_LOOP,
        L1Pattern,
        LabScene,
        simulate_frame,
        unicycle_trajectory,
        waypoint_follower,
    )

    sc = load_scenario("lab_gA")
    scene = LabScene.from_scenario(sc)
    traj = unicycle_trajectory(waypoint_follower(LAB_LOOP), n * 0.1 + 1.0, sc.robot.start)
    probe = simulate_frame(scene, traj, 0, L1Pattern())
    pat = L1Pattern(points_per_frame=int(round(2160 * target_points / max(len(probe.points), 1))))
    rng = np.random.default_rng(0)
    frames = [simulate_frame(scene, traj, k, pat, rng=rng) for k in range(n)]
    return sc, traj, [_F(f.points, f.time_offsets, f.sensor_in_base, f.period, f.prior) for f in frames]


def _stats(s: Stats) -> dict[str, float]:
    return {"median_ms": round(s.median_ms, 3), "p99_ms": round(s.p99_ms, 3), "mean_ms": round(s.mean_ms, 3)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="tandem bench perception", description=__doc__.split("\n")[0])
    ap.add_argument("--frames", type=int, default=200, help="frames to time (20 s of the loop)")
    ap.add_argument("--points", type=int, default=2160, help="target returns per frame")
    ap.add_argument("--lidar", choices=["sim", "synthetic"], default="sim")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    from kiss_icp.kiss_icp import KissICP

    from services.perception.core import PerceptionConfig, PerceptionCore
    from services.perception.core.config import OdometryCfg
    from services.perception.core.odometry import kiss_config

    print(f"generating {a.frames} frames ...", file=sys.stderr)
    if a.lidar == "sim":
        sc, ref, frames = _sim_frames(a.frames)
    else:
        sc, traj, frames = _frames(a.frames, a.points)
        ref = traj.prior(0.0)
    cfg = PerceptionConfig(odometry=OdometryCfg(start=sc.robot.start, max_num_threads=1))
    core = PerceptionCore(cfg)
    core.set_reference(ref)
    # the bootstrap frames go into the map unregistered: not timed; thread CPU time beside
    # the wall time (the shared machine preempts, wall time overstates)
    skip = cfg.odometry.bootstrap_frames
    t_tot = Timer("ours: total", warmup=skip)
    t_odo = Timer("ours: KISS-ICP step (odometry_step)", warmup=skip)
    t_det = Timer("ours: detection + map", warmup=skip)
    t_base = Timer("baseline: KissICP.register_frame", warmup=skip)
    for f in frames:
        with t_tot:
            with t_odo:
                est, scan, _ = core.odometry_step(f.points, f.time_offsets, f.sensor_in_base, f.period, f.prior)
            with t_det:
                if scan is not None:
                    core.detection_step(est, scan)
    kiss = KissICP(kiss_config(cfg.odometry))
    for f in frames:
        pts, ts = f.points.astype(np.float64), f.time_offsets.astype(np.float64)
        with t_base:
            kiss.register_frame(pts, ts)
    tot, base = _stats(t_tot.wall), _stats(t_base.wall)
    out = {
        "median_ms": tot["median_ms"],
        "p99_ms": tot["p99_ms"],
        "baseline_median_ms": base["median_ms"],
        "baseline_p99_ms": base["p99_ms"],
        "ratio": round(base["median_ms"] / max(tot["median_ms"], 1e-9), 3),
        "kiss_icp_step": _stats(t_odo.wall),
        "detection_step": _stats(t_det.wall),
        "total": tot,
        "baseline_kiss_register_frame": base,
        "cpu_total": _stats(t_tot.cpu),
        "cpu_baseline": _stats(t_base.cpu),
        "points_per_frame_mean": round(float(np.mean([len(f.points) for f in frames])), 1),
        "frames_timed": t_tot.wall.n,
        "target_total_median_ms": 25.0,
        "threads": 1,
        "lidar": a.lidar,
    }

    def table() -> None:
        print(f"perception per frame, {out['points_per_frame_mean']} points, {out['frames_timed']} frames, 1 thread")
        print(f"{'part':36s} {'median ms':>10s} {'p99 ms':>10s}")
        for t in (t_odo, t_det, t_tot, t_base):
            print(f"{t.name:36s} {t.wall.median_ms:10.2f} {t.wall.p99_ms:10.2f}")
        for name, t in (("thread CPU: ours total", t_tot), ("thread CPU: baseline", t_base)):
            print(f"{name:36s} {t.cpu.median_ms:10.2f} {t.cpu.p99_ms:10.2f}")
        print(f"ratio baseline/ours (median wall) {out['ratio']:.3f}; target total <= 25 ms median")

    emit(out, as_json=a.json, table=table)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
