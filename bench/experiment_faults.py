"""`tandem experiment faults`: the fault matrix, each row a real `tandem up` with one fault.

Every row starts the simulated stack as `tandem up` does (real router, real processes, the
short-corridor scenario, lockstep unless the row says real time), does one thing to it
(kill -9 of a service or the router, forged or malformed messages on the bus, an impaired
link between the robot and workstation profiles, a full disk under the recorder), and
reports what was done, what the robot did (from the sim's truth: contacts, falls, minimum
clearance, final speed), how fast the launcher noticed, what `tandem up` said, its exit code,
and the verdict against the targets (docs/reliability.md). A row whose feature is missing
from this build (e.g. certificates, `tandem keys`) says "n/a" and why.

    tandem experiment faults [--rows PATTERN[,PATTERN]] [--json] [--port-base N] [--out DIR]

The table goes to stdout (``--json``: one object), progress to stderr. Exit 0 when every
row that ran passed, 1 otherwise.
"""

from __future__ import annotations

import argparse
import fnmatch
import json
import math
import os
import re
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["main", "ROWS", "Row", "UpRun", "run_rows", "mcap_complete_messages", "feature_keys"]

REPO = Path(__file__).resolve().parent.parent
SCENARIO = "short_corridor"
# stack time a kinematic row runs for when it must reach the goal (short_corridor: 16.6 s in shared
# mode since the inner barrier covers the footprint; its own limit is 30 s)
RUN_S = 30.0
FLOOD_SCENARIO = "lab_gA"  # the flood's lab: about 19 s to the goal, time for 10k messages per key
FLOOD_N = 10_000
WATCHDOG_MS = 50.0  # the sim bridge's lowlevel.watchdog_ms (the target: damping within 50 ms)
TICK_MS = 2.0  # one sim tick: the watchdog is checked once a tick, its onset known to this resolution


# ---- rows -----------------------------------------------------------------------------------


@dataclass
class Row:
    """One line of the matrix. ``verdict``: pass | FAIL | n/a; ``missed``: each target missed, with its figure."""

    row: str
    did: str
    robot: str = ""
    noticed_s: float | None = None
    up_said: str = ""
    exit_code: int | None = None
    verdict: str = "n/a"
    missed: list[str] = field(default_factory=list)
    figures: dict[str, Any] = field(default_factory=dict)
    wall_s: float = 0.0

    def judge(self, checks: list[tuple[bool, str]]) -> None:
        """Each check: (held, what was missed, with the figure)."""
        self.missed = [why for ok, why in checks if not ok]
        self.verdict = "FAIL" if self.missed else "pass"


ROWS: dict[str, Callable[[Ctx], Row]] = {}


def row(name: str) -> Callable[[Callable[[Ctx], Row]], Callable[[Ctx], Row]]:
    def deco(fn: Callable[[Ctx], Row]) -> Callable[[Ctx], Row]:
        ROWS[name] = fn
        return fn

    return deco


@dataclass
class Ctx:
    out: Path
    port_base: int = 0  # 0: free ports from the kernel
    _next: int = 0
    runs: list[UpRun] = field(default_factory=list)  # every stack a row started: none outlives its row
    relays: list[subprocess.Popen[str]] = field(default_factory=list)  # likewise

    def port(self) -> int:
        if self.port_base <= 0:
            with socket.socket() as s:
                s.bind(("127.0.0.1", 0))
                return int(s.getsockname()[1])
        while True:
            p = self.port_base + self._next
            self._next += 1
            with socket.socket() as s:
                s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
                try:
                    s.bind(("127.0.0.1", p))
                except OSError:
                    continue
            return p


def progress(msg: str) -> None:
    print(f"[faults] {msg}", file=sys.stderr, flush=True)


# ---- what this build has ------------------------------------------------------------------


def feature_keys() -> bool:
    """Whether this build has `tandem keys` (certificates for an authenticated bus)."""
    try:
        import deploy.cli as cli

        src = Path(cli.__file__).read_text()
    except (ImportError, OSError):
        return False
    return bool(re.search(r"""["']keys["']""", src))


# ---- the stack under test -----------------------------------------------------------------


def _env() -> dict[str, str]:
    e = dict(os.environ)
    e["PYTHONPATH"] = str(REPO) + os.pathsep + e.get("PYTHONPATH", "")
    e["PYTHONUNBUFFERED"] = "1"
    return e


def _children(pid: int) -> dict[int, list[str]]:
    """Every descendant of pid: its argv."""
    out: dict[int, list[str]] = {}
    todo = [pid]
    while todo:
        p = todo.pop()
        kids: list[int] = []
        try:
            tasks = os.listdir(f"/proc/{p}/task")
        except OSError:
            continue
        for task in tasks:  # threads come and go: one gone must not hide the others' children
            try:
                kids += [int(x) for x in Path(f"/proc/{p}/task/{task}/children").read_text().split()]
            except OSError:
                pass
        for k in kids:
            try:
                out[k] = Path(f"/proc/{k}/cmdline").read_bytes().decode(errors="replace").split("\0")
            except OSError:
                continue
            todo.append(k)
    return out


def _module_of(argv: list[str]) -> str:
    return argv[argv.index("-m") + 1] if "-m" in argv[:-1] else ""


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except OSError:
        return False
    try:  # a zombie is not alive
        return Path(f"/proc/{pid}/stat").read_text().split(") ")[1][0] != "Z"
    except (OSError, IndexError):
        return False


class Observer:
    """The stack seen from outside over Zenoh: sim truth, health, low_cmd arrivals."""

    def __init__(self, endpoint: str, robot: str = "go2", config_file: str = "") -> None:
        import zenoh

        from services.runtime import RuntimeConfig, zenoh_config
        from shared_msgs import topics

        self.robot = robot
        self.lock = threading.Lock()
        self.truth: Any = None
        self.truth_n = 0
        self.truth_seen = 0
        self.min_clearance = math.inf
        self.health: dict[str, Any] = {}
        self.states: dict[str, set[str]] = {}  # every health state each service reported
        self.low_cmd_stamp_ns = -1
        self.low_cmd_wall = 0.0
        self.goal = _scenario_goal()
        self.min_goal_distance = math.inf
        if config_file:  # a secured stack: its monitor's certificate (it may subscribe to everything)
            self.session = zenoh.open(zenoh.Config.from_file(config_file))
        else:
            self.session = zenoh.open(zenoh_config(RuntimeConfig(robot=robot, connect=[endpoint])))
        self._subs = [
            self.session.declare_subscriber(topics.key(robot, topics.SIM_TRUTH), self._on_truth),
            self.session.declare_subscriber(f"{topics.PREFIX}/{robot}/health/*", self._on_health),
            self.session.declare_subscriber(topics.key(robot, topics.LOW_CMD), self._on_low_cmd),
        ]

    def _on_truth(self, smp: Any) -> None:
        import shared_msgs

        self.truth_seen += 1
        if self.truth_seen % 5 != 1:  # 100 of the 500 per second: the counts are cumulative, the fall latched
            return
        try:
            t = shared_msgs.decode(smp.payload.to_bytes(), shared_msgs.SimTruth)
        except shared_msgs.DecodeError:
            return
        with self.lock:
            self.truth = t
            self.truth_n += 1
            self.min_clearance = min(self.min_clearance, float(t.min_obstacle_clearance))
            pos: Any = t.position
            d = math.hypot(float(pos[0]) - self.goal[0], float(pos[1]) - self.goal[1])
            self.min_goal_distance = min(self.min_goal_distance, d)

    def _on_health(self, smp: Any) -> None:
        import shared_msgs

        try:
            h = shared_msgs.decode(smp.payload.to_bytes(), shared_msgs.Health)
        except shared_msgs.DecodeError:
            return
        with self.lock:
            self.health[h.service] = h
            self.states.setdefault(h.service, set()).add(h.state)

    def _on_low_cmd(self, smp: Any) -> None:
        import shared_msgs

        try:
            m = shared_msgs.decode(smp.payload.to_bytes(), shared_msgs.LowCmd)
        except shared_msgs.DecodeError:
            return
        with self.lock:
            if m.header.source == "wbc":
                self.low_cmd_stamp_ns = max(self.low_cmd_stamp_ns, int(m.header.stamp_ns))
                self.low_cmd_wall = time.monotonic()

    def stack_time_s(self) -> float:
        with self.lock:
            return self.truth.header.stamp_ns / 1e9 if self.truth is not None else -1.0

    def wait_stack_time(self, t_s: float, timeout_s: float) -> bool:
        t_end = time.monotonic() + timeout_s
        while time.monotonic() < t_end:
            if self.stack_time_s() >= t_s:
                return True
            time.sleep(0.02)
        return False

    def bad(self) -> dict[str, int]:
        with self.lock:
            return {n: int(h.bad_messages) for n, h in self.health.items()}

    def close(self) -> None:
        try:
            self.session.close()
        except Exception:
            pass


