"""`tandem eval loco --v V --omega W --duration S [--push N] [--json]`: does the Go2 trot and track (v, omega)?

Default (process path): a Zenoh router, the sim bridge (clock master, open floor, no LiDAR),
srb_mpc and wbc run as separate processes in lockstep; srb_mpc gets the command through its
``--cmd-schedule`` (no planner); this process only listens to ``sim/truth`` and the services'
health. ``--inprocess`` runs the same cores in one process on the same tick schedule
(bench/loco_loop.py: SimCore + planner + WBC, plans and commands through the codec);
``--push N`` pushes the base sideways (world y) through the sim bridge's ``--push`` schedule.

Figures: steady state = from ``--settle`` s after each command change, outside the push
window. ``v_rms_error`` / ``omega_rms_error`` use the velocities averaged over one gait cycle
(0.4 s); ``*_raw`` the instantaneous ones (which include the trot's in-cycle sway).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import socket
import subprocess
import sys
import tempfile
import threading
import time

import numpy as np

from bench.report import failure_sentences, quantity_table
from deploy.progress import Progress
from services.common.geometry import yaw_of_quat

TICK = 0.002

_OPEN_FLOOR = """# Open floor for locomotion evaluation (written by bench/eval_loco.py)
name = "open-floor"

[world]
size = [200.0, 200.0]
walls = false
obstacles = []

[robot]
start = [100.0, 100.0, 0.0]

