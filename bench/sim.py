"""`tandem bench sim`: cost of one 2 ms sim-bridge tick and of one L1 LiDAR frame, beside raw mj_step.

Ours: ``SimCore.step`` (2 physics steps of 1 ms with the Go2 law evaluated at each, command
validation and watchdog, truth, noise models, output messages) plus publishing (msgpack
encoding of low_state, base_state, sim/truth and clock, and a Zenoh put of each on a local
session), with a plain joint PD command every tick, the Go2 standing in lab_gA.
``tick_ms_*`` exclude the LiDAR casting (done in 5 chunks a frame, every 10th tick), which
has its own figures (``lidar_frame_ms_*``: the sum over a frame of pattern, pose
interpolation, mj_multiRay casting, noise, assembly and encoding); ``tick_with_lidar_ms_*``
include it.
Baseline, same run, same model and state: raw ``mujoco.mj_step`` with fixed controls,
twice per tick (``baseline_median_ms``), i.e. the physics alone; ``ratio`` = baseline / ours.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from typing import Any

import numpy as np

from bench.harness import Timer, emit, machine, stats

__all__ = ["main", "run"]


def _pd(k: int) -> Any:
    """A plain joint PD to the home pose (kp 60, kd 5), the command of tick k."""
    from services.go2_model import HOME_JOINT_ANGLES
    from shared_msgs import Header, LowCmd

    z = np.zeros(12)
    return LowCmd(
        header=Header(stamp_ns=k * 2_000_000, seq=k, source="bench"),
        q=HOME_JOINT_ANGLES.copy(),
        dq=z,
        kp=np.full(12, 60.0),
        kd=np.full(12, 5.0),
        tau=z.copy(),
    )


def _session() -> Any:
    """A local Zenoh peer (no scouting, no listener), or None without zenoh."""
    try:
        import zenoh

        conf = zenoh.Config()
        conf.insert_json5("mode", '"peer"')
        conf.insert_json5("scouting/multicast/enabled", "false")
        conf.insert_json5("listen/endpoints", "[]")
        return zenoh.open(conf)
    except Exception as exc:  # pragma: no cover - no zenoh: encode only
        print(f"bench sim: no Zenoh session ({exc}); publishing = encoding only", file=sys.stderr)
        return None


def run(ticks: int, scenario: str, kinematic_ticks: int) -> dict[str, Any]:
    """Time ``ticks`` dynamic ticks and ``kinematic_ticks`` kinematic ones in ``scenario``; the JSON figures."""
    import mujoco

    from services.sim_bridge.core import KinematicCfg, SimCfg, SimCore
    from shared_msgs import Clock, Header, encode

    core = SimCore(scenario, SimCfg())
    cmds = [_pd(k) for k in range(ticks + 500)]
    for k in range(500):  # settle into the stand (not timed)
        core.step(cmds[k])
    sess = _session()
    pubs = (
        [
            sess.declare_publisher(f"tandem/bench/sim/{n}")
            for n in ("low_state", "base_state", "truth", "clock", "lidar")
        ]
        if sess
        else None
    )
    tick_all = Timer("tick incl. LiDAR")  # step + publishing, LiDAR chunks included
    tick = Timer("tick (ours)")  # the same without the LiDAR casting and encoding
    frame, chunk = Timer("LiDAR frame"), Timer("LiDAR chunk")
    lidar_pts = []
    frame_acc = 0.0
    print(f"bench sim: {ticks} dynamic ticks in {scenario} ...", file=sys.stderr)
    for k in range(500, 500 + ticks):
        with tick_all:
            out = core.step(cmds[k])
            payloads = [
                encode(out.low_state),
                encode(out.base_state),
                encode(out.truth),
                encode(Clock(header=Header(stamp_ns=out.t_ns, source="sim_bridge"), tick=out.tick)),
            ]
            if pubs:
                for p, b in zip(pubs[:4], payloads, strict=True):  # pubs[4] is the LiDAR
                    p.put(b)
            t_l = out.lidar_ms
            if out.lidar_ms > 0:
                chunk.add(out.lidar_ms)
            frame_acc += out.lidar_ms
            if out.lidar is not None:
                tl0 = time.perf_counter()
                b = encode(out.lidar)
                if pubs:
                    pubs[4].put(b)
                t_enc = (time.perf_counter() - tl0) * 1e3
                t_l += t_enc
                frame.add(frame_acc + t_enc)
                frame_acc = 0.0
                lidar_pts.append(len(np.asarray(out.lidar.points)))
        tick.add(tick_all.wall_ms[-1] - t_l)
    fell = bool(core.fell_latched)
    # baseline: raw mj_step of the same model from the same state, fixed controls
    m = core.m
    d = mujoco.MjData(m)
    d.qpos[:] = core.d.qpos
    d.qvel[:] = core.d.qvel
    d.ctrl[:] = core.d.ctrl
    mujoco.mj_forward(m, d)
    mj_step = Timer("mj_step")
    for _ in range(2 * ticks):
        with mj_step:
            mujoco.mj_step(m, d)
    # kinematic mode (the fast whole-stack profile)
    kin = SimCore(scenario, SimCfg(kinematic=KinematicCfg(enabled=True)))
    kin_t = Timer("kinematic tick")
    for _ in range(kinematic_ticks):
        with kin_t:
            out = kin.step(cmd_vel=(0.3, 0.2))
        kin_t.wall_ms[-1] -= out.lidar_ms
    if sess:
        sess.close()
    t, ta, fr, st = tick.wall, tick_all.wall, frame.wall, stats(1e3 * x for x in mj_step.wall_ms)  # st in [us]
    base = 2 * st.median_ms / 1e3
    return {
        "median_ms": t.median_ms,
        "p99_ms": t.p99_ms,
        "baseline_median_ms": base,
        "ratio": base / t.median_ms,
        "tick_ms_median": t.median_ms,
        "tick_ms_p99": t.p99_ms,
        "tick_ms_max": t.max_ms,
        "tick_ms_min": t.min_ms,
        "lidar_frame_ms_min": fr.min_ms,
        "mj_step_us_min": st.min_ms,
        "load_average_1min": machine()["load_average_1min"],
        "tick_with_lidar_ms_median": ta.median_ms,
        "tick_with_lidar_ms_p99": ta.p99_ms,
        "tick_with_lidar_ms_max": ta.max_ms,
        "lidar_chunk_ms_median": chunk.wall.median_ms,
        "lidar_chunks_per_frame": core.cfg.lidar.chunks_per_frame,
        "lidar_frame_ms_median": fr.median_ms,
        "lidar_frame_ms_p99": fr.p99_ms,
        "lidar_points_per_frame_median": float(np.median(lidar_pts)),
        "lidar_frames": fr.n,
        "mj_step_us": st.median_ms,
        "mj_step_us_p99": st.p99_ms,
        "mj_steps_per_s": 1e6 / st.median_ms,
        "kinematic_tick_ms_median": kin_t.wall.median_ms,
        "ticks": ticks,
        "scenario": scenario,
        "physics_dt_s": core.cfg.physics_dt,
        "substeps_per_tick": core.cfg.substeps,
        "publishing": "msgpack + zenoh put" if pubs else "msgpack only",
        "fell": fell,
        "targets": {"tick_ms_median": 0.3, "lidar_frame_ms_median": 5.0},
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="tandem bench sim", description=__doc__.splitlines()[0])
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("--ticks", type=int, default=3000, help="timed dynamic ticks (default 3000 = 6 s of stack time)")
    p.add_argument("--scenario", default="lab_gA")
    p.add_argument("--kinematic-ticks", type=int, default=1000)
    a = p.parse_args(argv)
    if a.ticks < 100:
        print("tandem bench sim: --ticks must be at least 100", file=sys.stderr)
        return 2
    r = run(a.ticks, a.scenario, a.kinematic_ticks)
    emit(r, as_json=a.json, table=lambda: _table(r))
    return 0


def _table(r: dict[str, Any]) -> None:
    print(
        f"sim bridge tick ({r['scenario']}, {r['substeps_per_tick']} x {r['physics_dt_s'] * 1e3:g} ms physics, "
        f"{r['publishing']})"
    )
    print(f"  (load average {r['load_average_1min']:.1f} on {os.cpu_count()} cores; min = least loaded sample)")
    print(f"  {'':28s} {'median':>9s} {'p99':>9s} {'min':>9s}   target")
    print(
        f"  {'tick (ours) [ms]':28s} {r['tick_ms_median']:9.4f} {r['tick_ms_p99']:9.4f} {r['tick_ms_min']:9.4f}"
        "   <= 0.3 median"
    )
    print(f"  {'2 x raw mj_step [ms]':28s} {r['baseline_median_ms']:9.4f} {'':9s}   (baseline; ratio {r['ratio']:.2f})")
    print(f"  {'mj_step [us]':28s} {r['mj_step_us']:9.2f} {r['mj_step_us_p99']:9.2f} {r['mj_step_us_min']:9.2f}")
    print(
        f"  {'LiDAR frame [ms]':28s} {r['lidar_frame_ms_median']:9.3f} {r['lidar_frame_ms_p99']:9.3f}"
        f" {r['lidar_frame_ms_min']:9.3f}   <= 5 median"
        f"   ({r['lidar_points_per_frame_median']:.0f} points)"
    )
    print(
        f"  {'tick incl. LiDAR chunks [ms]':28s} {r['tick_with_lidar_ms_median']:9.4f}"
        f" {r['tick_with_lidar_ms_p99']:9.4f}"
        f"   (max {r['tick_with_lidar_ms_max']:.3f}; chunk median {r['lidar_chunk_ms_median']:.3f})"
    )
    print(f"  {'kinematic tick [ms]':28s} {r['kinematic_tick_ms_median']:9.4f}")


if __name__ == "__main__":
    sys.exit(main())
