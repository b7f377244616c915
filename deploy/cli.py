"""``tandem``: the one command of the stack.

tandem up [--scenario lab_gA] [--mode shared] [--duration S] [--realtime] ...
tandem status
tandem bench <part> [--json]       transport | planner | sim | wbc | srb | perception | stack | codec
tandem eval <part> [...]           planner | loco | perception | estimator
tandem experiment <name> [...]     planner | study | adaptation | faults
tandem plot RUN_DIR
tandem scenario check FILE | tandem scenario random --seed N
tandem router [--listen EP]
tandem go2 check [--interface IFACE]   read-only bring-up check of a real Go2 (docs/hardware.md)
tandem keys init [--dir DIR] | tandem keys add ROLE NAME   the bus's certificates (docs/security.md)
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

from .ros2_opts import add_ros2_args, ros2_error, ros2_options, ros2_placeholders

if TYPE_CHECKING:
    from .stack import Stack

__all__ = ["main"]

BENCH_PARTS = ("transport", "planner", "sim", "wbc", "srb", "perception", "stack", "codec")
EVAL_PARTS = ("planner", "loco", "perception", "estimator")
EXPERIMENTS = ("planner", "study", "adaptation", "faults")


def _dispatch(module: str, argv: list[str], what: str) -> int:
    from shared_msgs.errors import TandemError

    try:
        mod = importlib.import_module(module)
    except ModuleNotFoundError as exc:
        if exc.name and (exc.name == module or module.startswith(exc.name + ".")):
            print(f"tandem: {what} is not available in this build ({module} missing)", file=sys.stderr)
            return 2
        raise
    try:
        return int(mod.main(argv) or 0)
    except (TandemError, FileNotFoundError, IsADirectoryError, NotADirectoryError) as exc:
        # a user's mistake (an unknown scenario, a missing file): said in one line, not a traceback
        print(f"{what}: error: {exc}", file=sys.stderr)
        return 2


def _up_parser(p: argparse.ArgumentParser) -> None:
    p.add_argument("--stack", default="sim", help="stack file or name in deploy/stacks (default sim)")
    p.add_argument(
        "--profile",
        default="sim",
        choices=["sim", "robot", "workstation"],
        help="sim: all on this machine (default); robot / workstation: the two sides of a LAN split",
    )
    p.add_argument(
        "--scenario", default="lab_gA", help="scenario file or name in services/common/scenarios (default lab_gA)"
    )
    p.add_argument(
        "--mode",
        default="",
        choices=["", "shared", "baseline", "autonomy"],
        help="planner mode (default: the scenario's, shared)",
    )
    p.add_argument(
        "--planner-profile",
        default="",
        choices=["", "tandem", "paper"],
        help="tandem: the planner with this project's additions; paper: the paper's formulation and "
        "IPOPT alone (docs/planner.md, Profiles; default: the scenario's, tandem)",
    )
    p.add_argument(
        "--operator",
        default="sim",
        help="sim (the scenario's simulated operator) | joystick | keyboard | straight | car_like | adversarial "
        "| ros2 (ROS 2's /cmd_vel and /joy, with --ros2)",
    )
    p.add_argument(
        "--duration",
        type=float,
        default=0.0,
        help="stop after this many seconds of stack time (default: the scenario's end)",
    )
    p.add_argument(
        "--device",
        default="/dev/input/js0",
        help="--operator joystick: the joystick device, any Linux joystick /dev/input/jsN (default js0)",
    )
    p.add_argument(
        "--joystick-map",
        default="",
        metavar="FILE.toml",
        help="--operator joystick: its axes and buttons (services/teleop/joysticks/; default the DualShock 4)",
    )
    p.add_argument(
        "--realtime",
        action="store_true",
        help="pace the sim to the wall clock (default lockstep; implied by --operator keyboard / joystick)",
    )
    p.add_argument("--lockstep", action="store_true", help="keep lockstep even with --operator keyboard / joystick")
    p.add_argument("--kinematic", action="store_true", help="kinematic base (no srb_mpc/wbc): the fast profile")
    p.add_argument("--viewer", action="store_true", help="open MuJoCo's viewer")
    p.add_argument(
        "--foxglove",
        nargs="?",
        const="ws://127.0.0.1:8765",
        default="",
        metavar="ws://HOST:PORT",
        help="serve the run live to Foxglove (the viewer service; default ws://127.0.0.1:8765; docs/foxglove.md)",
    )
    add_ros2_args(p)
    p.add_argument("--json", action="store_true", help="print the run summary as one JSON object on stdout")
    p.add_argument("--port", type=int, default=7447, help="router port on 127.0.0.1 (sim profile)")
    p.add_argument(
        "--listen",
        default="",
        help="router endpoint (robot profile), e.g. tls/0.0.0.0:7447 (mutual TLS and the stack's ACL; plain "
        "tcp beyond loopback needs --insecure)",
    )
    p.add_argument(
        "--connect", default="", help="workstation profile: the robot's router, e.g. tls/192.168.123.18:7447"
    )
    _bus_args(p)
    p.add_argument("--robot", default="go2", help="robot name (key prefix)")
    p.add_argument("--run-dir", default="", help="where to write logs and results (default runs/<time>)")
    p.add_argument("--quiet", action="store_true", help="no status lines")
    p.add_argument(
        "--zenoh-mode",
        choices=("client", "peer"),
        default="client",
        help="the services' Zenoh mode: client = every message through the router, one FIFO path "
        "per source (what lockstep relies on); peer = direct links between services",
    )
    p.add_argument(
        "--zenoh-threads",
        choices=("one", "zenoh"),
        default="one",
        help="Zenoh's threads in each service of the stack: one = rx, tx and the API on one thread "
        "(fewer wake-ups per message, docs/realtime.md; the router keeps Zenoh's defaults); zenoh = "
        "Zenoh's defaults (rx 2, tx 1, app 1); a ZENOH_RUNTIME in the environment is kept either way",
    )
    p.add_argument(
        "--priorities",
        choices=("auto", "on", "off"),
        default="auto",
        help="apply the stack file's real-time priorities (SCHED_FIFO, nice): auto = only when paced "
        "by the wall clock (--realtime, the robot), where they keep the 500 Hz loops on time",
    )
    p.add_argument(
        "--pinning",
        choices=("auto", "exclusive", "off"),
        default="auto",
        help="CPU affinity of the 500 Hz loops (the stack file's cpu = N) when the priorities apply: "
        "exclusive = each loop alone on its core and the rest on the other cores, only if there are "
        "enough (one per loop and one more); auto = that, or on fewer cores (two) each loop on a core "
        "of its own and the rest on every core (docs/realtime.md); off = no affinity",
    )
    p.add_argument(
        "--cpu-latency",
        choices=("auto", "off"),
        default="auto",
        help="hold every CPU's wake-up latency at 0 us while the run lasts (the kernel's PM QoS request, "
        "/dev/cpu_dma_latency, as cyclictest does: idle CPUs poll instead of sleeping deeply; needs root): "
        "auto = whenever the priorities apply",
    )
    p.add_argument(
        "--table-every",
        type=float,
        default=10.0,
        metavar="SEC",
        help="print the per-service health table every SEC seconds of wall time, and at once "
        "when a service's state, misses or bad-message count change (default 10)",
    )


def _bus_args(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("bus security (docs/security.md)")
    g.add_argument(
        "--keys", default="", metavar="DIR", help="key directory (default $TANDEM_KEYS or ~/.config/tandem/keys)"
    )
    g.add_argument("--key-name", default="main", metavar="NAME", help="which certificate of each role (default main)")
    g.add_argument(
        "--insecure",
        action="store_true",
        help="allow a plain (unauthenticated, unencrypted) endpoint beyond loopback: anyone on the network "
        "can then command the robot",
    )
    g.add_argument("--zenoh-config", default="", metavar="FILE", help="Zenoh config of every service, used as is")
    g.add_argument("--router-zenoh-config", default="", metavar="FILE", help="Zenoh config of the router, used as is")


def _warn_cores(stack: Stack, kinematic: bool) -> None:
    """Say so when the stack's measured real-time CPU need (cores_needed) is more than this machine has."""
    from .pinning import allowed_cpus

    parts = stack.realtime_needs(stack.for_profile("sim", kinematic), kinematic)
    need = sum(c for _, _, c in parts)
    cores = len(allowed_cpus())
    if need <= cores:
        return
    said = ", ".join(f"{n} {c:g}" for n, _, c in sorted(parts, key=lambda x: -x[2]) if c > 0)
    base = "kinematic" if kinematic else "legged"
    print(
        f"[tandem] warning: the {base} stack needs about {need:.1f} cores in real time (the stack file's "
        f"cores_needed, measured with tandem bench stack: {said}); this machine has {cores}: expect deadline "
        f"misses{'' if kinematic else ' and possibly a fall'}. Lockstep (the default) gives the same run at any speed.",
        file=sys.stderr,
    )