[goal]
pose = [101.0, 100.0, 0.0]
"""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _schedule(args) -> list[tuple[float, float, float]]:
    sched = [(args.cmd_start, args.v, args.omega)]
    for item in filter(None, (x.strip() for x in args.steps.split(","))):
        t, v, w = (float(x) for x in item.split(":"))
        sched.append((t, v, w))
    return sorted(sched)


def _metrics_from_series(t, v_fwd, w_z, h, sched, args, fell, fall_time, wbc_f, srb_f) -> dict:
    from bench.loco_metrics import LoopResult

    t = np.asarray(t)
    cv = np.zeros_like(t)
    cw = np.zeros_like(t)
    steady = np.zeros(t.shape, dtype=bool)
    for i, ti in enumerate(t):
        last, cur = 0.0, (0.0, 0.0)
        for s, v, w in sched:
            if ti - TICK >= s - 1e-9:
                last, cur = s, (v, w)
        cv[i], cw[i] = cur
        in_push = args.push and args.push_time <= ti < args.push_time + args.push_duration + args.settle
        steady[i] = ti >= max(args.cmd_start, last) + args.settle and not in_push
    r = LoopResult(
        fell=fell,
        fall_time=fall_time,
        t=t,
        v_body=np.asarray(v_fwd),
        omega=np.asarray(w_z),
        cmd_v=cv,
        cmd_omega=cw,
        height=np.asarray(h),
        steady=steady,
        wbc_failures=wbc_f,
        srb_failures=srb_f,
        wbc_ms=[],
        srb_ms=[],
    )
    return r.metrics()


def run_inprocess(args) -> dict:
    from bench.loco_loop import ClosedLoop, LoopConfig
    from services.srb_mpc.core import gait as G
    from services.srb_mpc.core.planner import PlannerConfig

    pcfg = PlannerConfig(gait=G.GaitConfig(stand_delay=0.0 if args.trot_in_place else 1.0))
    loop = ClosedLoop(planner_cfg=pcfg, start_after=args.start_after)
    if args.trot_in_place:
        loop.planner.gait = G.initial_gait_state(True)
    sched = _schedule(args)
    cfg = LoopConfig(
        duration=args.duration,
        v=args.v,
        omega=args.omega,
        cmd_start=args.cmd_start,
        schedule=sched[1:] if len(sched) > 1 else [],
        push_force=args.push,
        push_time=args.push_time,
        push_duration=args.push_duration,
        settle=args.settle,
    )
    t0 = time.perf_counter()
    with Progress(total=max(1, math.ceil(args.duration)), label="eval loco") as prog:

        def show(t: float, h: float, v: float, w: float) -> None:
            reached = min(prog.total, int(t))
            if reached > prog.done:
                prog.advance(reached - prog.done, note=f"height {h:.3f} m, v {v:+.3f} m/s, omega {w:+.3f} rad/s")

        res = loop.run(cfg, progress=show)
        prog.advance(prog.total - prog.done, note="fell" if res.fell else "done")
    m = res.metrics()
    m.update({"path": "inprocess", "wall_s": time.perf_counter() - t0, "push_applied": bool(args.push)})
    return m


def run_processes(args) -> dict:
    """Router + sim_bridge + srb_mpc + wbc as processes in lockstep; listen to sim/truth and health."""
    import zenoh

    from services.runtime import RuntimeConfig, zenoh_config
    from shared_msgs import Health, SimTruth, decode, topics

    port = _free_port()
    ep = f"tcp/127.0.0.1:{port}"
    robot = f"eval{os.getpid()}"
    tmp = tempfile.mkdtemp(prefix="tandem_eval_loco_")
    scen = os.path.join(tmp, "open_floor.toml")
    with open(scen, "w") as f:
        f.write(_OPEN_FLOOR)
    sched = _schedule(args)
    sched_txt = ",".join(f"{t}:{v}:{w}" for (t, v, w) in sched)
    py = sys.executable
    common = ["--connect", ep, "--robot", robot, "--log-level", args.log_level]
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
    procs: list[subprocess.Popen] = []
    logs = {}

    def start(name, cmd):
        lf = open(os.path.join(tmp, f"{name}.log"), "w")
        logs[name] = lf.name
        procs.append(subprocess.Popen(cmd, stdout=lf, stderr=subprocess.STDOUT, env=env))

    truth: list = []
    health: dict = {}
    lock = threading.Lock()
    t_wall = time.perf_counter()
    try:
        start("router", [py, "-m", "services.runtime.router", "--listen", ep, "--log-level", args.log_level])
        t_up = time.time() + 60.0
        while time.time() < t_up:
            try:
                with socket.create_connection(("127.0.0.1", port), timeout=0.5):
                    break
            except OSError:
                time.sleep(0.2)
        rt = RuntimeConfig(connect=[ep], robot=robot)
        with zenoh.open(zenoh_config(rt)) as session:

            def on_truth(s):
                try:
                    m = decode(bytes(s.payload.to_bytes()), SimTruth)
                except Exception:
                    return
                with lock:
                    truth.append(
                        (
                            m.header.stamp_ns,
                            np.array(m.position),
                            np.array(m.quat),
                            np.array(m.lin_vel),
                            np.array(m.ang_vel),
                            bool(m.fell),
                        )
                    )

            def on_health(s):
                try:
                    m = decode(bytes(s.payload.to_bytes()), Health)
                except Exception:
                    return
                with lock:
                    health[m.service] = m

            subs = [
                session.declare_subscriber(topics.key(robot, topics.SIM_TRUTH), on_truth),
                session.declare_subscriber(f"{topics.PREFIX}/{robot}/health/**", on_health),
            ]
            start(
                "srb_mpc",
                [
                    py,
                    "-m",
                    "services.srb_mpc",
                    *common,
                    "--cmd-schedule",
                    sched_txt,
                    "--start-after-s",
                    str(args.start_after),
                    "--trot-in-place",
                    "true" if args.trot_in_place else "false",
                ],
            )
            start("wbc", [py, "-m", "services.wbc", *common, "--start-after-s", str(args.start_after)])
            start(
                "sim_bridge",
                [
                    py,
                    "-m",
                    "services.sim_bridge",
                    *common,
                    "--scenario",
                    scen,
                    "--expect",
                    "srb_mpc,wbc",
                    "--duration",
                    str(args.duration),
                    "--lidar-enabled",
                    "false",
                    "--lowlevel-startup",
                    "stand",
                    "--summary",
                    os.path.join(tmp, "sim_summary.json"),
                    *(["--push", f"{args.push_time}:0:{args.push}:{args.push_duration}"] if args.push else []),
                ],
            )
            sim = procs[-1]
            deadline = time.time() + args.timeout
            prog = Progress(total=max(1, math.ceil(args.duration)), label="eval loco")
            while sim.poll() is None and time.time() < deadline:
                time.sleep(0.5)
                with lock:
                    n = len(truth)
                    if n and truth[-1][5]:
                        break
                reached = min(prog.total, int(n * TICK))
                if reached > prog.done:
                    prog.advance(reached - prog.done, note=f"stack time {n * TICK:.1f} s")
            prog.advance(prog.total - prog.done, note=f"stack time {n * TICK:.1f} s")
            prog.close()
            time.sleep(1.5)  # last health messages
            for s in subs:
                s.undeclare()
    finally:
        for p in reversed(procs):
            if p.poll() is None:
                p.terminate()
        for p in procs:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
    with lock:
        rows = sorted(truth, key=lambda r: r[0])
    if not rows:
        tails = {k: open(v).read()[-2000:] for k, v in logs.items()}
        raise SystemExit(f"eval loco: no sim/truth received; logs in {tmp}:\n" + json.dumps(tails, indent=1))
    t, vf, wz, h = [], [], [], []
    fell, fall_t = False, None
    for stamp, pos, quat, lv, av, fl in rows:
        ti = stamp * 1e-9
        w_, x_, y_, z_ = quat / np.linalg.norm(quat)
        yaw = yaw_of_quat((w_, x_, y_, z_))
        R2 = np.array([2 * (x_ * z_ - w_ * y_), 2 * (y_ * z_ + w_ * x_), 1 - 2 * (x_ * x_ + y_ * y_)])
        t.append(ti)
        vf.append(math.cos(yaw) * lv[0] + math.sin(yaw) * lv[1])
        wz.append(float(R2 @ av))
        h.append(float(pos[2]))
        if fl and not fell:
            fell, fall_t = True, ti
            break

    def detail(svc, key):
        m = health.get(svc)
        if m is None:
            return -1
        try:
            return int(json.loads(m.detail_json).get(key, -1))
        except Exception:
            return -1

    m = _metrics_from_series(
        t, vf, wz, h, sched, args, fell, fall_t, detail("wbc", "wbc_failures"), detail("srb_mpc", "srb_failures")
    )
    m.update(
        {
            "path": "processes",
            "wall_s": time.perf_counter() - t_wall,
            "truth_samples": len(rows),
            "expected_samples": int(round(args.duration / TICK)),
            "logs": tmp,
            "srb_compute_ms_p50": float(health["srb_mpc"].compute_ms_p50) if "srb_mpc" in health else None,
            "wbc_compute_ms_p50": float(health["wbc"].compute_ms_p50) if "wbc" in health else None,
            "deadline_misses": {k: int(v.deadline_misses) for k, v in health.items()},
            "health_detail": {k: json.loads(v.detail_json) for k, v in health.items() if k in ("srb_mpc", "wbc")},
        }
    )
    try:  # the sim bridge's own account of the push (ticks with the force on)
        with open(os.path.join(tmp, "sim_summary.json")) as f:
            sim_summary = json.load(f)
        m["push_ticks"] = int(_find(sim_summary, "push_ticks") or 0)
        m["push_applied"] = m["push_ticks"] > 0
    except (OSError, ValueError):
        m["push_applied"] = None
    return m


def _find(d, key):
    """First value of ``key`` anywhere in a nested JSON object."""
    if isinstance(d, dict):
        if key in d:
            return d[key]
        for v in d.values():
            r = _find(v, key)
            if r is not None:
                return r
    return None


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="tandem eval loco",
        description=__doc__.splitlines()[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog=__doc__,
    )
    ap.add_argument("--v", type=float, default=0.3, help="forward speed command [m/s] (box: [-0.4, 0.4])")
    ap.add_argument("--omega", type=float, default=0.0, help="yaw-rate command [rad/s] (box: [-0.8, 0.8])")
    ap.add_argument("--duration", type=float, default=10.0, help="stack time [s]")
    ap.add_argument("--push", type=float, default=0.0, help="lateral push on the base [N] (world y)")
    ap.add_argument("--push-time", type=float, default=5.0, help="[s]")
    ap.add_argument("--push-duration", type=float, default=0.1, help="[s]")
    ap.add_argument("--cmd-start", type=float, default=1.5, help="command applied from [s] (stand-up before)")
    ap.add_argument("--steps", default="", help="extra command steps 't:v:w,t:v:w'")
    ap.add_argument("--settle", type=float, default=2.0, help="steady state from this long after a change [s]")
    ap.add_argument(
        "--start-after", type=float, default=0.5, help="stack silent before this: robot in the home crouch [s]"
    )
    ap.add_argument("--trot-in-place", action="store_true", help="trot from the start and never stand")
    ap.add_argument("--inprocess", action="store_true", help="the same cores in one process (no Zenoh)")
    ap.add_argument("--timeout", type=float, default=1800.0, help="wall-clock limit of the process path [s]")
    ap.add_argument("--log-level", default="WARNING")
    ap.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    args = ap.parse_args(argv)
    if not (math.isfinite(args.v) and math.isfinite(args.omega)) or args.duration <= 0:
        ap.error("--v, --omega must be finite and --duration positive")
    if abs(args.v) > 0.4 + 1e-9 or abs(args.omega) > 0.8 + 1e-9:
        print(f"warning: ({args.v}, {args.omega}) lies outside the planner's box", file=sys.stderr)
    m = run_inprocess(args) if args.inprocess else run_processes(args)
    m.update({"cmd_v": args.v, "cmd_omega": args.omega, "push_N": args.push})
    if args.json:
        print(json.dumps(m))
    else:
        print(
            f"eval loco ({m['path']}): v={args.v:+.2f} m/s, omega={args.omega:+.2f} rad/s, {args.duration:.0f} s"
            + (f", push {args.push:.0f} N at {args.push_time:.1f} s" if args.push else "")
        )
        units = {
            "fell": ("the robot fell", ""),
            "mean_v": ("mean forward speed (steady state)", "m/s"),
            "mean_omega": ("mean yaw rate (steady state)", "rad/s"),
            "v_rms_error": ("forward speed RMS error to the command", "m/s"),
            "omega_rms_error": ("yaw rate RMS error to the command", "rad/s"),
            "v_rms_error_raw": ("forward speed RMS error, unfiltered", "m/s"),
            "omega_rms_error_raw": ("yaw rate RMS error, unfiltered", "rad/s"),
            "mean_height": ("mean base height", "m"),
            "wbc_failures": ("whole-body controller failures", "count"),
            "srb_failures": ("SRB MPC failures", "count"),
        }
        print(quantity_table({k: m.get(k) for k in units}, units))
        for line in failure_sentences(
            m,
            {
                "fell": "The robot FELL.",
                "wbc_failures": "{n} whole-body controller solves failed (see its log).",
                "srb_failures": "{n} SRB MPC solves failed (see its log).",
            },
        ):
            print(line)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
