"""``tandem up``: start the router and the services of a stack as processes, watch them.

One status line per service from its health (rate, compute p99, misses, bad messages);
stops them all cleanly on Ctrl-C or when the clock master ends the run (``--duration``
seconds of stack time, or the scenario's end). Every failure is named in the summary's
``failures`` and on stderr, and ``tandem up`` then exits non-zero: the router dying, a
service dying (with its last log lines) unless its ``restart = "on-failure"`` applies, a
service exiting 0 before the run's end without being told to, a stop from a sender that may
not send it, a fall. When ``tandem up`` dies its guard stops the children (``deploy/guard.py``);
the outcome comes from the sim bridge's own file (``deploy/supervise.py``).
"""

from __future__ import annotations

import importlib.util
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .bus import BusError, BusOptions, BusPlan, plan_bus
from .guard import pdeathsig_preexec
from .pinning import PinPlan, allowed_cpus, plan_pinning, set_affinity
from .pinning import applied as pinning_applied
from .rt_budget import FifoPlan, plan_fifo, rt_bandwidth
from .stack import ServiceSpec, Stack
from .supervise import (
    FORGED_AFTER_S,
    MISSION_STOP_MODULES,
    GuardLink,
    StopObserver,
    apply_sim_outcome,
    restart_refusal,
)
from .wakeup import WakeupRequest, hold_wakeup_latency
from .zenoh_threads import ENV as ZENOH_RUNTIME_ENV
from .zenoh_threads import zenoh_runtime_env

if TYPE_CHECKING:
    import zenoh

    import shared_msgs

__all__ = ["Launcher", "LaunchOptions", "HealthBoard", "port_free", "REPO_ROOT"]

REPO_ROOT = Path(__file__).resolve().parent.parent
# after the clock master's exit, how long its stop clock may still be on its way to the launcher's session
MASTER_STOP_WAIT_S = 1.0


