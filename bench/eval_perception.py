"""``tandem eval perception``: odometry drift and obstacle accuracy on one or many labs.

    tandem eval perception [--scenario A --scenario B ...] [--random 0..19] [--jobs N] [--no-map-walls] [--json]

The robot drives ~20 m at 0.35 m/s (a waypoint follower giving unicycle commands) along a
collision-free loop planned for the lab (``bench/_perception_sim.plan_loop``; ``--route
lab_loop`` drives the fixed loop made for lab_gA); every 0.1 s the LiDAR frame goes through
the perception core, with the base_state at the frame end as its prior, and the scenario
room's walls as known walls as the node gives them (``--no-map-walls``: the map-free
detection). ``--random SPEC``
adds ``random_lab(seed)`` labs (``0..19``, ``3,7``; ``--lab-obstacles``, ``--lab-radius``,
``--lab-size`` change their generator). One row per lab and a summary; ``--json``: one
object ``{"scenarios": [...], "summary": {...}}``. Figures per lab:

* drift_percent: final planar position error / distance travelled x 100
* yaw_drift_deg: |final yaw error|
* centre_error_cm_max, radius_error_cm_max: over the obstacles that came within 4 m,
  the published map at the end of the run against the scenario
* missed: obstacles not published within 2 frames of the frame they were first within
  4 m and visible (>= 3 returns on them): latency 0, 1 or 2 frames is in time
* false_obstacles: distinct track ids published at some frame while farther than 0.3 m
  from every real obstacle
* process_median_ms / process_cpu_median_ms: the perception core's call per frame, wall
  and thread CPU time (the two differ when the machine is loaded)
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from collections.abc import Callable, Iterator, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from bench._perception_sim import Frame
from bench.harness import Timer, emit, machine
from bench.pool import pool_map
from bench.report import failure_sentences
from services.common.geometry import planar_from_matrix, pose_to_matrix, wrap_angle
from services.common.scenario import Scenario, ScenarioError, load_scenario, random_lab
from services.perception.core import BasePrior, PerceptionConfig, PerceptionCore
from services.perception.core.config import OdometryCfg
from services.perception.core.walls import room_walls

__all__ = ["main", "run_eval", "run_many", "summarise", "parse_seeds"]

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
    sc: Scenario, distance: float, speed: float, noise: float, waypoints: Sequence[tuple[float, float]] | None = None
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
    traj = unicycle_trajectory(waypoint_follower(waypoints or LAB_LOOP, speed=speed), duration, sc.robot.start)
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


def route(sc: Scenario, kind: str) -> list[tuple[float, float]]:
    """The drive's waypoints: ``planned`` (a collision-free loop for this lab) or ``lab_loop``."""
    from bench._perception_sim import plan_loop
    from services.perception.synthetic import LAB_LOOP

    if kind == "lab_loop":
        return list(LAB_LOOP)
    if kind == "planned":
        return plan_loop(sc)
    raise ScenarioError.choice("route", kind, ("planned", "lab_loop"))


def run_eval(
    scenario: str | Scenario,
    distance: float = 20.0,
    speed: float = 0.35,
    noise: float = 0.01,
    source: str = "sim",
    cfg: PerceptionConfig | None = None,
    log: Callable[[str], None] | None = None,
    seed: int = 0,
    route_kind: str = "planned",
    map_walls: bool = True,
) -> dict[str, Any]:
    """Drive the loop, run every frame through the perception core, return the figures.

    ``map_walls``: the core is given the scenario room's walls (as the node is); False: map-free."""
    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    cfg = cfg or PerceptionConfig(odometry=OdometryCfg(start=sc.robot.start))
    cfg.odometry.start = sc.robot.start
    core = PerceptionCore(cfg, room_walls(sc.world.size) if map_walls and sc.world.walls else None)
    wps = route(sc, route_kind)
    if source == "synthetic":
        ref, frames, desc = synthetic_source(sc, distance, speed, noise, wps)
    else:
        from bench._perception_sim import sim_source

        ref, frames, desc = sim_source(sc, distance, speed, seed=seed, waypoints=wps)
    core.set_reference(ref)
    obs = sc.obstacles_array()
    first_visible = np.full(len(obs), -1)
    first_detected = np.full(len(obs), -1)
    false_ids: set[int] = set()
    false_at: dict[int, tuple[float, float, int]] = {}  # where and when a false track was first published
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
                false_at.setdefault(tr.id, (float(tr.centre[0]), float(tr.centre[1]), k))
        if log and k % 100 == 0:
            log(
                f"frame {k}: odom err {math.hypot(res.odometry.x - x, res.odometry.y - y):.3f} m, "
                f"{len(res.obstacles)} obstacles, {len(res.walls)} walls"
            )
    frames_n = k + 1
    assert prev is not None, f"{sc.name}: the drive gave no LiDAR frame (distance {distance} m)"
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
        "route": route_kind,
        "map_walls": core.map_walls is not None,
        "false_positions": {int(i): [round(float(v), 3) for v in false_at[i]] for i in sorted(false_ids)},
        "process_median_ms": round(timer.wall.median_ms, 2),
        "process_cpu_median_ms": round(timer.cpu.median_ms, 2),
    }