def cmd_up(a: argparse.Namespace) -> int:
    from services.common.scenario import ScenarioError, load_scenario

    from .bus import BusOptions
    from .launcher import REPO_ROOT, Launcher, LaunchOptions
    from .stack import StackError, load_stack

    try:
        stack = load_stack(a.stack)
        scenario = load_scenario(a.scenario)
    except (StackError, ScenarioError) as exc:
        print(f"tandem up: error: {exc}", file=sys.stderr)
        return 2
    from .user_checks import UserError, check_up

    try:
        check_up(a, lambda note: print(f"[tandem] {note}", file=sys.stderr))
    except UserError as exc:
        print(f"tandem up: error: {exc}", file=sys.stderr)
        return 2
    if a.profile == "workstation" and not a.connect:
        print("tandem up: error: --profile workstation needs --connect tls/ROBOT_HOST:7447", file=sys.stderr)
        return 2
    if ros2_error(a):
        print(f"tandem up: error: {ros2_error(a)}", file=sys.stderr)
        return 2
    if not a.table_every > 0:
        print(
            f"tandem up: error: --table-every must be a positive number of seconds, got {a.table_every:g}",
            file=sys.stderr,
        )
        return 2
    if a.realtime and a.profile == "sim":
        _warn_cores(stack, a.kinematic)
    if a.foxglove:
        from services.viewer.node import ViewerConfigError, parse_ws_url

        try:
            parse_ws_url(a.foxglove, "--foxglove")
        except ViewerConfigError as exc:
            print(f"tandem up: error: {exc}", file=sys.stderr)
            return 2
    if a.foxglove and a.profile == "robot":
        print(
            "tandem up: error: --foxglove starts the viewer on the workstation side: give it to "
            "tandem up --profile workstation (or run the sim profile)",
            file=sys.stderr,
        )
        return 2
    run_dir = Path(a.run_dir) if a.run_dir else REPO_ROOT / "runs" / time.strftime("%Y%m%d-%H%M%S")
    listen = a.listen or f"tcp/127.0.0.1:{a.port}"
    mode = a.mode or scenario.planner.mode
    planner_profile = a.planner_profile or scenario.planner.profile
    duration = a.duration if a.duration > 0 else scenario.run.time_limit
    opts = LaunchOptions(
        profile=a.profile,
        duration_s=duration,
        realtime=a.realtime,
        kinematic=a.kinematic,
        robot=a.robot,
        listen=listen,
        connect=a.connect,
        run_dir=run_dir,
        quiet=a.quiet,
        table_period_s=a.table_every,
        progress=a.operator != "keyboard",  # the keyboard's HUD owns the terminal
        priorities=a.priorities,
        cpu_latency=a.cpu_latency,
        pinning=a.pinning,
        zenoh_mode=a.zenoh_mode,
        zenoh_threads=a.zenoh_threads,
        bus=BusOptions(a.insecure, a.keys, a.key_name, a.zenoh_config, a.router_zenoh_config),
        goal=tuple(scenario.goal.pose),
        options=ros2_options(a) | ({"foxglove"} if a.foxglove else set()),
        placeholders={
            **ros2_placeholders(a),
            "scenario": scenario.source,
            "mode": mode,
            "planner_profile": planner_profile,
            "operator": a.operator,
            "duration": repr(duration),
            "viewer": "--viewer" if a.viewer else "",
            "kinematic": "--kinematic" if a.kinematic else "",
            "foxglove": a.foxglove,
            "device": a.device,
            "joystick_map": f"--joystick-map={Path(a.joystick_map).resolve()}" if a.joystick_map else "",
        },
    )
    launcher = Launcher(stack, opts)
    print(
        f"[tandem] stack {stack.name} ({a.profile}), scenario {scenario.name}, mode {mode} "
        f"(planner profile {planner_profile}), "
        f"{'real time' if a.realtime else 'lockstep'}, run dir {run_dir}",
        file=sys.stderr,
    )
    code = launcher.run()
    summary = {
        "stack": stack.name,
        "profile": a.profile,
        "scenario": scenario.name,
        "mode": mode,
        "planner_profile": planner_profile,
        "duration_s": duration,
        "exit_codes": launcher.exit_codes(),
        "skipped": launcher.skipped,
        "failures": launcher.failures,
        "run_dir": str(run_dir),
        "deadline_misses": {n: h.deadline_misses for n, h in launcher.board.latest.items()},
        "bad_messages": {n: h.bad_messages for n, h in launcher.board.latest.items()},
        "scheduling": launcher.sched_applied,
        "cpu_wakeup_latency": launcher.cpu_latency_summary(),
        "cpu_pinning": launcher.pinning_record(),
        "zenoh_threads": launcher.zenoh_threads_note,
    }
    summary_path = run_dir / "summary.json"
    if summary_path.exists():  # the recorder/evaluator wrote a richer one
        try:
            summary = {**summary, **json.loads(summary_path.read_text())}
        except (json.JSONDecodeError, OSError, UnicodeDecodeError):
            pass
    summary = {**summary, **_recorder_state(launcher.board.latest, summary)}
    if summary.get("recorder", {}).get("degraded") and code == 0:
        code = 1  # the run's record is incomplete: not a success
    summary, code = launcher.conclude(summary, code)  # the sim's own truth, stops seen, every failure
    try:
        run_dir.mkdir(parents=True, exist_ok=True)
        summary_path.write_text(json.dumps(summary, indent=2))
    except OSError as exc:  # a full disk: the summary still goes to stdout
        summary["summary_write_error"] = f"{summary_path}: {exc}"
        print(f"[tandem] could not write {summary_path}: {exc}", file=sys.stderr)
    if a.json:
        print(json.dumps(summary))
    elif not a.quiet:
        for line in summary_lines(summary):
            print("[tandem] " + line, file=sys.stderr)
    print(f"[tandem] run finished with code {code}; summary in {summary_path}", file=sys.stderr)
    return code


