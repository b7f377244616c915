"""``tandem eval estimator [--json]``: the go2_bridge state estimator against MuJoCo truth.

Three motions of the MuJoCo Go2 (``bench/scripted_sim.py``, ``bench/estimator_loop.py``): the locomotion
stack's own closed-loop trot at 0.3 m/s (srb_mpc + wbc in process, default 30 s; the
headline; with the foot compliance c calibrated on the sway, and with c = 0), a scripted
supported diagonal trot at 0.3 m/s (default 60 s) and a scripted
standing sway (default 20 s). The estimator reads go2/low_state exactly as the bridge would
(joint q/dq, IMU quaternion/gyro/accelerometer, foot touch forces) and is compared with the
truth after a 1 s warm-up. Targets: velocity RMS <= 0.05 m/s, height
error <= 1 cm. The baseline, run on the same samples, is leg odometry alone (the
trust-weighted stance-foot velocity and kinematic height, no filter, no IMU);
``ratio`` = baseline velocity RMS / ours.
"""

from __future__ import annotations

import argparse
import json
import math
import sys

from bench.estimator_loop import run_closed_loop_trot, run_estimator_in_the_loop
from bench.scripted_sim import MotionCfg, calibrate_foot_compliance, run_scripted
from deploy.progress import Progress
from services.go2_bridge.core.estimator import EstimatorConfig