def parse_seeds(spec: str) -> list[int]:
    """``"0..19"`` (inclusive), ``"3,7,9"`` or a mix ``"0..4,10"`` -> seeds."""
    out: list[int] = []
    for part in spec.split(","):
        part = part.strip()
        try:
            if ".." in part:
                a, b = part.split("..")
                lo, hi = int(a), int(b)
                if hi < lo:
                    raise ValueError
                out += list(range(lo, hi + 1))
            elif part:
                out.append(int(part))
        except ValueError:
            raise ScenarioError(f"--random {spec!r}: expected seeds like 0..19 or 3,7,9 (got {part!r})") from None
    if not out:
        raise ScenarioError(f"--random {spec!r}: no seed in it (expected e.g. 0..19 or 3,7,9)")
    return out


def _job(args: tuple[Any, dict[str, Any]]) -> dict[str, Any]:
    sc, kw = args
    return run_eval(sc, **kw)


def run_many(
    scenarios: Sequence[str | Scenario],
    jobs: int = 1,
    on_result: Callable[[dict[str, Any]], None] | None = None,
    **kw: Any,
) -> list[dict[str, Any]]:
    """:func:`run_eval` on each scenario (``jobs`` processes), results in the given order.

    Every run builds its own sim and perception core from the scenario and the seed, so the
    figures (all but the times) do not depend on ``jobs``."""
    out: list[dict[str, Any]] = []
    if jobs <= 1 or len(scenarios) <= 1:
        for sc in scenarios:
            out.append(run_eval(sc, **kw))
            if on_result:
                on_result(out[-1])
        return out
    import multiprocessing as mp

    for r in pool_map(
        _job, [(sc, kw) for sc in scenarios], jobs, mp_context=mp.get_context("spawn"), label="perception"
    ):
        out.append(r)
        if on_result:
            on_result(r)
    return out


def _passes(r: dict[str, Any]) -> bool:
    return bool(r["missed"] == 0 and r["false_obstacles"] <= 1)