def _recorder_state(latest: dict, summary: dict) -> dict:
    """``recorder`` (recorded, rejected, degraded, write error) from its last health when
    the recorder could not write its own summary, e.g. on a full disk; a degraded recording
    is named in ``failures``."""
    rec = summary.get("recorder")
    h = latest.get("recorder")
    if rec is None and h is not None:
        try:
            rec = json.loads(h.detail_json)
        except json.JSONDecodeError:
            rec = None
    if not isinstance(rec, dict):
        return {}
    out: dict = {"recorder": rec}
    if rec.get("degraded"):
        out["failures"] = [*summary.get("failures", []), f"recorder: recording stopped: {rec.get('write_error', '')}"]
    return out


def summary_lines(s: dict) -> list[str]:
    """The run summary for people: outcome, safety, timing, what was learned, where the figures are."""
    out = []
    if "reached" in s:
        ttg = s.get("time_to_goal_s")
        out.append(
            f"goal: {f'REACHED in {ttg:.1f} s' if s['reached'] and ttg is not None else 'not reached'}"
            f" (ended by {s.get('ended_by', {}).get('reason', 'time limit')} at {s.get('stack_time_s', 0):.1f} s"
            f" of stack time)"
        )
        safety = f"safety: {s.get('contacts', 0)} footprint contact ticks"
        if s.get("min_clearance_m") is not None:
            safety += f" (min. footprint clearance {s['min_clearance_m']:.2f} m to an obstacle"
            safety += f", {s.get('min_wall_clearance_m', float('inf')):.2f} m to a wall)"
        safety += (
            f", {s.get('collisions', 0)} obstacle and {s.get('wall_collisions', 0)} wall collisions in the physics, "
            f"{'FELL' if s.get('fell') else 'no fall'}"
        )
        if s.get("min_obstacle_distance_m") is not None:
            safety += f", min. centre distance to an obstacle {s['min_obstacle_distance_m']:.2f} m"
        if s.get("min_wall_distance_m") is not None:
            safety += f", to a wall {s['min_wall_distance_m']:.2f} m"
        out.append(safety)
    rec = s.get("recorder") or {}
    if rec.get("degraded"):
        out.append(
            f"recording: STOPPED EARLY ({rec.get('write_error', '')}), {rec.get('dropped', 0)} messages not recorded"
        )
    miss = s.get("deadline_misses") or {}
    out.append("deadline misses: " + (", ".join(f"{k} {v}" for k, v in sorted(miss.items())) or "no health heard"))
    ps = s.get("planner_solve_ms")
    if ps:
        out.append(f"planner solve: median {ps['median']:.2f} ms, p99 {ps['p99']:.2f} ms (wall)")
    ev = s.get("planner_events")
    if ev:
        out.append(planner_events_line(ev))
    th = s.get("theta_hat_final")
    if th:
        out.append("theta-hat final: (" + ", ".join(f"{v:.3g}" for v in th) + ")")
    figs = sorted(p.name for p in Path(s.get("run_dir", ".")).glob("*.png"))
    if figs:
        out.append("figures: " + ", ".join(figs))
    return out