__all__ = ["main"]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="tandem eval estimator", description=__doc__.split("\n\n")[0])
    p.add_argument("--trot-s", type=float, default=60.0, help="trot duration [s]")
    p.add_argument("--sway-s", type=float, default=20.0, help="sway duration [s]")
    p.add_argument("--loco-s", type=float, default=30.0, help="closed-loop trot of the locomotion stack [s] (0: skip)")
    p.add_argument(
        "--in-loop-s",
        type=float,
        default=20.0,
        help="closed-loop trot with the controllers on the estimator's base_state [s] (0: skip)",
    )
    p.add_argument("--speed", type=float, default=0.3, help="trot speed [m/s]")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", action="store_true")
    a = p.parse_args(argv)
    runs = {}
    phases = [max(0.0, x) for x in (a.trot_s, a.sway_s, a.loco_s, a.in_loop_s)]
    prog = Progress(total=max(1, math.ceil(sum(phases))), label="eval estimator")
    offset = [0.0]

    def at(t: float, what: str) -> None:  # seconds of simulated time, over all phases
        reached = min(prog.total, int(offset[0] + t))
        if reached > prog.done:
            prog.advance(reached - prog.done, note=f"{what} t = {t:.0f} s")

    def phase_done(dur: float, what: str) -> None:
        offset[0] += dur
        reached = min(prog.total, int(offset[0]))
        if reached > prog.done:
            prog.advance(reached - prog.done, note=what)

    for motion, dur in (("trot", a.trot_s), ("sway", a.sway_s)):
        if dur <= 0:
            continue
        prog.write(f"[eval estimator] {motion} {dur:.0f} s ...")
        r = run_scripted(
            MotionCfg(motion=motion, duration_s=dur, speed=a.speed, seed=a.seed),
            progress=lambda t, m=motion: at(t, m),  # type: ignore[misc]
        )
        runs[motion] = r.metrics
        phase_done(dur, f"{motion} done")
    calib = None
    if a.loco_s > 0:
        calib = calibrate_foot_compliance()
        prog.write(f"[eval estimator] foot compliance from the sway: {calib}")
        prog.write(f"[eval estimator] loco_trot {a.loco_s:.0f} s (srb_mpc + wbc closed loop) ...")
        cfgs = {"c=0": EstimatorConfig(), "c=sway": EstimatorConfig(foot_compliance=calib["foot_compliance"])}
        rs = run_closed_loop_trot(a.loco_s, a.speed, cfgs, progress=lambda t: at(t, "loco_trot"))
        for r in rs.values():
            runs[r.metrics["motion"]] = r.metrics
        phase_done(a.loco_s, "loco_trot done")
    in_loop = None
    if a.in_loop_s > 0:
        c = (calib or calibrate_foot_compliance())["foot_compliance"]
        prog.write(f"[eval estimator] estimator in the loop {a.in_loop_s:.0f} s ...")
        in_loop = run_estimator_in_the_loop(a.in_loop_s, a.speed, EstimatorConfig(foot_compliance=c))
        phase_done(a.in_loop_s, "in the loop done")
    prog.close()
    head = runs.get("loco_trot[c=sway]") or runs.get("trot") or next(iter(runs.values()), None)
    if head is None:
        print(
            "tandem eval estimator: every motion was skipped (give --loco-s, --trot-s or --sway-s > 0)", file=sys.stderr
        )
        return 2
    out = {
        "headline": f"{head['motion']}: velocity RMS error [m/s]",
        "vel_rms_mps": head["vel_rms_mps"],
        "height_err_max_m": head["height_err_max_m"],
        "baseline_vel_rms_mps": head["baseline_vel_rms_mps"],
        "ratio": head["baseline_vel_rms_mps"] / head["vel_rms_mps"],
        "median_ms": head["update_ms_median"],
        "p99_ms": head["update_ms_p99"],
        "targets": {"vel_rms_mps": 0.05, "height_err_m": 0.01},
        "meets_targets": all(m["vel_rms_mps"] <= 0.05 and m["height_err_max_m"] <= 0.01 for m in runs.values()),
        "foot_compliance_calibration": calib,
        "estimator_in_loop": in_loop,
        "runs": runs,
    }
    if a.json:
        print(json.dumps(out))
        return 0
    print("go2_bridge estimator vs MuJoCo truth (after the warm-up: 1 s scripted, 3 s closed loop incl. stand-up)")
    if calib:
        print(
            f"foot compliance c calibrated on the sway: {calib['foot_compliance']:.3g} m/N ({calib['samples']} samples)"
        )
    print(
        f"{'motion':<18} {'dur s':>6} {'m/s':>6} {'vel RMS':>8} {'x/y/z RMS m/s':>20} {'h RMS mm':>9} {'h max mm':>9}"
        f" {'legodo RMS':>10} {'legodo hmax':>11} {'upd ms p50/p99':>15}"
    )
    for m in runs.values():
        xyz = "/".join(f"{v:.3f}" for v in m["vel_rms_xyz_mps"])
        print(
            f"{m['motion']:<18} {m['duration_s']:>6.0f} {m['true_speed_mean_mps']:>6.2f} {m['vel_rms_mps']:>8.4f}"
            f" {xyz:>20} {1e3 * m['height_err_rms_m']:>9.2f} {1e3 * m['height_err_max_m']:>9.2f}"
            f" {m['baseline_vel_rms_mps']:>10.4f} {1e3 * m['baseline_height_err_max_m']:>9.2f}mm"
            f" {m['update_ms_median']:>7.3f}/{m['update_ms_p99']:.3f}"
        )
    if in_loop:
        print(
            f"estimator in the loop ({in_loop['duration']:.0f} s, controllers on go2/base_state from the estimator):"
            f" fell {in_loop['fell']}, mean v {in_loop['mean_v']:.3f} m/s, cycle-averaged v RMS error vs command"
            f" {in_loop['v_rms_error']:.4f} m/s; estimator vel RMS {in_loop['est_vel_rms_mps']:.4f} m/s,"
            f" h max {1e3 * in_loop['est_height_err_max_m']:.2f} mm"
        )
    print(
        "units: dur [s] of simulated time, m/s = mean true speed, vel RMS [m/s], h = base height error [mm], "
        "legodo = the leg-odometry baseline, upd = estimator update time [ms wall]"
    )
    print(f"targets: velocity RMS <= 0.05 m/s, height error <= 1 cm: {'met' if out['meets_targets'] else 'NOT met'}")
    for m in runs.values():
        if m["vel_rms_mps"] > 0.05:
            print(f"{m['motion']}: velocity RMS error {m['vel_rms_mps']:.4f} m/s exceeds the 0.05 m/s target.")
        if m["height_err_max_m"] > 0.01:
            print(f"{m['motion']}: height error {1e3 * m['height_err_max_m']:.1f} mm exceeds the 10 mm target.")
    if in_loop and in_loop["fell"]:
        print("estimator in the loop: the robot FELL with the controllers on the estimator's base state.")
    return 0


if __name__ == "__main__":
    sys.exit(main())