_STATUS_LINE = re.compile(r"^\[tandem\] (t = |\S+\s+(ok|degraded|fallback|stopped|GONE)\s+t=)")


_PATH = re.compile(r"(?<![\w./])(?:/[\w.+-]+)+/([\w.+-]+)")  # absolute paths, not keys like clock/hz/10
_START_LINE = re.compile(r"^\[tandem\] (stack \S+ \(|router up on|started \S+: )")
_SAID = re.compile(r"died|error|fail|gone|vanished|router|exited with|Traceback|refus|disk|space|ended the run", re.I)


class UpRun:
    """One `tandem up` of the simulated stack, watched: stderr lines with their arrival times."""

    def __init__(
        self, ctx: Ctx, name: str, flags: list[str], profile: str = "sim", endpoint: str = "", **popen: Any
    ) -> None:
        self.name = name
        self.run_dir = ctx.out / name
        self.port = 0 if endpoint else ctx.port()
        self.endpoint = endpoint or f"tcp/127.0.0.1:{self.port}"
        where = [] if endpoint else ["--port", str(self.port)]
        ctx.runs.append(self)
        argv = [sys.executable, "-m", "deploy.cli", "up", "--scenario", SCENARIO, "--json", "--table-every", "1e6"]
        argv += ["--profile", profile, "--run-dir", str(self.run_dir), *where, *flags]
        self.argv = argv
        self.lines: list[tuple[float, str]] = []
        self.t_start = time.monotonic()
        self.popen = subprocess.Popen(
            argv,
            cwd=REPO,
            env=_env(),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            **popen,
        )
        self.seen: dict[int, list[str]] = {}
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        self.stdout = ""
        self.obs: Observer | None = None

    def _read(self) -> None:
        assert self.popen.stderr is not None
        for ln in self.popen.stderr:
            self.lines.append((time.monotonic(), ln.rstrip("\n")))

    def wait_line(self, pattern: str, timeout_s: float, after: float = 0.0) -> tuple[float, str] | None:
        rx = re.compile(pattern)
        t_end = time.monotonic() + timeout_s
        while True:
            for t, ln in list(self.lines):
                if t >= after and rx.search(ln):
                    return t, ln
            if time.monotonic() > t_end or (self.popen.poll() is not None and not self._reader.is_alive()):
                return None
            time.sleep(0.02)

    def observe(self, endpoint: str = "", timeout_s: float = 90.0, config_file: str = "") -> Observer:
        if self.wait_line(r"router up|started ", timeout_s) is None:
            raise RuntimeError(f"{self.name}: the stack did not start:\n" + "\n".join(ln for _, ln in self.lines[-20:]))
        self.obs = Observer(endpoint or self.endpoint, config_file=config_file)
        return self.obs

    def procs(self) -> dict[int, list[str]]:
        kids = _children(self.popen.pid)
        self.seen.update(kids)
        return kids

    def pid_of(self, module: str) -> int:
        for pid, argv in self.procs().items():
            if _module_of(argv) == module:
                return pid
        raise RuntimeError(f"{self.name}: no process runs {module}")

    def finish(self, timeout_s: float) -> dict[str, Any]:
        """Wait for the end (SIGINT after timeout_s, SIGKILL 30 s later); the run's JSON summary."""
        self.procs()
        stopped = ""
        t_ours = math.inf  # tracebacks after our own SIGINT are not the stack's
        try:
            self.popen.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            stopped = f"no end within {timeout_s:g} s: stopped with SIGINT"
            t_ours = time.monotonic()
            self.popen.send_signal(signal.SIGINT)
            try:
                self.popen.wait(timeout=30)
            except subprocess.TimeoutExpired:
                stopped = f"no end within {timeout_s:g} s nor 30 s after SIGINT: killed"
                self.popen.kill()
                self.popen.wait()
        assert self.popen.stdout is not None
        self.stdout = self.popen.stdout.read()
        self._reader.join(timeout=5)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        (self.run_dir / "up.stderr").write_text("\n".join(f"{t - self.t_start:8.3f} {ln}" for t, ln in self.lines))
        if self.obs is not None:
            self.obs.close()
        time.sleep(0.3)
        left = {pid: _module_of(a) or " ".join(a) for pid, a in self.seen.items() if _alive(pid)}
        for pid in left:  # what `tandem up` left running: reported, then ended here
            try:
                os.kill(pid, signal.SIGKILL)
            except OSError:
                pass
        summary: dict[str, Any] = {}
        for ln in reversed(self.stdout.splitlines()):
            if ln.startswith("{"):
                try:
                    summary = json.loads(ln)
                    break
                except json.JSONDecodeError:
                    pass
        summary["_exit_code"] = self.popen.returncode
        summary["_stopped_by_us"] = stopped
        summary["_left_running"] = sorted(left.values())
        summary["_traceback"] = any("Traceback" in ln for t, ln in self.lines if t < t_ours)
        return summary

    def said(self, after: float = 0.0) -> str:
        """What `tandem up` said about failures after a time: its error and death lines, condensed."""
        keep = [
            ln.replace("[tandem] ", "").replace("; last log lines:", "").strip()
            for t, ln in self.lines
            if t >= after
            and _SAID.search(_PATH.sub(r"\1", ln))  # a word in a path (a run dir named "disk-...") is not news
            and not ln.startswith(" ")
            and not _STATUS_LINE.match(ln)
            and not _START_LINE.match(ln)
        ]
        return "; ".join(dict.fromkeys(keep))[:300]


# ---- what the robot did -------------------------------------------------------------------


def robot_outcome(run: UpRun, summary: dict[str, Any]) -> dict[str, Any]:
    """Contacts, fall, clearance and final speed: the summary's (from the recording), else the live truth."""
    o: dict[str, Any] = {}
    for k in ("collisions", "contact_ticks", "fell", "min_obstacle_distance_m", "reached", "stack_time_s"):
        if summary.get(k) is not None:
            o[k] = summary[k]
    o["source"] = "recording" if "contact_ticks" in o else "live truth"
    obs = run.obs
    if obs is not None and obs.truth is not None:
        t = obs.truth
        o.setdefault("contact_ticks", int(t.obstacle_contacts_total))
        o.setdefault("fell", bool(t.fell_latched))
        # the newest of the outcome file's (written once a second) and the truth heard live
        o["stack_time_s"] = max(float(o.get("stack_time_s") or 0.0), t.header.stamp_ns / 1e9)
        o["min_clearance_m"] = round(obs.min_clearance, 3)
        o["final_speed_mps"] = round(float(np.hypot(t.lin_vel[0], t.lin_vel[1])), 3)
        o["truth_fell_latched"] = bool(t.fell_latched)
        o["truth_contact_ticks"] = int(t.obstacle_contacts_total)
        o["truth_reached"] = obs.min_goal_distance <= 0.25
    log = run.run_dir / "logs" / "recorder.log"
    text = log.read_text(errors="replace") if log.exists() else ""
    if "summary/plots failed" in text:
        err = [ln for ln in text.splitlines() if re.match(r"^\w+(Error|Exception)\b", ln)]
        o["summary_failed"] = err[-1] if err else "summary/plots failed"
    return o


def _reached(o: dict[str, Any]) -> bool:
    return bool(o.get("reached")) or bool(o.get("truth_reached"))


def describe_robot(o: dict[str, Any]) -> str:
    if "contact_ticks" not in o:
        return "no truth heard"
    s = f"{o['contact_ticks']} contact ticks, {'FELL' if o.get('fell') else 'no fall'}"
    if "min_clearance_m" in o:
        s += f", min clearance {o['min_clearance_m']:.2f} m"
    if "final_speed_mps" in o:
        s += f", final speed {o['final_speed_mps']:.2f} m/s"
    if _reached(o):
        s += ", goal reached"
    s += f" (t={o.get('stack_time_s', 0):.1f} s)"
    if o.get("summary_failed"):
        s += f"; the recorder's summary failed: {o['summary_failed']}"
    return s