def planner_events_line(ev: dict) -> str:
    """How the planner intervened, in words (guard, takeovers, autonomy, the operator idle)."""
    parts = [f"guard fired {ev.get('guard_ticks', 0)} ticks"]
    parts.append(
        f"{ev.get('takeovers', 0)} takeovers ({ev.get('takeover_s', 0):g} s"
        + (f", first at {ev['first_takeover_s']:.1f} s)" if ev.get("first_takeover_s") is not None else ")")
    )
    if ev.get("autonomy_s"):
        parts.append(
            f"in autonomy {ev['autonomy_s']:g} s in {ev.get('autonomy_spans', 0)} spans (first at "
            f"{ev.get('first_autonomy_s') or 0:.1f} s)"
        )
    parts.append(f"operator idle {ev.get('idle_s', 0):g} s (lambda = 1, adaptation paused)")
    return "planner: " + ", ".join(parts)


def cmd_status(a: argparse.Namespace) -> int:
    import zenoh

    from services.runtime import RuntimeConfig, zenoh_config
    from shared_msgs.errors import TandemError

    from .launcher import HealthBoard

    board = HealthBoard()
    rt = RuntimeConfig(robot=a.robot, connect=[a.connect], zenoh_mode="client", zenoh_config=a.zenoh_config)
    try:
        zconf = zenoh_config(rt)
    except TandemError as exc:
        print(f"tandem status: error: {str(exc).split(' at /')[0]}", file=sys.stderr)
        return 2
    try:
        session = zenoh.open(zconf)
    except zenoh.ZError as exc:
        print(
            f"tandem status: no stack reachable at {a.connect} ({str(exc).split(' at /')[0]}): start one with "
            f"'tandem up', or point "
            f"--connect at its router (e.g. --connect tls/ROBOT_HOST:7447 with --zenoh-config)",
            file=sys.stderr,
        )
        return 1
    decls = board.attach(session, a.robot)
    time.sleep(a.seconds)
    rows = board.rows()
    for d in decls:
        d.undeclare()
    session.close()
    if not rows:
        print(
            f"tandem status: no health heard from tandem/{a.robot}/health/* on {a.connect} in {a.seconds:g} s",
            file=sys.stderr,
        )
        return 1
    print("\n".join(rows))
    return 0


