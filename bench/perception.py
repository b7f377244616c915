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
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

__all__ = ["main"]


class _F:
    def __init__(self, points, time_offsets, sensor_in_base, period, prior):
        self.points, self.time_offsets, self.sensor_in_base, self.period, self.prior = (
            points,
            time_offsets,
            sensor_in_base,
            period,
            prior,
        )


def _sim_frames(n: int):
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


def _frames(n: int, target_points: int):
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
    return sc, traj, [simulate_frame(scene, traj, k, pat, rng=rng) for k in range(n)]


def _stats(a: list[float]) -> dict:
    x = 1e3 * np.asarray(a)
    return {
        "median_ms": round(float(np.median(x)), 3),
        "p99_ms": round(float(np.percentile(x, 99)), 3),
        "mean_ms": round(float(np.mean(x)), 3),
    }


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
    cfg = PerceptionConfig(odometry=OdometryCfg(start=tuple(sc.robot.start), max_num_threads=1))
    core = PerceptionCore(cfg)
    core.set_reference(ref)
    t_odo, t_det, t_tot, t_base = [], [], [], []
    c_tot, c_base = [], []  # thread CPU time: the shared machine preempts, wall time overstates
    skip = cfg.odometry.bootstrap_frames
    for k, f in enumerate(frames):
        c0 = time.thread_time()
        t0 = time.perf_counter()
        est, scan, _ = core.odometry_step(f.points, f.time_offsets, f.sensor_in_base, f.period, f.prior)
        t1 = time.perf_counter()
        if scan is not None:
            core.detection_step(est, scan)
        t2 = time.perf_counter()
        c2 = time.thread_time()
        if k >= skip:
            c_tot.append(c2 - c0)
            t_odo.append(t1 - t0)
            t_det.append(t2 - t1)
            t_tot.append(t2 - t0)
    kiss = KissICP(kiss_config(cfg.odometry))
    for k, f in enumerate(frames):
        pts, ts = f.points.astype(np.float64), f.time_offsets.astype(np.float64)
        c0 = time.thread_time()
        t0 = time.perf_counter()
        kiss.register_frame(pts, ts)
        if k >= skip:
            t_base.append(time.perf_counter() - t0)
            c_base.append(time.thread_time() - c0)
    tot, base = _stats(t_tot), _stats(t_base)
    out = {
        "median_ms": tot["median_ms"],
        "p99_ms": tot["p99_ms"],
        "baseline_median_ms": base["median_ms"],
        "baseline_p99_ms": base["p99_ms"],
        "ratio": round(base["median_ms"] / max(tot["median_ms"], 1e-9), 3),
        "kiss_icp_step": _stats(t_odo),
        "detection_step": _stats(t_det),
        "total": tot,
        "baseline_kiss_register_frame": base,
        "cpu_total": _stats(c_tot),
        "cpu_baseline": _stats(c_base),
        "points_per_frame_mean": round(float(np.mean([len(f.points) for f in frames])), 1),
        "frames_timed": len(t_tot),
        "target_total_median_ms": 25.0,
        "threads": 1,
        "lidar": a.lidar,
    }
    if a.json:
        print(json.dumps(out))
    else:
        print(f"perception per frame, {out['points_per_frame_mean']} points, {len(t_tot)} frames, 1 thread")
        print(f"{'part':34s} {'median ms':>10s} {'p99 ms':>10s}")
        for name, s in (
            ("ours: KISS-ICP step (odometry_step)", out["kiss_icp_step"]),
            ("ours: detection + map", out["detection_step"]),
            ("ours: total", tot),
            ("baseline: KissICP.register_frame", base),
        ):
            print(f"{name:34s} {s['median_ms']:10.2f} {s['p99_ms']:10.2f}")
        print(
            f"{'thread CPU: ours total':34s} {out['cpu_total']['median_ms']:10.2f} {out['cpu_total']['p99_ms']:10.2f}"
        )
        print(
            f"{'thread CPU: baseline':34s} {out['cpu_baseline']['median_ms']:10.2f} {out['cpu_baseline']['p99_ms']:10.2f}"
        )
        print(f"ratio baseline/ours (median wall) {out['ratio']:.3f}; target total <= 25 ms median")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