def port_free(host: str, port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((host, port))
        except OSError:
            return False
    return True


def _endpoint_host_port(ep: str) -> tuple[str, int]:
    body = ep.split("/", 1)[1]
    host, _, port = body.rpartition(":")
    return host.strip("[]") or "0.0.0.0", int(port)


@dataclass
class LaunchOptions:
    profile: str = "sim"
    duration_s: float = 0.0  # 0: until the master ends the run or Ctrl-C
    realtime: bool = False
    kinematic: bool = False
    robot: str = "go2"
    listen: str = "tcp/127.0.0.1:7447"  # router endpoint (sim, robot)
    connect: str = ""  # workstation: the robot's router endpoint
    run_dir: Path = field(default_factory=lambda: REPO_ROOT / "runs" / time.strftime("%Y%m%d-%H%M%S"))
    placeholders: dict = field(default_factory=dict)
    goal: tuple | None = None  # for the progress line
    quiet: bool = False
    zenoh_mode: str = "client"  # services' Zenoh mode: client (all through the router) | peer (direct links)
    priorities: str = "auto"  # auto (wall-clock runs only) | on | off: the stack file's SCHED_FIFO priorities / nice
    cpu_latency: str = "auto"  # auto (with the priorities) | off: CPU wake-up latency held at 0 us (deploy/wakeup.py)
    zenoh_threads: str = "one"  # one | zenoh: Zenoh's threads in each service (deploy/zenoh_threads.py)
    pinning: str = "auto"  # auto | exclusive | off: the stack file's cpu = N (deploy/pinning.py)
    status_period_s: float = 1.0  # the progress line
    progress: bool = True  # the run's progress (stack time / duration, ETA); off when a HUD owns the terminal
    table_period_s: float = 10.0  # the per-service health table (also at once when a service's state changes)
    stop_timeout_s: float = 90.0
    bus: BusOptions = field(default_factory=BusOptions)  # TLS / ACL / --insecure / --zenoh-config (deploy.bus)
    early_exit_grace_s: float = 5.0  # an exit 0 is the run's end only if the clock master ends within this [s]
    router_lost_stop_s: float = 10.0  # after the router died: services get this long to stop before SIGKILL [s]
    options: frozenset[str] = frozenset()  # the stack's optional services turned on (deploy.stack.OPTIONS)


class HealthBoard:
    """Latest health of each service, from ``health/*`` over Zenoh."""

    def __init__(self) -> None:
        self.latest: dict = {}
        self.alive: dict[str, bool] = {}
        self.vanished: list[str] = []
        self._truth: shared_msgs.SimTruth | None = None
        self._truth_sub: Any = None  # a one-sample Zenoh ring of the truth's rate copies: no Python per message
        self._lock = threading.Lock()

    @property
    def truth(self) -> shared_msgs.SimTruth | None:
        """The newest sim/truth received (decoded when asked: the progress line, a few times a second)."""
        import zenoh

        import shared_msgs

        sub = self._truth_sub
        try:
            smp = sub.try_recv() if sub is not None else None
        except zenoh.ZError:  # the session closed at the end of the run: the last one seen
            smp = self._truth_sub = None
        if smp is not None:
            from services.runtime.io import unpack_batch

            try:  # a rate copy: every truth since the 10 Hz rate's previous release, the newest last
                batch = unpack_batch(smp.payload.to_bytes())
                if batch:
                    self._truth = shared_msgs.decode(batch[-1], shared_msgs.SimTruth)
            except shared_msgs.DecodeError:
                pass
        return self._truth

    @truth.setter
    def truth(self, value: shared_msgs.SimTruth | None) -> None:
        self._truth = value

    def attach(self, session: zenoh.Session, robot: str) -> list[zenoh.Subscriber[None]]:
        import zenoh

        import shared_msgs
        from shared_msgs import Health, topics

        def on_health(smp: zenoh.Sample) -> None:
            try:
                h = shared_msgs.decode(smp.payload.to_bytes(), Health)
            except shared_msgs.DecodeError:
                return
            with self._lock:
                self.latest[h.service] = h

        def on_alive(smp: zenoh.Sample) -> None:
            svc = str(smp.key_expr).rsplit("/", 1)[-1]
            with self._lock:
                if smp.kind == zenoh.SampleKind.DELETE:
                    if self.alive.get(svc):
                        self.vanished.append(svc)
                    self.alive[svc] = False
                else:
                    self.alive[svc] = True

        # the sim bridge's copy of sim/truth at 10 Hz (the planner's and perception's rate: every truth
        # since their previous release, in one batch at their release) instead of 500 separate ones
        self._truth_sub = session.declare_subscriber(
            topics.key(robot, topics.rate_copy(topics.SIM_TRUTH, Fraction(10))), zenoh.handlers.RingChannel(1)
        )
        return [
            self._truth_sub,
            session.declare_subscriber(f"{topics.PREFIX}/{robot}/health/*", on_health),
            session.liveliness().declare_subscriber(topics.liveliness_key(robot, "*"), on_alive, history=True),
        ]

    def signature(self) -> tuple:
        """What makes the table worth showing at once: states, liveness, misses, bad messages."""
        with self._lock:
            return tuple(
                (n, h.state, self.alive.get(n, True), h.deadline_misses, h.bad_messages)
                for n, h in sorted(self.latest.items())
            )

    def overruns(self, seen: dict[str, int]) -> list[str]:
        """A warning per service whose ``late`` count (health detail) grew since ``seen`` (updated)."""
        with self._lock:
            items = sorted(self.latest.items())
        out = []
        for name, h in items:
            try:
                d = json.loads(h.detail_json)
                late, worst = int(d.get("late", 0)), float(d.get("late_max_ms", 0.0))
            except (ValueError, TypeError, AttributeError):
                continue
            before = seen.get(name, 0)
            if late > before:
                seen[name] = late
                out.append(
                    f"{name} overran its deadline: {late - before} late releases since the last report "
                    f"({late} in all, worst {worst:.2f} ms late; {h.deadline_misses} misses)"
                )
        return out

    def rows(self) -> list[str]:
        with self._lock:
            items = sorted(self.latest.items())
            alive = dict(self.alive)
        out = []
        for name, h in items:
            st = h.state if alive.get(name, True) else "GONE"
            out.append(
                f"{name:<12} {st:<9} t={h.stack_time_ns / 1e9:7.2f}s rate {h.rate_hz:6.1f}/{h.rate_hz_target:<5g}Hz "
                f"p99 {h.compute_ms_p99:7.2f} ms  misses {h.deadline_misses:<4d} bad {h.bad_messages:<5d}" + _alert(h)
            )
        return out

    def progress(self, goal: tuple[float, float, float] | None = None, time_limit: float = 0.0) -> str:
        t = self.truth
        if t is None:
            return ""
        pos: Any = t.position  # (3,) [m]
        s = f"t = {t.header.stamp_ns / 1e9:6.1f} s" + (f" / {time_limit:g} s" if time_limit else "")
        s += f"  pose ({pos[0]:.2f}, {pos[1]:.2f}, {t.yaw:+.2f})"
        if goal is not None:
            s += f"  to goal {((pos[0] - goal[0]) ** 2 + (pos[1] - goal[1]) ** 2) ** 0.5:5.2f} m"
        s += f"  nearest obstacle {t.min_obstacle_distance:4.2f} m"
        if t.obstacle_contacts_total:
            s += f"  CONTACT ticks {t.obstacle_contacts_total}"
        if t.fell:
            s += "  FELL"
        return s

    def stack_time_s(self) -> float:
        with self._lock:
            return max((h.stack_time_ns for h in self.latest.values()), default=0) / 1e9


def _alert(h: shared_msgs.Health) -> str:
    """A service's ``alert`` (a string in its health detail, "" = none) as a status suffix."""
    try:
        a = json.loads(h.detail_json).get("alert", "")
    except (ValueError, AttributeError):
        return ""
    return f"  ! {a}" if isinstance(a, str) and a else ""


@dataclass
class _Proc:
    spec: ServiceSpec
    argv: list[str]
    popen: subprocess.Popen | None = None
    log_path: Path | None = None
    restarts: int = 0
    exit_code: int | None = None
    exited_at: float | None = None  # time.monotonic() when its exit was seen
    restart_at: float | None = None  # a restart is due at this time.monotonic()


def _runnable(module: str) -> bool:
    """``python -m module`` would run: a module file, or a package with __main__."""
    try:
        spec = importlib.util.find_spec(module)
        if spec is None:
            return False
        if spec.submodule_search_locations is None:
            return True
        return importlib.util.find_spec(module + ".__main__") is not None
    except (ModuleNotFoundError, ValueError):
        return False


def _tail(path: Path | None, n: int = 15) -> str:
    if path is None or not path.exists():
        return "(no log)"
    lines = path.read_text(errors="replace").splitlines()
    return "\n".join("    " + ln for ln in lines[-n:])


class Launcher:
    """Runs one stack. ``run()`` returns the exit code of ``tandem up``."""

    def __init__(self, stack: Stack, opts: LaunchOptions, on_status: Callable[[list[str]], None] | None = None) -> None:
        self.stack = stack
        self.opts = opts
        self.on_status = on_status
        self.router: subprocess.Popen | None = None
        self.procs: list[_Proc] = []
        self.board = HealthBoard()
        self._stop = threading.Event()
        self.skipped: list[str] = []
        self.failures: list[str] = []
        self.master_exit: int | None = None
        self.sched_applied: dict[str, str] = {}
        self.wakeup: WakeupRequest | None = None  # the PM QoS request held for a wall-clock run
        # what the services get of Zenoh's threads (deploy/zenoh_threads.py): the ZENOH_RUNTIME value or None, what
        # was done (the run's summary)
        self._zenoh_runtime, self.zenoh_threads_note = zenoh_runtime_env(opts.zenoh_threads, os.environ)
        self.fifo: FifoPlan | None = None  # who gets SCHED_FIFO in a wall-clock run (deploy/rt_budget.py)
        self.bus = BusPlan(endpoint=self._endpoint())
        self.guard: GuardLink | None = None
        self.stops: StopObserver | None = None
        self.notes: list[str] = []  # what the summary should say besides failures
        self.restart_log: list[dict[str, Any]] = []
        self._pending_exit0: dict[str, float] = {}  # service -> when its early exit 0 was seen
        self._first_stop_seen: float | None = None
        self._router_lost = False
        self._run_progress: Any = None  # deploy.run_progress.RunProgress, made at the first status
        self.pins = PinPlan()  # CPU pinning of this run (wall-clock runs, deploy/pinning.py)
        self.affinity: dict[str, list[int] | None] = {}  # the cores read back after the start
        self._late_seen: dict[str, int] = {}  # service -> its late count at the last warning

    def log(self, msg: str) -> None:
        if not self.opts.quiet:
            self._say(f"[tandem] {msg}")

    def _say(self, line: str) -> None:
        """A line on stderr; above the run's progress bar while one shows."""
        if self._run_progress is not None:
            self._run_progress.write(line)
        else:
            print(line, file=sys.stderr, flush=True)

    # ---- start ----------------------------------------------------------------------------

    def _endpoint(self) -> str:
        return self.opts.connect if self.opts.profile == "workstation" else self.opts.listen

    def _start_router(self) -> None:
        host, port = _endpoint_host_port(self.opts.listen)
        if not self.opts.bus.router_zenoh_config and not port_free(host if host != "0.0.0.0" else "", port):
            raise RuntimeError(
                f"router endpoint {self.opts.listen} is in use (another stack running? "
                f"stop it or pick another with --port)"
            )
        log = open(self.opts.run_dir / "logs" / "router.log", "w")
        self.router = subprocess.Popen(
            [sys.executable, "-m", "services.runtime.router", *self.bus.router_args],
            stdout=subprocess.PIPE,
            stderr=log,
            text=True,
            cwd=REPO_ROOT,
            env=self._env(router=True),
            preexec_fn=self._pinned(
                self._sched_fn(self._prio("router", self.stack.router_priority), self._nice("router", 0)), "router"
            ),
        )
        self._note_sched(
            "router", self.router.pid, self._prio("router", self.stack.router_priority), self._nice("router", 0)
        )
        if self.guard is not None:
            self.guard.child(self.router.pid, "router", router=True)
        t_end = time.monotonic() + 20
        assert self.router.stdout is not None
        while time.monotonic() < t_end:
            line = self.router.stdout.readline()
            if "ROUTER READY" in line:
                self.log(f"router up on {self.opts.listen}")
                return
            if self.router.poll() is not None:
                break
        raise RuntimeError(
            f"router did not start on {self.opts.listen}:\n{_tail(self.opts.run_dir / 'logs' / 'router.log')}"
        )

    def _env(self, router: bool = False) -> dict:
        """The children's environment; the services get ``--zenoh-threads``, the router Zenoh's defaults
        (deploy/zenoh_threads.py says why); a ``ZENOH_RUNTIME`` already set goes to every process."""
        env = dict(os.environ)
        env["PYTHONPATH"] = str(REPO_ROOT) + os.pathsep + env.get("PYTHONPATH", "")
        env.setdefault("PYTHONUNBUFFERED", "1")
        if not router and self._zenoh_runtime is not None:
            env[ZENOH_RUNTIME_ENV] = self._zenoh_runtime
        return env

    def _argv(self, spec: ServiceSpec, lockstep_names: list[str]) -> list[str]:
        ph = {
            "robot": self.opts.robot,
            "run_dir": str(self.opts.run_dir),
            "planner_profile": "tandem",
            "device": "/dev/input/js0",
            "joystick_map": "",
            **self.opts.placeholders,
        }
        try:
            args = [x for x in (a.format(**ph) for a in spec.args) if x]
        except KeyError as exc:
            raise RuntimeError(f"service {spec.name}: placeholder {exc} has no value") from None
        argv = [sys.executable, "-m", spec.module, *args, *self.bus.args_for(spec.host), "--robot", self.opts.robot]
        if self.opts.zenoh_mode != "client":
            argv += ["--zenoh-mode", self.opts.zenoh_mode]
        if self.opts.profile != "sim":
            argv += ["--clock", self._split_clock()]
        elif self.opts.realtime:
            argv += ["--realtime"]
        if spec.clock_master and self.opts.profile == "sim":
            argv += ["--expect", ",".join(n for n in lockstep_names if n != spec.name)]
        if spec.clock_master and self.opts.duration_s > 0:  # the sim's clock ends the run in every profile
            argv += ["--duration", repr(self.opts.duration_s)]
        return argv

    def _split_clock(self) -> str:
        """The robot / workstation profiles' clock: the sim's stack clock, followed in real time
        on both sides of the LAN, when the stack has a clock master (the sim bridge); the wall
        clock (the hardware's stack clock) otherwise. See docs/design.md, "Time and lockstep"."""
        return "follow" if any(s.clock_master for s in self.stack.services) else "wall"

    def _spawn(self, p: _Proc) -> None:
        p.log_path = self.opts.run_dir / "logs" / f"{p.spec.name}.log"
        f = open(p.log_path, "a")
        p.popen = subprocess.Popen(
            p.argv,
            stdout=f,
            stderr=subprocess.STDOUT,
            cwd=REPO_ROOT,
            env=self._env(),
            start_new_session=True,
            preexec_fn=self._pinned(
                self._child_preexec(self._prio(p.spec.name, p.spec.priority), self._nice(p.spec.name, p.spec.nice)),
                p.spec.name,
            ),
        )
        self._note_sched(
            p.spec.name, p.popen.pid, self._prio(p.spec.name, p.spec.priority), self._nice(p.spec.name, p.spec.nice)
        )
        if self.guard is not None:
            self.guard.child(p.popen.pid, p.spec.name)
        p.exit_code = None
        p.exited_at = None
        p.restart_at = None

    def _child_preexec(self, priority: int, nice: int) -> Callable[[], None]:
        """A service's preexec_fn: its scheduling, and SIGTERM when ``tandem up`` dies."""
        sched = self._sched_fn(priority, nice)
        death = pdeathsig_preexec()

        def apply() -> None:
            death()
            if sched is not None:
                sched()

        return apply

    # ---- scheduling -----------------------------------------------------------------------

    def _pinned(self, preexec: Callable[[], None] | None, name: str) -> Callable[[], None] | None:
        """``preexec`` followed by this run's CPU affinity for ``name`` (deploy/pinning.py)."""
        cpus = self.pins.cpus_for(name)
        if cpus is None:
            return preexec

        def apply() -> None:
            if preexec is not None:
                preexec()
            set_affinity(cpus)

        return apply

    def priorities_on(self) -> bool:
        """Whether the stack file's priorities apply: wall-clock pacing only, unless forced."""
        if self.opts.priorities in ("on", "off"):
            return self.opts.priorities == "on"
        return self.opts.realtime or self.opts.profile != "sim"

    def _prio(self, name: str, wanted: int) -> int:
        """The FIFO priority ``name`` gets in this run: the stack file's while the RT budget holds it."""
        return wanted if self.fifo is None else self.fifo.priority(name, wanted)

    def _nice(self, name: str, wanted: int) -> int:
        """The nice ``name`` gets: the stack file's, or its rank's if the RT budget left it at normal scheduling."""
        return wanted if self.fifo is None else self.fifo.nice_for(name, wanted)

    def _sched_wanted(self, priority: int, nice: int) -> bool:
        return self.priorities_on() and (priority > 0 or nice != 0) and hasattr(os, "sched_setscheduler")

    def _sched_fn(self, priority: int, nice: int) -> Callable[[], None] | None:
        """A preexec_fn setting SCHED_FIFO (or nice) in the child, so every thread it starts inherits it."""
        if not self._sched_wanted(priority, nice):
            return None

        def apply() -> None:  # runs in the child between fork and exec: no logging here
            try:
                if priority > 0:
                    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
                elif nice:
                    os.nice(nice)
            except OSError:
                pass  # not permitted: the parent notices and says so

        return apply

    def _note_sched(self, name: str, pid: int, priority: int, nice: int) -> None:
        if not self._sched_wanted(priority, nice):
            return
        try:
            got_fifo = os.sched_getscheduler(pid) == os.SCHED_FIFO
            got_nice = os.getpriority(os.PRIO_PROCESS, pid)
        except OSError:  # already gone
            return
        if priority > 0:
            self.sched_applied[name] = f"FIFO {priority}" if got_fifo else "normal (SCHED_FIFO not permitted)"
        else:
            self.sched_applied[name] = f"nice {got_nice}"

    def pinning_summary(self) -> str:
        """The cores each started process got (read back from the kernel, kept for the run's summary)."""
        got = [("router", self.router.pid)] if self.router is not None else []
        got += [(p.spec.name, p.popen.pid) for p in self.procs if p.popen is not None]
        self.affinity = {n: pinning_applied(pid) for n, pid in got}
        return "CPU affinity: " + ", ".join(f"{n} {cpus}" for n, cpus in self.affinity.items())

    def pinning_record(self) -> dict[str, Any]:
        """The run's CPU pinning for its summary: the plan as said, and the cores read back ({}: none pinned)."""
        return {"plan": self.pins.message, "applied": dict(self.affinity)}

    def sched_summary(self) -> str:
        if not self.sched_applied:
            return ""
        denied = [n for n, v in self.sched_applied.items() if "not permitted" in v]
        s = "scheduling: " + ", ".join(f"{n} {v}" for n, v in self.sched_applied.items() if n not in denied)
        if denied:
            s += (
                f"; SCHED_FIFO not permitted for {', '.join(denied)} (needs root, CAP_SYS_NICE or an rtprio "
                f"limit): expect deadline misses under load"
            )
        return s

    # ---- run ------------------------------------------------------------------------------

    def run(self) -> int:
        import zenoh

        (self.opts.run_dir / "logs").mkdir(parents=True, exist_ok=True)
        specs = self.stack.for_profile(self.opts.profile, self.opts.kinematic, self.opts.options)
        runnable = []
        for s in specs:
            if not _runnable(s.module):
                self.skipped.append(s.name)
                self.log(f"service {s.name} ({s.module}) is not available in this build: skipped")
            else:
                runnable.append(s)
        if not runnable:
            self.log("no service to run")
            return 2
        if self.opts.profile == "sim" and not any(s.clock_master for s in runnable):
            self.log("this stack has no clock master: nothing would advance the stack clock")
            return 2
        lockstep_names = [s.name for s in runnable if s.lockstep]
        if self.priorities_on():
            self.pins = plan_pinning(runnable, allowed_cpus(), self.opts.pinning)
            if self.pins.message:
                self.log(self.pins.message)
                self.notes.append(self.pins.message)
            wanted = self.stack.realtime_needs(runnable, self.opts.kinematic)
            self.fifo = plan_fifo(wanted, len(allowed_cpus()), rt_bandwidth())
            if self.fifo.message:
                self.log(self.fifo.message)
                self.notes.append(self.fifo.message)
            if self.opts.cpu_latency == "auto":
                self.wakeup = hold_wakeup_latency(0)
                self.log(self.wakeup.message)
                if not self.wakeup.held:
                    self.notes.append(self.wakeup.message)
        try:
            self.bus = self._plan_bus(runnable)
        except BusError as exc:  # said even with --quiet: the run is refused
            print(f"[tandem] error: {exc}", file=sys.stderr, flush=True)
            self._release_wakeup()
            return 2
        self._start_guard(runnable)
        self._own_priority()
        try:
            if self.opts.profile in ("sim", "robot"):
                self._start_router()
            session = zenoh.open(self._monitor_config())
        except (RuntimeError, zenoh.ZError) as exc:
            self.log(f"error: {exc}")
            self._shutdown()
            self._close_guard()
            self._release_wakeup()
            return 2
        decls = self.board.attach(session, self.opts.robot)
        if self.stops is not None:
            decls += self.stops.attach(session)
        # followers first, the clock master last (it waits for the others' joins anyway)
        ordered = sorted(runnable, key=lambda s: s.clock_master)
        for s in ordered:
            p = _Proc(s, self._argv(s, lockstep_names))
            self.procs.append(p)
            self._spawn(p)
            self.log(f"started {s.name}: {' '.join(p.argv[1:])}")
        if self.sched_applied:
            self.log(self.sched_summary())
        if self.pins.active:
            self.log(self.pinning_summary())
        old_int = signal.signal(signal.SIGINT, lambda *_: self._stop.set())
        old_term = signal.signal(signal.SIGTERM, lambda *_: self._stop.set())
        code = 0
        try:
            code = self._watch()
        finally:
            # the handlers stay until every child is stopped: a Ctrl-C or SIGTERM during the
            # shutdown (a second one, or the run's end and an operator's at once) must not
            # interrupt it with a traceback and leave children running; the shutdown is bounded
            # by stop_timeout_s anyway
            try:
                for d in decls:
                    try:
                        d.undeclare()
                    except Exception:
                        pass
                if self._run_progress is not None:
                    self._run_progress.close()
                self._shutdown()
                self._close_guard()
                self._release_wakeup()
                session.close()
            finally:
                signal.signal(signal.SIGINT, old_int)
                signal.signal(signal.SIGTERM, old_term)
        return code

    def _plan_bus(self, runnable: list[ServiceSpec]) -> BusPlan:
        o = self.opts
        roles = sorted({s.host for s in runnable})
        plan = plan_bus(
            self.stack, o.profile, o.listen, o.connect, o.robot, o.run_dir / "zenoh", o.bus, roles, o.zenoh_mode
        )
        for w in plan.warnings:
            self.log(f"warning: {w}")
        if plan.secure:
            self.log(f"bus: mutual TLS and the stack's access-control list ({plan.endpoint})")
        return plan

    def _monitor_config(self) -> zenoh.Config:
        return self.bus.monitor_config(self.opts.robot)

    def _watch(self) -> int:
        next_status = time.monotonic() + self.opts.status_period_s
        next_table, last_sig = 0.0, None
        reported_gone: set[str] = set()
        gone_since: dict[str, float] = {}
        while not self._stop.is_set():
            time.sleep(0.1)
            verdict = self._supervise()
            if verdict is not None:
                return verdict
            for svc in list(self.board.vanished):
                if svc in reported_gone:
                    continue
                # a token vanishing as its process exits is an ordinary end (or a death, reported
                # with its exit code above); say it only for a live process or one on another host
                seen = gone_since.setdefault(svc, time.monotonic())
                mine = next((p for p in self.procs if p.spec.name == svc), None)
                if mine is not None and mine.popen is not None and mine.popen.poll() is not None:
                    reported_gone.add(svc)
                elif time.monotonic() - seen > 1.0:
                    reported_gone.add(svc)
                    self.log(f"liveliness of {svc} vanished" + (" while its process still runs" if mine else ""))
            if time.monotonic() >= next_status:
                now = time.monotonic()
                next_status = now + self.opts.status_period_s
                sig = self.board.signature()
                rows = []
                if now >= next_table or sig != last_sig:
                    rows = self.board.rows()
                    next_table, last_sig = now + self.opts.table_period_s, sig
                for w in self.board.overruns(self._late_seen):
                    self.log(f"warning: {w}")
                prog = self.board.progress(self.opts.goal, self.opts.duration_s)
                if self.on_status:
                    self.on_status([prog] + rows if prog else rows)
                elif not self.opts.quiet:
                    self._show_status(prog, rows)
        self.log("stopping (Ctrl-C)")
        return 0

    def _show_status(self, prog: str, rows: list[str]) -> None:
        """The run's progress (a bar with ETA on a terminal, plain lines when piped) and the table."""
        from .run_progress import RunProgress

        if self._run_progress is None:
            self._run_progress = RunProgress(self.opts.duration_s, enabled=self.opts.progress)
        self._run_progress.show(self.board, prog, ["[tandem] " + r for r in rows])

    def _shutdown(self) -> None:
        for p in self.procs:  # a restart still due is not made: the run is over
            p.restart_at = None
        live = [(p, p.popen) for p in self.procs if p.popen is not None and p.popen.poll() is None]
        for p in self.procs:  # exited since the last look (poll() above reaped it): its code, judged as at stop
            if p.popen is not None and p.exit_code is None and p.popen.returncode is not None:
                p.exit_code = p.popen.returncode
                if p.exit_code not in (0, -signal.SIGTERM):
                    self._fail(f"{p.spec.name}: exit code {p.exit_code} at stop")
        for _, popen in live:
            try:
                os.killpg(popen.pid, signal.SIGTERM)
            except ProcessLookupError:
                pass
        # without a router nothing can end cleanly (the clock master's stop cannot reach anyone)
        stop_s = self.opts.router_lost_stop_s if self._router_lost else self.opts.stop_timeout_s
        t_end = time.monotonic() + stop_s
        for p, popen in live:
            try:
                rc = popen.wait(timeout=max(0.1, t_end - time.monotonic()))
            except subprocess.TimeoutExpired:
                self._fail(f"{p.spec.name}: did not stop in {stop_s:g} s at the end: killed")
                os.killpg(popen.pid, signal.SIGKILL)
                popen.wait()
                p.exit_code = -signal.SIGKILL
                continue
            p.exit_code = rc
            if rc not in (0, -signal.SIGTERM):
                self._fail(f"{p.spec.name}: exit code {rc} at stop")
                self.log(f"{p.spec.name} exited with {rc} at stop; last log lines:\n{_tail(p.log_path)}")
        if self.router is not None and self.router.poll() is None:
            self.router.send_signal(signal.SIGTERM)
            try:
                self.router.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.router.kill()
        self.router = None

    def exit_codes(self) -> dict[str, int | None]:
        return {p.spec.name: p.exit_code for p in self.procs}

    # ---- supervision: what counts as a failure ---------------------------------------------

    def _fail(self, what: str) -> None:
        """A failure: into the summary's ``failures`` and on stderr (even with --quiet)."""
        self.failures.append(what)
        self._say(f"[tandem] FAILURE: {what}")

    def _start_guard(self, runnable: list[ServiceSpec]) -> None:
        self.guard = GuardLink(REPO_ROOT, self._env(), self.opts.run_dir / "logs" / "guard.log")
        master = next((s.name for s in self.stack.services if s.clock_master), None)
        mission = {s.name for s in self.stack.services if s.module in MISSION_STOP_MODULES}
        self.stops = StopObserver(self.opts.robot, master, mission)
        lockstep = self.opts.profile == "sim" and not self.opts.realtime
        for s in runnable:
            why = restart_refusal(s, lockstep)
            if why:
                self.log(why)
                self.notes.append(why)

    def _own_priority(self) -> None:
        """In wall-clock runs the supervisor must not starve behind the services it watches.

        ``tandem up`` takes SCHED_FIFO just below the router's priority (its work is small: a
        10 Hz loop and the health and stop subscriptions), with SCHED_RESET_ON_FORK so the
        children start from normal scheduling and take their own.
        """
        prio = self._prio("router", self.stack.router_priority) - 1
        if not (self.priorities_on() and prio > 0 and hasattr(os, "SCHED_RESET_ON_FORK")):
            return
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO | os.SCHED_RESET_ON_FORK, os.sched_param(prio))
            self.sched_applied["tandem up"] = f"FIFO {prio}"
        except OSError:
            self.sched_applied["tandem up"] = "normal (SCHED_FIFO not permitted)"

    def _release_wakeup(self) -> None:
        if self.wakeup is not None:
            self.wakeup.release()

    def cpu_latency_summary(self) -> str:
        """What the run held of the CPUs' wake-up latency ("" when it did not ask)."""
        if self.wakeup is None:
            return ""
        return f"held at {self.wakeup.max_us} us" if self.wakeup.granted else self.wakeup.message

    def _close_guard(self) -> None:
        if self.guard is not None:
            self.guard.close()
            self.guard = None

    def _supervise(self) -> int | None:
        """One look at the router, the stops seen and every service; an exit code once the run is over."""
        now = time.monotonic()
        if self.router is not None and (rc := self.router.poll()) is not None:
            how = f"signal {-rc}" if rc < 0 else f"exit code {rc}"
            self._router_lost = True
            self._fail(f"router: died ({how}) during the run")
            self.log(f"router log:\n{_tail(self.opts.run_dir / 'logs' / 'router.log')}")
            return 1
        master_running = any(p.spec.clock_master and p.exit_code is None for p in self.procs)
        if self.stops is not None:
            for s in self.stops.poll(master_running):
                self._fail(f"stop not from its sender: {s.describe()}")
            if self._first_stop_seen is None and any(x.kind == "clock" and not x.verdict for x in self.stops.seen):
                self._first_stop_seen = now
            # a forged stop is reported (a failure: the exit code is non-zero) but does not end the run: the
            # services judge every clock and mission stop themselves, and the robot goes on under its own
        for p in self.procs:
            if p.restart_at is not None and now >= p.restart_at:
                self.log(f"restarting {p.spec.name} (restart {p.restarts} of {p.spec.restart_max})")
                died_at = p.exited_at if p.exited_at is not None else now
                self._keep_recording(p)
                self._spawn(p)
                entry = next(e for e in reversed(self.restart_log) if e["service"] == p.spec.name)
                entry["restarted_after_s"] = round(time.monotonic() - died_at, 3)
                continue
            if p.popen is None or p.exit_code is not None:
                continue
            rc = p.popen.poll()
            if rc is None:
                continue
            p.exit_code, p.exited_at = rc, now
            if p.spec.clock_master and rc == 0:
                return self._master_ended(p, now)
            if rc == 0:
                self._pending_exit0[p.spec.name] = now
                continue
            how = f"signal {-rc}" if rc < 0 else f"exit code {rc}"
            self.log(f"service {p.spec.name} died ({how}); last log lines:\n{_tail(p.log_path)}")
            if self._may_restart(p):
                p.restarts += 1
                delay = p.spec.restart_backoff_s * 2 ** (p.restarts - 1)
                p.restart_at = now + delay
                self.restart_log.append({"service": p.spec.name, "died": how, "restart": p.restarts})
                self.log(f"{p.spec.name} will be restarted in {delay:g} s ({p.restarts} of {p.spec.restart_max})")
                continue
            self._fail(f"{p.spec.name}: died ({how})")
            return 1
        if (
            self.procs
            and not any(q.spec.clock_master for q in self.procs)
            and all(q.exit_code == 0 for q in self.procs)
        ):  # the workstation: every service followed the robot's clock master to its stop
            self.log("every service finished after the clock master's stop")
            return 0
        grace = self._exit0_grace()
        for name, t in list(self._pending_exit0.items()):
            if now - t > grace:
                self._fail(
                    f"{name}: exited (code 0) before the run's end without being told to "
                    f"(the clock master did not end the run within {grace:g} s)"
                )
                return 1
        return None

    def _master_ended(self, p: _Proc, now: float) -> int:
        """The clock master ended the run: services that exited 0 just before it stopped with it."""
        self.master_exit = 0
        self.log(f"{p.spec.name} ended the run")
        if self.stops is not None:  # what is still queued or on its way: the master's stop clock, if it came late
            for s in self.stops.drain_until_master_stop(MASTER_STOP_WAIT_S):
                self._fail(f"stop not from its sender: {s.describe()}")
        for name, t in self._pending_exit0.items():
            # it stopped within the grace before the master's end (its stop clock); the stop clock
            # itself is not required: under load the launcher's own session may be the one that lost it
            if now - t > self._exit0_grace():
                self._fail(f"{name}: exited (code 0) before the run's end without being told to")
        self._pending_exit0.clear()
        return 1 if self.failures else 0

    def _exit0_grace(self) -> float:
        """How long an exit 0 may precede the clock master's end [s]: longer once its stop clock was seen
        (the master still runs its own end of run)."""
        return self.opts.early_exit_grace_s + (FORGED_AFTER_S if self._first_stop_seen is not None else 0.0)

    def _may_restart(self, p: _Proc) -> bool:
        if p.spec.restart != "on-failure" or p.restarts >= p.spec.restart_max:
            return False
        return not restart_refusal(p.spec, self.opts.profile == "sim" and not self.opts.realtime)

    def _keep_recording(self, p: _Proc) -> None:
        """A recorder starts a new file: keep the one its predecessor wrote under another name."""
        if p.spec.module != "services.recorder":
            return
        mcap = self.opts.run_dir / "run.mcap"
        if mcap.exists():
            kept = mcap.with_name(f"run.before-restart-{p.restarts}.mcap")
            mcap.rename(kept)
            self.log(f"kept the recording before the restart as {kept.name}")
            self.notes.append(f"recorder restarted: the recording before restart {p.restarts} is {kept.name}")

    def conclude(self, summary: dict[str, Any], code: int) -> tuple[dict[str, Any], int]:
        """The run summary with the sim's own truth, the stops seen, restarts and every failure; the exit code."""
        out = dict(summary)
        if any(p.spec.clock_master and p.spec.module == "services.sim_bridge" for p in self.procs):
            out, note = apply_sim_outcome(out, self.opts.run_dir)
            if note:
                self.notes.append(note)
            if out.get("fell"):
                self._fail("the robot fell (sim truth)")
        out["stops_seen"] = self.stops.summary() if self.stops is not None else []
        out["restarts"] = self.restart_log
        out["notes"] = self.notes
        for f in summary.get("failures", []):  # e.g. the recorder's own, from its summary or health
            if f not in self.failures:
                self._fail(f)
        out["failures"] = self.failures
        return out, (code or 1) if self.failures else code