def cmd_scenario(a: argparse.Namespace) -> int:
    from services.common.scenario import ScenarioError, load_scenario, random_lab, scenario_to_toml

    if a.action == "check":
        try:
            s = load_scenario(a.target)
        except ScenarioError as exc:
            print(f"tandem scenario: error: {exc}", file=sys.stderr)
            return 2
        print(f"{s.name}: {len(s.world.obstacles)} obstacles, start {s.robot.start}, goal {s.goal.pose}: ok")
        return 0
    print(scenario_to_toml(random_lab(a.seed, n_obstacles=a.obstacles)))
    return 0


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    p = argparse.ArgumentParser(
        prog="tandem", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    sub = p.add_subparsers(dest="cmd", metavar="COMMAND")
    up = sub.add_parser("up", help="start a stack (router + services) and watch it")
    _up_parser(up)
    st = sub.add_parser("status", help="show the health of a running stack")
    st.add_argument("--connect", default="tcp/127.0.0.1:7447")
    st.add_argument("--robot", default="go2")
    st.add_argument("--zenoh-config", default="", help="a secured stack: e.g. <run_dir>/zenoh/monitor.json5")
    st.add_argument("--seconds", type=float, default=2.5, help="how long to listen for health [s]")
    for name, choices, helptext in (
        ("bench", BENCH_PARTS, "speed benchmarks"),
        ("eval", EVAL_PARTS, "quality evaluations"),
        ("experiment", EXPERIMENTS, "experiments"),
    ):
        sp = sub.add_parser(name, help=f"{helptext}: {', '.join(choices)}", add_help=False)
        sp.add_argument("part", nargs="?", help=" | ".join(choices))
    sc = sub.add_parser("scenario", help="check a scenario file, or print a random lab scenario")
    sc.add_argument("action", choices=["check", "random"])
    sc.add_argument("target", nargs="?", default="lab_gA")
    sc.add_argument("--seed", type=int, default=0)
    sc.add_argument("--obstacles", type=int, default=10)
    sub.add_parser("plot", help="make the figures of a run from its recording", add_help=False)
    sub.add_parser(
        "export",
        help="a recording (also a cut one) into a finished MCAP or JSON lines, or --to foxglove|rosbag2",
        add_help=False,
    )
    sub.add_parser("router", help="run a Zenoh router", add_help=False)
    sub.add_parser("go2", help="the real robot: go2 check [--interface IFACE] (read-only)", add_help=False)
    sub.add_parser("keys", help="make the bus's CA and certificates, show its access-control list", add_help=False)

    if not argv or argv[0] in ("-h", "--help"):
        p.print_help()
        return 0
    cmd, rest = argv[0], argv[1:]
    if cmd in ("bench", "eval", "experiment"):
        parts: tuple[str, ...] = {"bench": BENCH_PARTS, "eval": EVAL_PARTS, "experiment": EXPERIMENTS}[cmd]
        if not rest or rest[0] in ("-h", "--help"):
            print(f"usage: tandem {cmd} PART [args]   (PART: {', '.join(parts)}; tandem {cmd} PART --help)")
            return 0 if rest else 2
        part = rest[0].replace("-", "_")
        if part not in parts:
            print(f"tandem {cmd}: unknown part {rest[0]!r} (valid: {', '.join(parts)})", file=sys.stderr)
            return 2
        module = {"bench": f"bench.{part}", "eval": f"bench.eval_{part}", "experiment": f"bench.experiment_{part}"}[cmd]
        return _dispatch(module, rest[1:], f"tandem {cmd} {part}")
    if cmd == "plot":
        return _dispatch("services.recorder.plot", rest, "tandem plot")
    if cmd == "export":
        return _dispatch("deploy.export", rest, "tandem export")
    if cmd == "go2":
        if not rest or rest[0] != "check":
            print("usage: tandem go2 check [--interface IFACE] [--domain-id N] [--seconds S]", file=sys.stderr)
            return 0 if rest and rest[0] in ("-h", "--help") else 2
        return _dispatch("services.go2_bridge.check", rest[1:], "tandem go2 check")
    if cmd == "keys":
        from .keys_cli import main as keys_main

        return keys_main(rest)
    if cmd == "router":
        from services.runtime.router import main as router_main

        return router_main(rest)
    a = p.parse_args(argv)
    if a.cmd == "up":
        return cmd_up(a)
    if a.cmd == "status":
        return cmd_status(a)
    if a.cmd == "scenario":
        return cmd_scenario(a)
    p.print_help()
    return 2


if __name__ == "__main__":
    sys.exit(main())