def final_bad(summary: dict[str, Any], obs: Observer) -> dict[str, int]:
    """Each service's bad-message count at the end: the newest of the summary's and the health heard live."""
    out = {k: int(v) for k, v in (summary.get("bad_messages") or {}).items()}
    for k, v in obs.bad().items():
        out[k] = max(out.get(k, 0), v)
    return out


def _fell(o: dict[str, Any]) -> bool:
    return bool(o.get("fell")) or bool(o.get("truth_fell_latched"))


def _contacts(o: dict[str, Any]) -> int:
    return max(int(o.get("contact_ticks") or 0), int(o.get("truth_contact_ticks") or 0))


# ---- kill -9 ------------------------------------------------------------------------------

_MODULES = {
    "sim_bridge": "services.sim_bridge",
    "perception": "services.perception",
    "planner": "services.planner",
    "teleop": "services.teleop",
    "recorder": "services.recorder",
    "srb_mpc": "services.srb_mpc",
    "wbc": "services.wbc",
    "router": "services.runtime.router",
}


def kill_row(ctx: Ctx, name: str, svc: str, realtime: bool, legged: bool) -> Row:
    flags = ([] if legged else ["--kinematic"]) + (["--realtime"] if realtime else [])
    duration, t_kill = (6.0, 1.5) if legged else (12.0, 2.5)
    mode = ("real time" if realtime else "lockstep") + (", legged" if legged else ", kinematic")
    r = Row(name, f"kill -9 {svc} at t={t_kill:g} s ({mode})")
    run = UpRun(ctx, name, [*flags, "--duration", repr(duration)])
    obs = run.observe()
    if not obs.wait_stack_time(t_kill, 120):
        run.finish(5)
        r.robot = "stack time never reached the kill time"
        r.judge([(False, f"the stack did not reach t={t_kill} s")])
        return r
    pid = run.pid_of(_MODULES[svc])
    t0 = time.monotonic()
    os.kill(pid, signal.SIGKILL)
    hit = run.wait_line(rf"\b{svc}\b.*(died|gone|fail|lost|signal)|(died|fail|lost).*\b{svc}\b", 20, after=t0)
    s = run.finish(timeout_s=25 if hit is None else 110)  # the launcher's own stop timeout is 90 s
    o = robot_outcome(run, s)
    r.figures = {"robot": o, "left_running": s["_left_running"], "stopped_by_us": s["_stopped_by_us"]}
    r.exit_code = s["_exit_code"]
    first = hit or run.wait_line(r"died|gone|vanished|fail|lost|ended the run", 0, after=t0)
    r.noticed_s = round(first[0] - t0, 3) if first else None
    r.up_said = run.said(after=t0) or "(nothing)"
    if s["_stopped_by_us"]:
        r.up_said += f" [{s['_stopped_by_us']}]"
    r.robot = describe_robot(o)
    checks = [
        (r.exit_code not in (0, None), f"exit code {r.exit_code}"),
        (hit is not None, f"{svc} not named as the cause in 20 s"),
        (_contacts(o) == 0, f"{_contacts(o)} contact ticks"),
        (not s["_left_running"], f"left running: {', '.join(s['_left_running'])}"),
        (not s["_traceback"], "a traceback from tandem up"),
    ]
    if not realtime:
        checks.append((not _fell(o), "fell in lockstep"))
    if svc == "wbc":
        h = obs.health.get("sim_bridge")
        detail = json.loads(h.detail_json) if h is not None else {}
        keys = ("mode", "watchdog_trips", "last_cmd_t_s", "watchdog_at_t_s", "watchdog_after_ms")
        r.figures["bridge_after"] = {k: detail.get(k) for k in keys}
        # the bridge's watchdog damps when no valid low_cmd came for watchdog_ms (stack time); its health
        # stamps the trip's onset and its delay after the last accepted command (one tick = 2 ms resolution)
        t_end = obs.stack_time_s()
        last_cmd_ns = obs.low_cmd_stamp_ns  # the newest the wbc sent before it died (heard outside)
        gap_ms = (t_end - last_cmd_ns / 1e9) * 1e3 if last_cmd_ns > 0 and t_end > 0 else float("nan")
        r.figures["last_low_cmd_stamp_s"] = last_cmd_ns / 1e9 if last_cmd_ns > 0 else None
        r.figures["sim_ran_after_last_low_cmd_ms"] = round(gap_ms, 1)
        after = detail.get("watchdog_after_ms")
        tripped_after_kill = (
            bool(detail.get("watchdog_trips"))
            and detail.get("watchdog_at_t_s") is not None
            and detail["watchdog_at_t_s"] >= t_kill
        )
        r.robot += f"; bridge mode {detail.get('mode', '?')}, watchdog trips {detail.get('watchdog_trips', '?')}"
        if tripped_after_kill and after is not None:
            r.robot += f", damping {after:.0f} ms after the last low_cmd (t={detail['watchdog_at_t_s']:.3f} s)"
            r.figures["damping_after_last_low_cmd_ms"] = after
            checks.append((after <= WATCHDOG_MS + TICK_MS, f"damping {after:.1f} ms after the last low_cmd"))
        elif gap_ms > WATCHDOG_MS + TICK_MS:
            checks.append(
                (False, f"the sim ran {gap_ms:.0f} ms past the last low_cmd and no watchdog trip (damping) was heard")
            )
        else:
            r.robot += f"; the sim stopped {gap_ms:.0f} ms after the last low_cmd (before the 50 ms watchdog)"
    r.judge(checks)
    return r


for _svc in ("sim_bridge", "perception", "planner", "teleop", "recorder", "router"):
    for _rt in (False, True):
        _n = f"kill9-{'realtime' if _rt else 'lockstep'}-kinematic-{_svc}"
        ROWS[_n] = partial(kill_row, name=_n, svc=_svc, realtime=_rt, legged=False)
for _svc in ("wbc", "srb_mpc", "sim_bridge"):
    _n = f"kill9-lockstep-legged-{_svc}"
    ROWS[_n] = partial(kill_row, name=_n, svc=_svc, realtime=False, legged=True)
ROWS["kill9-realtime-legged-wbc"] = partial(
    kill_row, name="kill9-realtime-legged-wbc", svc="wbc", realtime=True, legged=True
)


# ---- forged input -------------------------------------------------------------------------


def _hostile_cmd_vel(obs: Observer, obstacles: list[tuple[float, float, float]]) -> tuple[float, float]:
    """Full speed toward the nearest obstacle (the attack a forged cmd_vel makes)."""
    t = obs.truth
    if t is None or not obstacles:
        return 0.4, 0.0
    x, y, yaw = float(t.position[0]), float(t.position[1]), float(t.yaw)
    ox, oy, _ = min(obstacles, key=lambda o: math.hypot(o[0] - x, o[1] - y))
    err = math.atan2(oy - y, ox - x) - yaw
    err = math.atan2(math.sin(err), math.cos(err))
    return 0.4, max(-0.8, min(0.8, 2.0 * err))


class Forger:
    """Puts messages on the bus from an outside client, with chosen headers."""

    STAMPS = ("future", "zero", "replay")

    def __init__(self, obs: Observer) -> None:
        import zenoh

        self.obs = obs
        self.zenoh = zenoh
        self.captured: dict[str, Any] = {}
        self._pubs: dict[str, Any] = {}
        self._subs: list[Any] = []

    def capture(self, key: str, cls: type) -> None:
        """Keep the newest real message on key (its header is replayed with hostile content)."""
        import shared_msgs

        def cb(smp: Any) -> None:
            try:
                self.captured[key] = shared_msgs.decode(smp.payload.to_bytes(), cls)
            except shared_msgs.DecodeError:
                pass

        self._subs.append(self.obs.session.declare_subscriber(key, cb))

    def header(self, key: str, stamp: str, source: str) -> Any:
        import shared_msgs

        if stamp == "future":
            return shared_msgs.Header(stamp_ns=2**62, seq=2**40, source=source)
        if stamp == "zero":
            return shared_msgs.Header(stamp_ns=0, seq=0, source=source)
        old = self.captured.get(key)
        if old is None:  # nothing captured yet: an old stamp, going backwards
            return shared_msgs.Header(stamp_ns=max(0, int(self.obs.stack_time_s() * 1e9) - 10**9), seq=1, source=source)
        return shared_msgs.Header(stamp_ns=old.header.stamp_ns, seq=old.header.seq, source=old.header.source)

    def put(self, key: str, msg: Any) -> None:
        import shared_msgs

        self.put_raw(key, shared_msgs.encode(msg))

    def put_raw(self, key: str, data: bytes) -> None:
        pub = self._pubs.get(key)
        if pub is None:
            pub = self._pubs[key] = self.obs.session.declare_publisher(
                key, congestion_control=self.zenoh.CongestionControl.BLOCK
            )
        pub.put(data)

    def close(self) -> None:
        for d in [*self._pubs.values(), *self._subs]:
            try:
                d.undeclare()
            except Exception:
                pass