def summarise(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Totals and worst cases over the labs; a lab passes with 0 missed and <= 1 false obstacle."""

    def worst(key: str) -> float | None:
        v = [r[key] for r in rows if r[key] is not None]
        return max(v) if v else None

    med = sorted(r["process_median_ms"] for r in rows)
    return {
        "labs": len(rows),
        "labs_passing": sum(_passes(r) for r in rows),
        "missed_total": sum(r["missed"] for r in rows),
        "false_total": sum(r["false_obstacles"] for r in rows),
        "false_max": max((r["false_obstacles"] for r in rows), default=0),
        "centre_error_cm_max": worst("centre_error_cm_max"),
        "radius_error_cm_max": worst("radius_error_cm_max"),
        "drift_percent_max": worst("drift_percent"),
        "yaw_drift_deg_max": worst("yaw_drift_deg"),
        "process_median_ms_median": med[len(med) // 2] if med else None,
        "process_median_ms_max": worst("process_median_ms"),
        "process_cpu_median_ms_max": worst("process_cpu_median_ms"),
        "degraded_frames_total": sum(r["degraded_frames"] for r in rows),
    }


_COLS = (  # header, width, key, number format
    ("scenario", 22, "scenario", ""),
    ("missed", 6, "missed", "d"),
    ("false", 5, "false_obstacles", "d"),
    ("centre cm", 9, "centre_error_cm_max", ".2f"),
    ("radius cm", 9, "radius_error_cm_max", ".2f"),
    ("drift %", 8, "drift_percent", ".3f"),
    ("yaw deg", 8, "yaw_drift_deg", ".3f"),
    ("frame ms", 8, "process_median_ms", ".2f"),
    ("cpu ms", 7, "process_cpu_median_ms", ".2f"),
)


def _header() -> str:
    return "  ".join(h.ljust(w) if not f else h.rjust(w) for h, w, _, f in _COLS)


def _row(r: dict[str, Any]) -> str:
    cells = []
    for _, w, key, f in _COLS:
        v = r[key]
        cells.append(str(v).ljust(w) if not f else ("-" if v is None else format(v, f)).rjust(w))
    extra = f"  missed ids {r['missed_ids']}" if r["missed"] else ""
    return "  ".join(cells) + extra


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="tandem eval perception", description=__doc__.split("\n")[0])
    ap.add_argument(
        "--scenario", action="append", default=[], help="scenario file or shipped name (repeatable; default lab_gA)"
    )
    ap.add_argument(
        "--random", default="", help="random labs by seed: 0..19, 3,7,9 (services.common.scenario.random_lab)"
    )
    ap.add_argument("--lab-obstacles", type=int, default=10, help="random labs: number of obstacles")
    ap.add_argument("--lab-radius", type=float, default=0.125, help="random labs: obstacle radius [m]")
    ap.add_argument("--lab-size", default="8.1,5.4", help="random labs: room size X,Y [m]")
    ap.add_argument("--route", choices=["planned", "lab_loop"], default="planned", help="the drive (see above)")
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
    ap.add_argument(
        "--no-map-walls",
        action="store_true",
        help="do not give perception the scenario room's walls (the map-free detection)",
    )
    ap.add_argument("--jobs", type=int, default=1, help="labs evaluated in parallel processes (default 1)")
    ap.add_argument("--verbose", action="store_true", help="progress lines on stderr")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    if a.jobs < 1:
        raise ScenarioError.out_of_range("--jobs", a.jobs, 1, os.cpu_count() or 1)
    scenarios: list[str | Scenario] = list(a.scenario)
    if a.random:
        try:
            size = tuple(float(v) for v in a.lab_size.split(","))
        except ValueError:
            size = ()
        if len(size) != 2:
            raise ScenarioError(f"--lab-size {a.lab_size!r}: expected X,Y in metres, e.g. 8.1,5.4")
        for s in parse_seeds(a.random):
            scenarios.append(random_lab(s, n_obstacles=a.lab_obstacles, size=(size[0], size[1]), radius=a.lab_radius))
    if not scenarios:
        scenarios = ["lab_gA"]
    log = (lambda s: print(s, file=sys.stderr)) if a.verbose and a.jobs == 1 else None
    kw = {
        "distance": a.distance,
        "speed": a.speed,
        "noise": a.noise,
        "source": a.lidar,
        "log": log,
        "seed": a.seed,
        "route_kind": a.route,
        "map_walls": not a.no_map_walls,
    }
    from deploy.progress import Progress

    if not a.json:
        print(_header(), flush=True)
    with Progress(total=len(scenarios), label="eval perception") as prog:

        def on_result(r: dict[str, Any]) -> None:
            if not a.json:
                (prog.write if sys.stdout.isatty() else print)(_row(r))
                sys.stdout.flush()
            prog.advance(note=f"{r['scenario']}: {r['missed']} missed, {r['false_obstacles']} false")

        rows = run_many(scenarios, a.jobs, on_result=on_result, **kw)
    summary = summarise(rows)
    summary.update(machine())
    summary["jobs"] = a.jobs

    def table() -> None:
        s = summary
        print(
            f"summary: {s['labs_passing']}/{s['labs']} labs with 0 missed and <= 1 false; missed {s['missed_total']}, "
            f"false {s['false_total']} (max {s['false_max']} in a lab); centre <= {s['centre_error_cm_max']} cm, "
            f"radius <= {s['radius_error_cm_max']} cm, drift <= {s['drift_percent_max']} %; frame median "
            f"{s['process_median_ms_median']} ms (max {s['process_median_ms_max']}; cpu max "
            f"{s['process_cpu_median_ms_max']}) at load {s['load_average_1min']} on {s['cpu_count']} cores, "
            f"{s['jobs']} job(s)"
        )
        print(
            "units: centre / radius errors [cm], drift [% of the distance driven], yaw drift [deg], "
            "frame = processing time of one LiDAR frame [ms wall], cpu [ms CPU]"
        )
        for line in failure_sentences(
            s,
            {
                "missed_total": "{n} obstacle(s) missed (not detected within the latency limit, or absent from "
                "the final map): see 'missed ids' per lab.",
                "false_total": "{n} false obstacle(s) reported (tracks matching no real cylinder).",
                "degraded_frames_total": "{n} frame(s) left the odometry flagged degraded.",
            },
        ):
            print(line)

    emit({"scenarios": rows, "summary": summary}, as_json=a.json, table=table)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