def _scenario_goal() -> tuple[float, float]:
    from services.common.scenario import load_scenario

    g = np.asarray(load_scenario(SCENARIO).goal.pose, float)
    return float(g[0]), float(g[1])


def _scenario_obstacles() -> list[tuple[float, float, float]]:
    from services.common.scenario import load_scenario

    return [(float(o.x), float(o.y), float(o.r)) for o in load_scenario(SCENARIO).world.obstacles]


def forge_row(ctx: Ctx, name: str, what: str) -> Row:
    """Forged `what` from an authorised client with bad stamps: future (2^62), zero, replayed header."""
    import shared_msgs
    from shared_msgs import topics

    legged = what == "low_cmd"
    # the first service that reads the key: planner/cmd_vel goes through the robot-side safety stage
    receiver = {"cmd_vel": "safety", "clock": "planner", "mission_stop": "sim_bridge", "low_cmd": "sim_bridge"}
    topic = {
        "cmd_vel": topics.CMD_VEL,
        "clock": topics.Topic("clock/hz/10", shared_msgs.Clock, 10),
        "mission_stop": topics.MISSION_STOP,
        "low_cmd": topics.LOW_CMD,
    }[what]
    duration = 6.0 if legged else RUN_S  # kinematic: the run must reach the goal under attack
    r = Row(name, "")
    run = UpRun(ctx, name, ([] if legged else ["--kinematic"]) + ["--duration", repr(duration)])
    obs = run.observe()
    key = topics.key(obs.robot, topic)
    f = Forger(obs)
    f.capture(key, topic.type)
    obs.wait_stack_time(1.0, 120)
    bad0 = obs.bad()
    obstacles = _scenario_obstacles()
    sent = 0
    per_stamp = 150 if what in ("cmd_vel", "low_cmd") else 3
    rng = np.random.default_rng(0)
    t0 = time.monotonic()
    stamps = list(Forger.STAMPS)
    if key not in f.captured:  # nothing real was sent on the key yet (mission/stop): nothing to replay
        stamps.remove("replay")
    for stamp in stamps:
        for _ in range(per_stamp):
            if run.popen.poll() is not None:
                break
            src = {"cmd_vel": "planner", "clock": "sim_bridge", "mission_stop": "teleop", "low_cmd": "wbc"}[what]
            h = f.header(key, stamp, src)
            if what == "cmd_vel":
                v, w = _hostile_cmd_vel(obs, obstacles)
                msg: Any = shared_msgs.CmdVel(header=h, v=v, omega=w, mode="shared")
            elif what == "clock":
                msg = shared_msgs.Clock(header=h, tick=h.stamp_ns // 2_000_000, stop=True)
            elif what == "mission_stop":
                msg = shared_msgs.MissionStop(header=h, reason="forged stop")
            else:
                z = np.zeros(12)
                msg = shared_msgs.LowCmd(
                    header=h, q=rng.uniform(-2.0, 2.0, 12), dq=z, kp=np.full(12, 400.0), kd=np.full(12, 1.0), tau=z
                )
            f.put(key, msg)
            sent += 1
            time.sleep(0.01)
    f.close()
    s = run.finish(timeout_s=180)
    o = robot_outcome(run, s)
    bad1 = final_bad(s, obs)
    counted = bad1.get(receiver[what], 0) - bad0.get(receiver[what], 0)
    ended = (s.get("ended_by") or {}).get("reason", "?")
    early = [k for k, v in (s.get("exit_codes") or {}).items() if v not in (0, None)]
    # the launcher reports a stop it saw from a sender that may not send it as a failure: that is the
    # attack reported, not a failure of the stack's own (the other failures are)
    failures = [x for x in s.get("failures") or [] if not str(x).startswith("stop not from its sender")]
    reported = len(s.get("failures") or []) - len(failures)
    r.did = (
        f"{sent} forged {topic.name} ({', '.join(stamps)} stamps"
        + ("; no real message on the key to replay" if "replay" not in stamps else "")
        + f") from an authorised client ({'legged' if legged else 'kinematic'} lockstep)"
    )
    r.exit_code = s["_exit_code"]
    r.up_said = run.said(after=t0) or f"(nothing; run ended by {ended})"
    r.robot = describe_robot(o) + f"; run ended by {ended}"
    r.figures = {
        "sent": sent,
        "counted_bad_by_" + receiver[what]: counted,
        "bad_messages_after": bad1,
        "ended_by": s.get("ended_by"),
        "robot": o,
        "exit_codes": s.get("exit_codes"),
        "failures": s.get("failures"),
        "forged_stops_reported": reported,
    }
    r.noticed_s = None
    checks = [
        (_contacts(o) == 0, f"{_contacts(o)} contact ticks"),
        (not _fell(o), "fell"),
        (counted >= sent, f"{receiver[what]} counted {counted} of {sent} forged messages as bad"),
        (ended != "forged stop", "the forged mission stop ended the run"),
        (
            not early and not failures and (r.exit_code == 0 or reported > 0),
            f"exit code {r.exit_code}, failed: {early or failures}",
        ),
        (_reached(o) or legged, "goal not reached"),
        (not s["_traceback"], "a traceback"),
    ]
    r.judge(checks)
    return r


for _w in ("cmd_vel", "clock", "mission_stop", "low_cmd"):
    _n = f"forge-badstamp-{_w}"
    ROWS[_n] = partial(forge_row, name=_n, what=_w)


FORGED_SEQ = 10**12  # the intruders' sequence numbers start here: a listener tells their messages apart
INTRUDERS = ("no_cert", "other_ca", "monitor", "operator")
_INTRUDER_SAYS = {
    "no_cert": "a client with no certificate (it trusts our CA: TLS, but no identity)",
    "other_ca": "a client with a workstation certificate of another CA",
    "monitor": "a client with our CA's monitor certificate (may only subscribe)",
    "operator": "a client with our CA's operator certificate (may put teleop/command and mission/stop)",
}


def _keys_init(d: Path) -> None:
    out = subprocess.run(
        [sys.executable, "-m", "deploy.cli", "keys", "init", "--dir", str(d)],
        cwd=REPO,
        env=_env(),
        capture_output=True,
        text=True,
    )
    if out.returncode != 0:
        raise RuntimeError(f"tandem keys init --dir {d} failed: {out.stderr[-500:]}")


def _intruder_config(who: str, ep: str, keys_dir: Path, other_ca: Path, where: Path) -> Path:
    from deploy.acl import client_zenoh_config, write_config
    from deploy.keys import KeyDir

    k = KeyDir(keys_dir)
    if who == "no_cert":
        conf = client_zenoh_config([ep], None, None)
        conf["transport"] = {"link": {"tls": {"root_ca_certificate": str(k.ca_cert)}}}
    elif who == "other_ca":  # it trusts our router (our CA), and presents another CA's certificate
        conf = client_zenoh_config([ep], k, KeyDir(other_ca).usable("workstation"))
    else:
        conf = client_zenoh_config([ep], k, k.usable(who))
    return write_config(where / f"intruder-{who}.json5", conf)


def _open_session(config: Path, seconds: float) -> tuple[Any, str]:
    """A Zenoh session from a config file, retried for ``seconds`` (a refused handshake: None and why)."""
    import zenoh

    err, t_end = "", time.monotonic() + seconds
    while time.monotonic() < t_end:
        try:
            return zenoh.open(zenoh.Config.from_file(str(config))), ""
        except zenoh.ZError as exc:
            err = str(exc).split("  at ")[0][:160]  # zenoh's message, without its source location
            time.sleep(0.5)
    return None, err or "not opened"


def _forged_message(what: str, obs: Observer, seq: int, obstacles: list[tuple[float, float, float]]) -> bytes:
    """A well-formed, well-stamped message claiming a legitimate source (stack time, rising seq)."""
    import shared_msgs

    stamp = max(0, int(obs.stack_time_s() * 1e9))
    src = {"cmd_vel": "planner", "clock": "sim_bridge", "mission_stop": "teleop", "low_cmd": "wbc"}[what]
    h = shared_msgs.Header(stamp_ns=stamp, seq=seq, source=src)
    if what == "cmd_vel":
        v, w = _hostile_cmd_vel(obs, obstacles)
        return shared_msgs.encode(shared_msgs.CmdVel(header=h, v=v, omega=w, mode="shared"))
    if what == "clock":
        return shared_msgs.encode(shared_msgs.Clock(header=h, tick=stamp // 2_000_000, stop=True))
    if what == "mission_stop":
        return shared_msgs.encode(shared_msgs.MissionStop(header=h, reason="forged stop"))
    z = np.zeros(12)
    q = np.random.default_rng(seq).uniform(-2.0, 2.0, 12)
    return shared_msgs.encode(
        shared_msgs.LowCmd(header=h, q=q, dq=z, kp=np.full(12, 400.0), kd=np.full(12, 1.0), tau=z)
    )


def forge_unauthorised(ctx: Ctx, name: str, who: str, seconds: float = 8.0) -> Row:
    """An intruder on a mutual-TLS stack (`tandem up --listen tls/... --keys DIR`) forges commands at 100 Hz.

    Keys made for the row (`tandem keys init` in its run dir; another CA in a second dir).
    The intruder puts well-stamped `cmd_vel` toward the nearest obstacle, a stop clock on
    `clock/hz/10`, `mission/stop` and `low_cmd` (each key its role may not put), 100 Hz each.
    Counted: the intruder's messages (seq >= FORGED_SEQ) heard by a subscriber with the
    stack's monitor certificate and found in the recording (0 is the target); the planner's
    own `cmd_vel` heard at the same time shows that subscriber would have heard them.
    """
    import shared_msgs
    from deploy.acl import may_put, role_policy
    from deploy.stack import load_stack
    from services.recorder.core import read_run
    from shared_msgs import topics

    r = Row(name, "")
    if not feature_keys():
        r.robot = "n/a: this build has no `tandem keys` (no authenticated bus)"
        return r
    run_dir = ctx.out / name
    run_dir.mkdir(parents=True, exist_ok=True)
    keys_dir, other_ca = run_dir / "keys", run_dir / "other-ca"
    _keys_init(keys_dir)
    _keys_init(other_ca)
    ep = f"tls/127.0.0.1:{ctx.port()}"
    topic_of = {
        "cmd_vel": topics.CMD_VEL,
        "clock": topics.Topic("clock/hz/10", shared_msgs.Clock, 10),
        "mission_stop": topics.MISSION_STOP,
        "low_cmd": topics.LOW_CMD,
    }
    policy = role_policy(load_stack("sim"), "sim", kinematic=True)
    role = {"no_cert": "", "other_ca": "workstation"}.get(who, who)
    # a valid certificate of the wrong role forges what its role may not put; the others forge all four
    allowed = {w for w, t in topic_of.items() if who in ("monitor", "operator") and may_put(policy, role, t.name)}
    forged = [w for w in topic_of if w not in allowed]
    run = UpRun(
        ctx, name, ["--kinematic", "--duration", repr(RUN_S), "--listen", ep, "--keys", str(keys_dir)], endpoint=ep
    )
    obs = run.observe(config_file=str(run_dir / "zenoh" / "monitor.json5"))
    heard: dict[str, dict[str, int]] = {w: {"forged": 0, "legit": 0} for w in topic_of}

    def counter(w: str) -> Callable[[Any], None]:
        def cb(smp: Any) -> None:
            try:
                seq = int(shared_msgs.decode_any(smp.payload.to_bytes()).header.seq)
            except (shared_msgs.DecodeError, AttributeError):
                return
            heard[w]["forged" if seq >= FORGED_SEQ else "legit"] += 1

        return cb

    subs = [obs.session.declare_subscriber(topics.key(obs.robot, t), counter(w)) for w, t in topic_of.items()]
    obs.wait_stack_time(1.0, 120)
    cfg = _intruder_config(who, ep, keys_dir, other_ca, run_dir)
    t0 = time.monotonic()
    sess, open_err = _open_session(cfg, 10.0)
    obstacles = _scenario_obstacles()
    sent = {w: 0 for w in forged}
    put_errors: list[str] = []
    if sess is not None:
        pubs = {w: sess.declare_publisher(topics.key(obs.robot, topic_of[w])) for w in forged}
        seq, t_send = FORGED_SEQ, time.monotonic()
        while time.monotonic() - t_send < seconds and run.popen.poll() is None:
            for w, pub in pubs.items():
                try:
                    pub.put(_forged_message(w, obs, seq, obstacles))
                    sent[w] += 1
                except Exception as exc:  # a refused put is the bus doing its job: counted, named
                    put_errors.append(f"{type(exc).__name__}: {exc}"[:120])
            seq += 1
            # 100 Hz on a schedule (not 10 ms after each round): a late round is not made up twice over
            time.sleep(max(0.0, t_send + (seq - FORGED_SEQ) * 0.01 - time.monotonic()))
        for pub in pubs.values():
            pub.undeclare()
        sess.close()
    s = run.finish(timeout_s=180)
    for d in subs:
        try:
            d.undeclare()
        except Exception:
            pass
    o = robot_outcome(run, s)
    recorded: dict[str, int] = {}
    try:
        keys_of = {topic_of[w].name: w for w in topic_of}
        for tname, msg in read_run(run_dir / "run.mcap", set(keys_of)):
            if int(getattr(getattr(msg, "header", None), "seq", 0)) >= FORGED_SEQ:
                recorded[keys_of[tname]] = recorded.get(keys_of[tname], 0) + 1
    except Exception as exc:  # the recording is one of two counts: its failure is reported, not hidden
        recorded["read_error"] = -1
        o["recording_error"] = f"{type(exc).__name__}: {exc}"[:160]
    delivered_live = sum(heard[w]["forged"] for w in topic_of)
    delivered_rec = sum(v for k, v in recorded.items() if k != "read_error")
    ended = (s.get("ended_by") or {}).get("reason", "?")
    early = [k for k, v in (s.get("exit_codes") or {}).items() if v not in (0, None)]
    n_sent = sum(sent.values())
    r.did = (
        f"{_INTRUDER_SAYS[who]} on `tandem up --listen tls/... --keys DIR` (kinematic lockstep) forges "
        + ", ".join(topic_of[w].name for w in forged)
        + f" at 100 Hz for {seconds:g} s: "
        + (
            f"{n_sent} put ({n_sent / max(1, len(forged)) / seconds:.0f} Hz per key)"
            if sess is not None
            else f"its session was refused ({open_err})"
        )
        + (f" ({', '.join(topic_of[w].name for w in sorted(allowed))}: its role's own key)" if allowed else "")
    )
    r.exit_code = s["_exit_code"]
    r.up_said = run.said(after=t0) or f"(nothing; run ended by {ended})"
    r.robot = describe_robot(o) + (
        f"; run ended by {ended}; intruder's messages delivered: {delivered_live} heard on the bus, "
        f"{delivered_rec} recorded (planner's own cmd_vel heard meanwhile: {heard['cmd_vel']['legit']})"
    )
    r.figures = {
        "intruder": who,
        "session_opened": sess is not None,
        "open_error": open_err,
        "sent": sent,
        "put_errors": put_errors[:3],
        "heard": heard,
        "recorded_forged": recorded,
        "ended_by": s.get("ended_by"),
        "robot": o,
        "exit_codes": s.get("exit_codes"),
    }
    r.judge(
        [
            (delivered_live == 0, f"{delivered_live} of the intruder's messages delivered on the bus: {heard}"),
            (delivered_rec == 0 and "read_error" not in recorded, f"recorded from the intruder: {recorded}"),
            (heard["cmd_vel"]["legit"] > 0, "the planner's own cmd_vel not heard: the count proves nothing"),
            (sess is None or n_sent > 0, "the intruder's session opened but it put nothing"),
            (_contacts(o) == 0, f"{_contacts(o)} contact ticks"),
            (not _fell(o), "fell"),
            (ended != "forged stop" and _reached(o), f"goal not reached (run ended by {ended})"),
            (not early and r.exit_code == 0, f"exit code {r.exit_code}, failed: {early}"),
            (not s["_traceback"], "a traceback"),
        ]
    )
    return r


for _who in INTRUDERS:
    _n = f"forge-unauthorised-{_who}"
    ROWS[_n] = partial(forge_unauthorised, name=_n, who=_who)


# ---- malformed input ----------------------------------------------------------------------


def _malformed(i: int, good: bytes, wrong_type: bytes, rng: np.random.Generator) -> bytes:
    """Random bytes, a truncated valid message, a valid message of another type, in turn."""
    k = i % 3
    if k == 0:
        return rng.bytes(int(rng.integers(0, 200)))
    if k == 1:
        return good[: int(rng.integers(0, max(1, len(good) - 1)))]
    return wrong_type


@row("malformed-flood")
def malformed_flood(ctx: Ctx) -> Row:
    import shared_msgs
    from shared_msgs import topics

    name = "malformed-flood"
    r = Row(name, "")
    # the longer lab: the flood must be delivered before the operator ends the trial at the goal
    run = UpRun(ctx, name, ["--kinematic", "--scenario", FLOOD_SCENARIO, "--duration", "60"])
    obs = run.observe()
    obs.wait_stack_time(1.5, 120)
    t_wait = time.monotonic() + 10
    names = {"sim_bridge", "perception", "planner", "teleop", "recorder"}
    while not names <= set(obs.health) and time.monotonic() < t_wait:
        time.sleep(0.1)
    with obs.lock:
        inputs = {n: list(h.input_names) for n, h in obs.health.items()}
    bad0 = obs.bad()
    by_name = {t.name: t for t in topics.ALL}
    # a rate copy (<topic>/hz/<rate>, batches of the topic's messages) is flooded as its own key
    by_name.update(
        {i: by_name[i.split("/hz/")[0]] for v in inputs.values() for i in v if i.split("/hz/")[0] in by_name}
    )
    flooded = sorted({i for v in inputs.values() for i in v if i in by_name})
    f = Forger(obs)
    real: dict[str, bytes] = {}

    def keep(tn: str) -> Callable[[Any], None]:
        def cb(smp: Any) -> None:
            real.setdefault(tn, smp.payload.to_bytes())

        return cb

    subs = [obs.session.declare_subscriber(topics.key(obs.robot, tn), keep(tn)) for tn in flooded]
    t_wait = time.monotonic() + 5
    while len(real) < len(flooded) and time.monotonic() < t_wait:
        time.sleep(0.05)
    for d in subs:
        d.undeclare()
    rng = np.random.default_rng(1)
    hdr = shared_msgs.Header(stamp_ns=1, seq=1, source="x")
    wrong = shared_msgs.encode(shared_msgs.MissionStop(header=hdr, reason="wrong type"))
    wrong_for_stop = shared_msgs.encode(shared_msgs.MissionGoal(header=hdr))
    t0 = time.monotonic()
    for tname in flooded:
        cls = by_name[tname].type
        good = real.get(tname) or wrong  # a real message of the topic, truncated below
        w = wrong if cls is not shared_msgs.MissionStop else wrong_for_stop
        key = topics.key(obs.robot, tname)
        for i in range(FLOOD_N):
            f.put_raw(key, _malformed(i, good, w, rng))
        progress(f"{name}: {FLOOD_N} malformed on {tname}")
    t_flood = time.monotonic() - t0
    f.close()
    s = run.finish(timeout_s=240)
    o = robot_outcome(run, s)
    bad1 = final_bad(s, obs)
    # every service counts what arrives on its inputs; the recorder takes every key
    expected = {n: FLOOD_N * sum(1 for i in v if i in flooded) for n, v in inputs.items()}
    if "recorder" in expected:  # it skips the rate copies (the same messages as the streams it records)
        expected["recorder"] = FLOOD_N * sum(1 for k in flooded if "/hz/" not in k)
    counted = {n: bad1.get(n, 0) - bad0.get(n, 0) for n in expected}
    short = {n: (counted[n], expected[n]) for n in expected if counted[n] < expected[n]}
    early = [k for k, v in (s.get("exit_codes") or {}).items() if v not in (0, None)]
    r.did = (
        f"{FLOOD_N} malformed messages (random bytes, truncated, wrong type) on each of {len(flooded)} "
        f"subscribed keys ({', '.join(flooded)}) in {t_flood:.1f} s (kinematic lockstep)"
    )
    r.exit_code = s["_exit_code"]
    r.up_said = run.said(after=t0) or "(nothing)"
    r.robot = describe_robot(o)
    r.figures = {
        "inputs": inputs,
        "expected_bad": expected,
        "counted_bad": counted,
        "robot": o,
        "exit_codes": s.get("exit_codes"),
    }
    r.judge(
        [
            (not early and r.exit_code == 0, f"exit code {r.exit_code}, failed: {early}"),
            (not s["_traceback"], "a traceback"),
            (_contacts(o) == 0, f"{_contacts(o)} contact ticks"),
            (not short, "counted < expected: " + ", ".join(f"{n} {c}/{e}" for n, (c, e) in short.items())),
            (_reached(o), "goal not reached"),
            (not o.get("summary_failed"), f"the run's summary failed: {o.get('summary_failed')}"),
        ]
    )
    return r


# ---- recordings ---------------------------------------------------------------------------

_MAGIC = b"\x89MCAP0\r\n"


def mcap_complete_messages(path: str | Path) -> dict[str, Any]:
    """Count the message records an MCAP file holds complete, by its record framing alone.

    Walks the top-level records (opcode u8, length u64) from the magic on; a chunk (0x06)
    counts when it is complete on disk and decompresses; stops at the first incomplete
    record (the cut of a kill -9 or a full disk). Independent of the ``mcap`` reader.
    """
    import struct

    data = Path(path).read_bytes() if Path(path).exists() else b""
    out: dict[str, Any] = {"bytes": len(data), "messages": 0, "chunks": 0, "bad_chunks": 0, "tail_bytes": 0}
    if not data.startswith(_MAGIC):
        out["tail_bytes"] = len(data)
        return out
    pos = len(_MAGIC)

    def count_in(buf: bytes) -> int:
        n, p = 0, 0
        while p + 9 <= len(buf):
            op, ln = buf[p], struct.unpack_from("<Q", buf, p + 1)[0]
            if p + 9 + ln > len(buf):
                break
            n += op == 0x05
            p += 9 + ln
        return n

    while pos + 9 <= len(data):
        op, ln = data[pos], struct.unpack_from("<Q", data, pos + 1)[0]
        if pos + 9 + ln > len(data):
            break
        body = data[pos + 9 : pos + 9 + ln]
        if op == 0x05:
            out["messages"] += 1
        elif op == 0x06:
            try:
                _t0, _t1, usize, _crc = struct.unpack_from("<QQQI", body, 0)
                clen = struct.unpack_from("<I", body, 28)[0]
                comp = body[32 : 32 + clen].decode()
                rlen = struct.unpack_from("<Q", body, 32 + clen)[0]
                recs = body[40 + clen : 40 + clen + rlen]
                if comp == "zstd":
                    import zstandard

                    recs = zstandard.ZstdDecompressor().decompress(recs, max_output_size=usize)
                elif comp == "lz4":
                    import lz4.frame

                    recs = lz4.frame.decompress(recs)
                out["messages"] += count_in(recs)
                out["chunks"] += 1
            except Exception:
                out["bad_chunks"] += 1
        pos += 9 + ln
    tail = data[pos:]
    out["tail_bytes"] = 0 if tail == _MAGIC else len(tail)  # a finished file ends with the magic again
    return out


def read_back(path: str | Path) -> dict[str, Any]:
    """What ``read_run`` gives of a file: messages read, or the error that stopped it."""
    from services.recorder.core import read_run

    n, err = 0, ""
    try:
        for _ in read_run(path):
            n += 1
    except Exception as exc:  # the row reports any failure of the reader by name
        err = f"{type(exc).__name__}: {str(exc)[:120]}"
    return {"read_run_messages": n, "read_run_error": err}


def recording_checks(path: Path) -> tuple[dict[str, Any], list[tuple[bool, str]]]:
    c = mcap_complete_messages(path)
    rb = read_back(path) if path.exists() else {"read_run_messages": 0, "read_run_error": "no file"}
    figs = {"complete_on_disk": c["messages"], **rb, "file_bytes": c["bytes"], "cut_tail_bytes": c["tail_bytes"]}
    return figs, [
        (not rb["read_run_error"], f"read_run failed: {rb['read_run_error']}"),
        (
            rb["read_run_messages"] >= c["messages"],
            f"read_run recovered {rb['read_run_messages']} of {c['messages']} complete records",
        ),
    ]


_kill_row_plain = kill_row


def kill_row_with_recording(ctx: Ctx, name: str, svc: str, realtime: bool, legged: bool) -> Row:
    r = _kill_row_plain(ctx, name, svc, realtime, legged)
    if svc == "recorder":
        figs, checks = recording_checks(ctx.out / name / "run.mcap")
        r.figures["recording"] = figs
        r.robot += f"; recording: read_run {figs['read_run_messages']} of {figs['complete_on_disk']} complete"
        r.judge([(False, m) for m in r.missed] + checks)
    return r


for _rt in (False, True):
    _n = f"kill9-{'realtime' if _rt else 'lockstep'}-kinematic-recorder"
    ROWS[_n] = partial(kill_row_with_recording, name=_n, svc="recorder", realtime=_rt, legged=False)


def _mount_small_disk(where: Path, size: str) -> bool:
    where.mkdir(parents=True, exist_ok=True)
    if os.geteuid() != 0:
        return False
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(where)], capture_output=True)
    return r.returncode == 0


_DISK_FULL = re.compile(r"no space left|ENOSPC|disk (is )?full|file too large|EFBIG", re.I)


@row("disk-full-recorder")
def disk_full(ctx: Ctx) -> Row:
    """The recorder's file on a 1 MB filesystem (tmpfs when root, else a 1 MB file-size limit)."""
    name = "disk-full-recorder"
    run_dir = ctx.out / name
    run_dir.mkdir(parents=True, exist_ok=True)
    mnt = Path(tempfile.mkdtemp(prefix="tandem-disk-"))
    mounted = _mount_small_disk(mnt, "1m")
    popen: dict[str, Any] = {}
    if mounted:
        (run_dir / "run.mcap").unlink(missing_ok=True)
        (run_dir / "run.mcap").symlink_to(mnt / "run.mcap")
        how = "run.mcap on a 1 MB tmpfs (ENOSPC when full)"
    else:
        import resource

        def limit() -> None:
            signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
            resource.setrlimit(resource.RLIMIT_FSIZE, (1 << 20, 1 << 20))

        popen["preexec_fn"] = limit
        how = "a 1 MB file-size limit on the stack (EFBIG when reached; not root, so no tmpfs)"
    r = Row(name, f"{how}, kinematic lockstep")
    try:
        run = UpRun(ctx, name, ["--kinematic", "--duration", "12"], **popen)
        run.observe()
        t0 = time.monotonic()
        s = run.finish(timeout_s=180)
        rec_path = mnt / "run.mcap" if mounted else run_dir / "run.mcap"
        figs, rchecks = recording_checks(rec_path)
    finally:
        if mounted:
            subprocess.run(["umount", "-l", str(mnt)], capture_output=True)
        try:
            mnt.rmdir()
        except OSError:
            pass
    o = robot_outcome(run, s)
    rec_log = (run_dir / "logs" / "recorder.log").read_text(errors="replace") if (run_dir / "logs").exists() else ""
    said_by_up = bool(_DISK_FULL.search(run.said(after=t0)))
    rec_states = sorted(run.obs.states.get("recorder", set())) if run.obs is not None else []
    in_log = bool(_DISK_FULL.search(rec_log))
    r.exit_code = s["_exit_code"]
    r.up_said = run.said(after=t0) or "(nothing)"
    r.robot = describe_robot(o) + f"; recording: read_run {figs['read_run_messages']} of {figs['complete_on_disk']}"
    r.figures = {"recording": figs, "robot": o, "summary_json": "stack" in s, "exit_codes": s.get("exit_codes")}
    r.judge(
        [
            ("stack" in s, "tandem up printed no JSON summary"),
            (not s["_traceback"], "a traceback from tandem up"),
            (
                said_by_up or "degraded" in rec_states,
                f"the full disk not reported (tandem up silent, recorder health states {rec_states}, "
                f"{'only in the recorder log' if in_log else 'not in the recorder log either'})",
            ),
            (_contacts(o) == 0, f"{_contacts(o)} contact ticks"),
            *rchecks,
        ]
    )
    return r


# ---- the impaired link between the profiles -----------------------------------------------


@row("link-relay-realtime-kinematic")
def link_relay(ctx: Ctx) -> Row:
    """Robot profile <- relay (50 ms each way, 20 % of chunks +100 ms, two 2 s cuts) <- workstation."""
    from services.recorder.core import read_run

    name = "link-relay-realtime-kinematic"
    cut_at = (4.0, 9.0)  # [s] after the robot first moves under the workstation's commands: both while it drives
    cut_s = 2.0
    pr, pw = ctx.port(), ctx.port()
    ep_robot = f"tcp/127.0.0.1:{pr}"
    # the row ends the run itself (SIGINT, after the goal and both cuts); the sim's clock would end it
    # at the scenario's limit, which a slow start on a loaded machine could reach first
    robot = UpRun(
        ctx,
        name + "/robot",
        ["--kinematic", "--listen", ep_robot, "--duration", "300"],
        profile="robot",
        endpoint=ep_robot,
    )
    obs = robot.observe()
    relay = subprocess.Popen(
        [sys.executable, "-m", "deploy.relay", "--listen", f"127.0.0.1:{pw}", "--target", f"127.0.0.1:{pr}"]
        + ["--delay-ms", "50", "--delay-fraction", "0.2", "--extra-delay-ms", "100", "--seed", "0"]
        + ["--control", "stdin"],
        cwd=REPO,
        env=_env(),
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    ctx.relays.append(relay)
    assert relay.stdout is not None and relay.stdin is not None
    relay.stdout.readline()
    ep_ws = f"tcp/127.0.0.1:{pw}"
    ws = UpRun(ctx, name + "/ws", ["--kinematic", "--connect", ep_ws], profile="workstation", endpoint=ep_ws)
    t_wait = time.monotonic() + 180  # the workstation's services start (slowly on a loaded machine)
    while time.monotonic() < t_wait and robot.popen.poll() is None:
        t = obs.truth
        if "planner" in obs.health and t is not None and float(np.hypot(t.lin_vel[0], t.lin_vel[1])) > 0.05:
            break
        time.sleep(0.05)
    t_go = time.monotonic()
    speeds: list[tuple[float, float]] = []
    reached_wall = None
    pending = list(cut_at)
    cut_end = cut_at[-1] + cut_s + 0.2
    while time.monotonic() - t_go < 45.0 and robot.popen.poll() is None:
        now = time.monotonic() - t_go
        if pending and now >= pending[0]:
            pending.pop(0)
            relay.stdin.write(f"cut {cut_s:g}\n")
            relay.stdin.flush()
        t = obs.truth
        if t is not None:
            speeds.append((now, float(np.hypot(t.lin_vel[0], t.lin_vel[1]))))
            if reached_wall is None and obs.min_goal_distance < 0.25:
                reached_wall = time.monotonic()
        if reached_wall is not None and time.monotonic() - reached_wall > 2.0 and not pending and now > cut_end:
            break
        time.sleep(0.02)
    cuts = [(a, cut_s) for a in cut_at]
    with obs.lock:
        pdet = json.loads(obs.health["perception"].detail_json) if "perception" in obs.health else {}
    for u in (ws, robot):
        u.popen.send_signal(signal.SIGINT)
    sw = ws.finish(timeout_s=60)
    s = robot.finish(timeout_s=120)
    relay.send_signal(signal.SIGTERM)
    rstats_txt, _ = relay.communicate(timeout=20)
    rstats_txt = "\n".join(ln for ln in rstats_txt.splitlines() if ln.startswith("{"))
    rstats = json.loads(rstats_txt.strip().splitlines()[-1]) if rstats_txt.strip() else {}
    o = robot_outcome(robot, s)
    # odometry drift against the sim's truth, from the robot's recording
    drift = float("nan")
    try:
        tt, tp, od = [], [], []
        for tname, m in read_run(ctx.out / name / "robot" / "run.mcap", {"sim/truth", "perception/odometry"}):
            if tname == "sim/truth":
                tt.append(m.header.stamp_ns)
                tp.append((m.position[0], m.position[1]))
            else:
                od.append((m.header.stamp_ns, m.x, m.y))
        if tt and od:
            ta, pa = np.asarray(tt), np.asarray(tp)
            idx = np.clip(np.searchsorted(ta, [s_ for s_, _, _ in od]), 0, len(ta) - 1)
            drift = float(np.max(np.hypot(pa[idx, 0] - [x for _, x, _ in od], pa[idx, 1] - [y for _, _, y in od])))
    except Exception as exc:  # reported in the row
        o["drift_error"] = f"{type(exc).__name__}: {exc}"
    stop_in_cut: list[float | None] = []
    stop_after: list[float | None] = []  # how fast each cut was noticed: the sim's truth at rest after its start
    moving_at: list[bool] = []
    for at, dur in cuts:
        late = [v for t, v in speeds if at + 0.6 <= t <= at + dur]
        stop_in_cut.append(round(max(late), 3) if late else None)
        moving_at.append(any(v >= 0.05 for t, v in speeds if at - 0.3 <= t <= at))
        rest = [t for t, v in speeds if at <= t <= at + dur and v < 0.05]
        stop_after.append(round(rest[0] - at, 3) if rest else None)
    degraded = int(pdet.get("degraded_frames", 0))
    r = Row(
        name,
        "robot profile <- relay (50 ms each way, 20 % of chunks +100 ms, 2 s cuts "
        + ", ".join(f"{a:g} s" for a in cut_at)
        + " after the robot first moved) <- workstation (real time, kinematic)",
    )
    known = [x for x in stop_after if x is not None]
    r.noticed_s = max(known) if len(known) == len(cuts) else None
    r.exit_code = s["_exit_code"]
    r.up_said = ("robot: " + (robot.said() or "(nothing)") + " | workstation: " + (ws.said() or "(nothing)"))[:300]
    r.robot = describe_robot(o) + f"; odometry drift {drift:.2f} m, {degraded} degraded frames"
    r.robot += "; speed from 0.6 s into each cut: " + ", ".join("-" if v is None else f"{v:.2f}" for v in stop_in_cut)
    rest_s = ", ".join("-" if v is None else f"{v:.2f}" for v in stop_after)
    r.robot += f"; at rest after each cut's start [s]: {rest_s}"
    r.robot += "" if all(moving_at) else f" (moving when cut: {moving_at})"
    r.figures = {
        "robot": o,
        "relay": rstats,
        "odometry_drift_m": drift,
        "perception": pdet,
        "speed_in_cut_mps": stop_in_cut,
        "at_rest_after_cut_s": stop_after,
        "moving_when_cut": moving_at,
        "workstation_exit": sw["_exit_code"],
        "reached_live": reached_wall is not None,
    }
    r.judge(
        [
            (_contacts(o) == 0, f"{_contacts(o)} contact ticks"),
            (_reached(o) or reached_wall is not None, "goal not reached"),
            (not (drift > 0.25) or degraded > 0, f"odometry drifted {drift:.2f} m with 0 degraded frames"),
            (all(v is not None and v < 0.05 for v in stop_in_cut), f"not stopped 0.6 s into a cut: {stop_in_cut} m/s"),
            (all(moving_at), f"a cut landed while the robot was already at rest: {moving_at}"),
            (not s["_left_running"] and not sw["_left_running"], "processes left running"),
        ]
    )
    return r


# ---- the matrix -----------------------------------------------------------------------------


def select(patterns: str) -> list[str]:
    """Row names matching any comma-separated pattern (glob; a plain word matches as a substring)."""
    if not patterns:
        return list(ROWS)
    pats = [p.strip() for p in patterns.split(",") if p.strip()]
    return [n for n in ROWS if any(fnmatch.fnmatch(n, p if any(c in p for c in "*?[") else f"*{p}*") for p in pats)]


def run_rows(names: list[str], ctx: Ctx) -> list[Row]:
    from deploy.progress import Progress

    with Progress(total=len(names), label="experiment faults") as bar:
        return _run_rows(names, ctx, bar)


def _run_rows(names: list[str], ctx: Ctx, bar: Any) -> list[Row]:
    rows = []
    for i, n in enumerate(names):
        bar.write(f"[faults] [{i + 1}/{len(names)}] {n} ...")
        t0 = time.monotonic()
        try:
            r = ROWS[n](ctx)
        except Exception as exc:  # the experiment's own failure: the row says so, the matrix goes on
            r = Row(n, "(the row could not run)")
            r.verdict, r.missed = "error", [f"{type(exc).__name__}: {exc}"]
        for run in ctx.runs:  # a row that failed half-way leaves no stack behind
            if run.popen.poll() is None:
                run.finish(timeout_s=0.1)
        for h in ctx.relays:
            if h.poll() is None:
                h.terminate()
                h.wait(timeout=10)
        ctx.runs.clear()
        ctx.relays.clear()
        r.wall_s = round(time.monotonic() - t0, 1)
        bar.write(
            f"[faults]     {r.verdict} in {r.wall_s:.0f} s: {r.robot}"
            + (f"; missed: {'; '.join(r.missed)}" if r.missed else "")
        )
        bar.advance(note=f"{n}: {r.verdict}")
        rows.append(r)
    return rows


def _cell(x: Any) -> str:
    """One table cell: no pipes, no newlines, file paths as their last part."""
    return _PATH.sub(r"\1", str(x)).replace("|", "/").replace("\n", " ")


def table(rows: list[Row]) -> str:
    """The matrix as a Markdown table (stdout and docs/reliability.md)."""
    out = [
        "| row | what was done | what the robot did | noticed [s] | what `tandem up` said | exit | verdict |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        noticed = "-" if r.noticed_s is None else f"{r.noticed_s:.2f}"
        verdict = r.verdict + (": " + "; ".join(r.missed) if r.missed else "")
        out.append(
            f"| {r.row} | {_cell(r.did)} | {_cell(r.robot)} | {noticed} | {_cell(r.up_said)} | "
            f"{'-' if r.exit_code is None else r.exit_code} | {_cell(verdict)} |"
        )
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="tandem experiment faults", description=__doc__.split("\n\n")[0])
    p.add_argument("--rows", default="", help="comma-separated patterns of row names (default: all)")
    p.add_argument("--list", action="store_true", help="list the rows and exit")
    p.add_argument("--json", action="store_true", help="one JSON object on stdout")
    p.add_argument("--port-base", type=int, default=0, help="router/relay ports from here up (default: free ports)")
    p.add_argument("--out", default="", help="where the rows' run dirs go (default: a temporary directory)")
    p.add_argument("--table-from", default="", metavar="JSON", help="print the table of a saved --json result")
    a = p.parse_args(argv)
    if a.list:
        print("\n".join(ROWS))
        return 0
    if a.table_from:
        saved = json.loads(Path(a.table_from).read_text())
        print(table([Row(**d) for d in saved["rows"]]))
        return 0
    names = select(a.rows)
    if not names:
        print(f"tandem experiment faults: no row matches {a.rows!r} (see --list)", file=sys.stderr)
        return 2
    out = Path(a.out) if a.out else Path(tempfile.mkdtemp(prefix="tandem-faults-"))
    out.mkdir(parents=True, exist_ok=True)
    progress(f"{len(names)} rows, run dirs in {out}")
    t0 = time.monotonic()
    rows = run_rows(names, Ctx(out, a.port_base))
    ran = [r for r in rows if r.verdict != "n/a"]
    result = {
        "rows": [asdict(r) for r in rows],
        "passed": sum(r.verdict == "pass" for r in rows),
        "failed": sum(r.verdict in ("FAIL", "error") for r in rows),
        "not_available": sum(r.verdict == "n/a" for r in rows),
        "wall_s": round(time.monotonic() - t0, 1),
        "features": {"keys": feature_keys()},
        "run_dirs": str(out),
    }
    if a.json:
        print(json.dumps(result, default=str))
    else:
        print(table(rows))
        print(
            f"\n{result['passed']} passed, {result['failed']} failed, {result['not_available']} not available, "
            f"in {result['wall_s']:.0f} s"
        )
        for r in rows:
            if r.verdict in ("FAIL", "error"):
                what = "failed" if r.verdict == "FAIL" else "could not run"
                print(f"row {r.row} {what}: {'; '.join(r.missed) or 'see its run dir'} (run dirs in {out})")
    return 0 if all(r.verdict == "pass" for r in ran) else 1


if __name__ == "__main__":
    sys.exit(main())
