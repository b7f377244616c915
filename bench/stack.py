"""``tandem bench stack``: the whole stack in real time, what each service costs, the hops it makes.

Each run starts ``tandem up --realtime`` (legged, or ``--kinematic``), waits until every service
of the stack releases (in real time the clock waits for nobody), lets it run ``--warmup`` s,
measures ``--duration`` s of wall time, then stops it (SIGINT, its clean stop); and, side by side
in the same run, the **baseline**: the same stack file with
every service's compute replaced by nothing (:mod:`bench.stack_null`: the same inputs,
outputs, rates and clock on the same runtime and router; the bridge repeats a cached state
with no physics), so that ``ratio`` shows what is the work and what is transport and runtime.

Per service (from the process, ``psutil``; counters from its last health):

* ``cpu_cores``: user + system CPU time over the measured window / its wall time;
  ``cpu_main_cores`` the release loop's thread, ``cpu_other_cores`` every other thread (Zenoh's,
  health, the join);
* ``misses_in_window`` and ``late_in_window`` (finished after the deadline; from the health
  messages at the window's ends, 1 s apart), ``misses`` over the whole run (start-up included),
  ``late_max_ms``,
  release jitter p50/p99 (last 2000 releases) and max (whole run), compute p50/p99 (last 2000).

End to end:

* ``hop_at_bridge`` (the headline): the bridge's state of tick k out -> the command stamped k
  back in, measured by the bridge on its own clock (health ``detail.hop_ms``);

and by a monitor session on the same router (arrival times at the monitor):

* ``hop`` (only with ``--watch-hop``: two 500 Hz streams more through the router and a
  monitor's Python callbacks, about 0.15 cores this machine then lacks): ``go2/low_state`` of
  tick k -> ``go2/low_cmd`` stamped k, as a session beside the stack sees it;
* ``lidar``: a ``go2/lidar`` frame -> the next ``perception/obstacles`` -> the next
  ``planner/cmd_vel`` (includes the wait for the 10 Hz releases);
* ``teleop``: a ``teleop/command`` -> the next ``safety/cmd_vel`` (the command the base follows;
  includes the planner's and the safety stage's release phase).

Headline (the 500 Hz hop, over the runs): ``median_ms`` (median of the runs' medians), ``p99_ms``
(worst run), ``baseline_median_ms``, ``ratio`` = baseline / ours, ``cpu_cores_total`` (median
over runs, every process of the stack: services, router, ``tandem up``), ``misses_total`` (sum of
every service's misses in the window, worst run). CPU is what to compare across machines under load; the
wall-clock figures (latency, jitter, misses) need a quiet machine.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from bench.harness import emit, machine

__all__ = ["main", "null_stack_file"]

REPO = Path(__file__).resolve().parent.parent
STARTUP_MAX_S = 300.0  # every service must be releasing this long after tandem up starts [s]
TARGETS = {
    "legged": {"misses_total": 0, "cpu_cores_total": 1.5, "p99_ms": 1.0},
    "kinematic": {"misses_total": 0, "cpu_cores_total": 0.6},
}
HOP_WATCHED = ("go2/low_state", "go2/low_cmd")  # only with --watch-hop
WATCHED = (
    *HOP_WATCHED,
    "go2/lidar",
    "perception/obstacles",
    "planner/cmd_vel",
    "safety/cmd_vel",
    "teleop/command",
)


def null_stack_file(stack: str, out: Path) -> Path:
    """The stack file ``stack`` with every service run by :mod:`bench.stack_null` (the baseline)."""
    from deploy.stack import load_stack

    st = load_stack(stack)

    def q(x: str) -> str:
        return json.dumps(x)

    lines = [f"name = {q(st.name + '_null')}"]
    listen = ", ".join(q(x) for x in st.router_listen)
    lines.append(f"router = {{ listen = [{listen}], priority = {st.router_priority} }}")
    for sv in st.services:
        args = ", ".join(q(x) for x in (sv.module, *sv.args))
        lines += [
            "",
            "[[service]]",
            f"name = {q(sv.name)}",
            'module = "bench.stack_null"',
            f"args = [{args}]",
            f"host = {q(sv.host)}",
            f"clock_master = {str(sv.clock_master).lower()}",
            f"lockstep = {str(sv.lockstep).lower()}",
            f"when = {q(sv.when)}",
            f"priority = {sv.priority}",
            f"nice = {sv.nice}",
        ]
        for gate in ("only_with", "not_with"):  # the optional services stay optional
            if getattr(sv, gate, ""):
                lines.append(f"{gate} = {q(getattr(sv, gate))}")
        if getattr(sv, "cpu", -1) >= 0:
            lines.append(f"cpu = {sv.cpu}")
        if sv.publishes is not None:
            lines.append(f"publishes = [{', '.join(q(x) for x in sv.publishes)}]")
    out.write_text("\n".join(lines) + "\n")
    return out


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _wait_listening(port: int, proc: subprocess.Popen[str], timeout_s: float) -> bool:
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end and proc.poll() is None:
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return True
        time.sleep(0.1)
    return False


def _proc_name(cmd: list[str]) -> str | None:
    """The stack's name for a process of ``tandem up`` (service, router, guard), from its command line."""
    if "-m" not in cmd:
        return None
    mod = cmd[cmd.index("-m") + 1] if cmd.index("-m") + 1 < len(cmd) else ""
    if mod == "bench.stack_null":
        i = cmd.index("-m") + 2
        mod = cmd[i] if i < len(cmd) else mod
    if mod == "services.runtime.router":
        return "router"
    if mod == "deploy.cli":
        return "tandem_up"
    if mod.startswith("services."):
        return mod.split(".", 1)[1]
    return mod.rsplit(".", 1)[-1]


@dataclass
class CpuSample:
    wall: float
    # name -> (main thread CPU [s], other threads' CPU [s], wall time of the reading [s, monotonic])
    cpu: dict[str, tuple[float, float, float]] = field(default_factory=dict)

    def update(self, newer: CpuSample) -> None:
        """Keep the newest reading of every process (one that exited keeps its last)."""
        self.wall = newer.wall
        self.cpu.update(newer.cpu)


def _cpu_sample(root_pid: int) -> CpuSample:
    import psutil

    out = CpuSample(time.monotonic())
    try:
        root = psutil.Process(root_pid)
        procs = [root, *root.children(recursive=True)]
    except psutil.NoSuchProcess:
        return out
    for p in procs:
        try:
            name = _proc_name(p.cmdline())
            if name is None:
                continue
            main = 0.0
            total = 0.0
            for t in p.threads():
                total += t.user_time + t.system_time
                if t.id == p.pid:
                    main = t.user_time + t.system_time
            prev = out.cpu.get(name, (0.0, 0.0, 0.0))
            out.cpu[name] = (prev[0] + main, prev[1] + total - main, time.monotonic())
        except (psutil.NoSuchProcess, psutil.AccessDenied, psutil.ZombieProcess):
            continue
    return out


class Monitor:
    """A Zenoh session on the stack's router: arrival times of the watched topics, the latest health."""

    def __init__(self, endpoint: str, robot: str = "go2", watch_hop: bool = False) -> None:
        import zenoh

        from services.runtime import RuntimeConfig, zenoh_config

        self.arrivals: dict[str, list[tuple[int, bytes]]] = {k: [] for k in WATCHED}
        self.health: dict[str, Any] = {}
        self.health_at_mark: dict[str, Any] = {}
        self.health_at_end: dict[str, Any] = {}
        self.stack_time_s = 0.0
        self._lock = threading.Lock()
        self.session = zenoh.open(zenoh_config(RuntimeConfig(connect=[endpoint])))
        self._subs = []
        for topic in WATCHED:
            if topic in HOP_WATCHED and not watch_hop:
                continue

            def on(smp: zenoh.Sample, topic: str = topic) -> None:
                t = time.monotonic_ns()
                b = smp.payload.to_bytes()
                if topic == "go2/lidar":  # 300 kB a frame: only the header is kept
                    b = b[:0]
                self.arrivals[topic].append((t, b))

            self._subs.append(
                self.session.declare_subscriber(f"tandem/{robot}/{topic}", zenoh.handlers.Callback(on, indirect=False))
            )

        def on_health(smp: zenoh.Sample) -> None:
            import shared_msgs

            try:
                h = shared_msgs.decode(smp.payload.to_bytes(), shared_msgs.Health)
            except shared_msgs.DecodeError:
                return
            with self._lock:
                self.health[h.service] = h
                if h.service == "sim_bridge":
                    self.stack_time_s = h.stack_time_ns / 1e9

        self._subs.append(
            self.session.declare_subscriber(
                f"tandem/{robot}/health/*", zenoh.handlers.Callback(on_health, indirect=False)
            )
        )

    def mark(self) -> None:
        with self._lock:
            self.health_at_mark = dict(self.health)

    def mark_end(self) -> None:
        with self._lock:
            self.health_at_end = dict(self.health)

    def close(self) -> None:
        for s in self._subs:
            try:
                s.undeclare()
            except Exception:
                pass
        self.session.close()  # type: ignore[no-untyped-call]


def _stamps(items: list[tuple[int, bytes]], cls: type) -> tuple[np.ndarray, np.ndarray]:
    """(arrival [ns], header stamp [ns]) of decodable messages."""
    import shared_msgs

    arr, st = [], []
    for t, b in items:
        try:
            m: Any = shared_msgs.decode(b, cls)
        except shared_msgs.DecodeError:
            continue
        arr.append(t)
        st.append(m.header.stamp_ns)
    return np.asarray(arr, dtype=np.int64), np.asarray(st, dtype=np.int64)


def _lat_stats(x_ns: np.ndarray) -> dict[str, Any]:
    if x_ns.size == 0:
        return {"n": 0, "median_ms": None, "p99_ms": None, "max_ms": None}
    ms = x_ns / 1e6
    return {
        "n": int(ms.size),
        "median_ms": float(np.median(ms)),
        "p99_ms": float(np.percentile(ms, 99)),
        "max_ms": float(ms.max()),
    }


def _next_after(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """For each time in ``a``, the first time in sorted ``b`` after it (-1 if none)."""
    if b.size == 0:
        return np.full(a.shape, -1, dtype=np.int64)
    i = np.searchsorted(b, a, side="right")
    out = np.full(a.shape, -1, dtype=np.int64)
    ok = i < b.size
    out[ok] = b[i[ok]]
    return out


def latencies(mon: Monitor, t0_ns: int, t1_ns: int) -> dict[str, Any]:
    """The three end-to-end latencies over arrivals in [t0, t1] (see the module docstring)."""
    import shared_msgs as m

    ls_arr, ls_st = _stamps(mon.arrivals["go2/low_state"], m.LowState)
    lc_arr, lc_st = _stamps(mon.arrivals["go2/low_cmd"], m.LowCmd)
    by_stamp = dict(zip(ls_st.tolist(), ls_arr.tolist(), strict=True))
    hop = [
        a - by_stamp[s]
        for a, s in zip(lc_arr.tolist(), lc_st.tolist(), strict=True)
        if t0_ns <= a <= t1_ns and s in by_stamp
    ]
    lid = np.asarray([t for t, _ in mon.arrivals["go2/lidar"]], dtype=np.int64)
    obs = np.sort(np.asarray([t for t, _ in mon.arrivals["perception/obstacles"]], dtype=np.int64))
    cmd = np.sort(np.asarray([t for t, _ in mon.arrivals["planner/cmd_vel"]], dtype=np.int64))
    lid = lid[(lid >= t0_ns) & (lid <= t1_ns)]
    o = _next_after(lid, obs)
    c = _next_after(o, cmd)
    ok = (o >= 0) & (c >= 0)
    tel = np.asarray([t for t, _ in mon.arrivals["teleop/command"]], dtype=np.int64)
    safe = np.sort(np.asarray([t for t, _ in mon.arrivals["safety/cmd_vel"]], dtype=np.int64))
    tel = tel[(tel >= t0_ns) & (tel <= t1_ns)]
    s = _next_after(tel, safe)
    return {
        "hop": _lat_stats(np.asarray(hop, dtype=np.int64)),
        "hop_unmatched_low_cmd": int(np.sum((lc_arr >= t0_ns) & (lc_arr <= t1_ns))) - len(hop),
        "lidar": _lat_stats((c - lid)[ok]),
        "teleop": _lat_stats((s - tel)[s >= 0]),
    }


def _service_rows(mon: Monitor, cpu0: CpuSample, cpu1: CpuSample) -> dict[str, dict[str, Any]]:
    rows: dict[str, dict[str, Any]] = {}
    for name in sorted(set(cpu1.cpu) | set(mon.health)):
        r: dict[str, Any] = {}
        if name in cpu1.cpu and name in cpu0.cpu:
            (m1, o1, w1), (m0, o0, w0) = cpu1.cpu[name], cpu0.cpu[name]
            dt = max(1e-9, w1 - w0)
            r["cpu_main_cores"] = round((m1 - m0) / dt, 4)
            r["cpu_other_cores"] = round((o1 - o0) / dt, 4)
            r["cpu_cores"] = round(r["cpu_main_cores"] + r["cpu_other_cores"], 4)
            r["_cpu_s"] = (m1 - m0, o1 - o0)
        h = mon.health.get(name)
        if h is not None:
            try:
                d = json.loads(h.detail_json)
            except ValueError:
                d = {}
            j = d.get("jitter_ms", {})
            h0 = mon.health_at_mark.get(name)
            h1 = mon.health_at_end.get(name, h)
            try:
                late0 = json.loads(h0.detail_json).get("late") if h0 is not None else None
                late1 = json.loads(h1.detail_json).get("late")
            except ValueError:
                late0 = late1 = None
            r.update(
                {
                    "state": h.state,
                    "rate_hz_target": h.rate_hz_target,
                    "releases": int(h.releases),
                    "misses": int(h.deadline_misses),
                    "misses_in_window": None if h0 is None else int(h1.deadline_misses - h0.deadline_misses),
                    "late": d.get("late"),
                    "late_in_window": None if late0 is None or late1 is None else int(late1 - late0),
                    "releases_in_window": None if h0 is None else int(h1.releases - h0.releases),
                    "late_max_ms": d.get("late_max_ms"),
                    "jitter_ms_p50": j.get("p50"),
                    "jitter_ms_p99": j.get("p99"),
                    "jitter_ms_max": j.get("max"),
                    "compute_ms_p50": float(h.compute_ms_p50),
                    "compute_ms_p99": float(h.compute_ms_p99),
                    "compute_ms_max": float(h.compute_ms_max),
                    "bad_messages": int(h.bad_messages),
                }
            )
        cpu_s = r.pop("_cpu_s", None)
        nrel = r.get("releases_in_window")
        if cpu_s is not None and nrel:  # CPU per release: what a starved process needs, not what it got
            r["cpu_us_per_release"] = round(1e6 * (cpu_s[0] + cpu_s[1]) / nrel, 1)
            r["cpu_main_us_per_release"] = round(1e6 * cpu_s[0] / nrel, 1)
        rows[name] = r
    return rows


def expected_services(stack: str, kinematic: bool) -> list[str]:
    """The services ``tandem up`` starts for this stack and base mode (the sim profile)."""
    from deploy.stack import load_stack

    return [sv.name for sv in load_stack(stack).for_profile("sim", kinematic)]


def _bridge_hop(mon: Monitor) -> dict[str, Any]:
    """The 500 Hz hop measured in the bridge's process (health detail ``hop_ms``, window's end)."""
    h = mon.health_at_end.get("sim_bridge") or mon.health.get("sim_bridge")
    if h is None:
        return {"n": 0, "median_ms": None, "p99_ms": None, "max_ms": None}
    try:
        d = json.loads(h.detail_json).get("hop_ms") or {}
    except ValueError:
        d = {}
    return {"n": d.get("n", 0), "median_ms": d.get("p50"), "p99_ms": d.get("p99"), "max_ms": d.get("max")}


def _not_releasing(health: dict[str, Any], names: list[str]) -> list[str]:
    """The services not yet running: no health heard, or no release yet at 5 Hz or faster (a 1 Hz
    recorder may wait a second for its first clock)."""
    return [n for n in names if n not in health or (health[n].releases == 0 and health[n].rate_hz_target >= 5.0)]


def run_once(
    stack: str,
    kinematic: bool,
    duration_s: float,
    warmup_s: float,
    port: int,
    work: Path,
    scenario: str,
    tag: str,
    zenoh_mode: str = "client",
    watch_hop: bool = False,
    cpu_latency: str = "auto",
    zenoh_threads: str = "one",
    pinning: str = "auto",
) -> dict[str, Any]:
    """One ``tandem up --realtime`` of ``stack`` measured as the module docstring says.

    The stack runs until every service releases (in real time the clock does not wait for
    anyone: a service still loading its models misses nothing yet), then ``warmup_s`` more,
    then ``duration_s`` of wall time are measured, then ``tandem up`` is stopped (SIGINT, its
    clean stop)."""
    run_dir = work / tag
    run_dir.mkdir(parents=True, exist_ok=True)
    cmd = (
        [
            sys.executable,
            "-m",
            "deploy.cli",
            "up",
            "--stack",
            stack,
            "--scenario",
            scenario,
            "--realtime",
            "--duration",
            repr(duration_s + STARTUP_MAX_S),
            "--port",
            str(port),
            "--run-dir",
            str(run_dir),
            "--quiet",
            "--json",
        ]
        + (["--kinematic"] if kinematic else [])
        + (["--zenoh-mode", zenoh_mode] if zenoh_mode != "client" else [])
        + (["--cpu-latency", cpu_latency] if cpu_latency != "auto" else [])
        + (["--zenoh-threads", zenoh_threads] if zenoh_threads != "one" else [])
        + (["--pinning", pinning] if pinning != "auto" else [])
    )
    env = dict(os.environ)
    env["PYTHONPATH"] = str(REPO) + os.pathsep + env.get("PYTHONPATH", "")
    err = open(run_dir / "tandem_up.stderr", "w")
    proc = subprocess.Popen(cmd, cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=err, text=True)
    out: dict[str, Any] = {"stack": stack, "command": " ".join(cmd[1:])}
    mon: Monitor | None = None
    names = expected_services(stack, kinematic)
    try:
        if not _wait_listening(port, proc, 60.0):
            out["error"] = f"the router never listened on port {port} (see {run_dir}/tandem_up.stderr)"
            return out
        mon = Monitor(f"tcp/127.0.0.1:{port}", watch_hop=watch_hop)
        t_limit = time.monotonic() + STARTUP_MAX_S
        while proc.poll() is None and time.monotonic() < t_limit:
            h = dict(mon.health)
            if not _not_releasing(h, names):
                break
            time.sleep(0.1)
        else:
            late = _not_releasing(dict(mon.health), names)
            out["error"] = f"services never released within {STARTUP_MAX_S:g} s: {late}"
            return out
        out["startup_stack_time_s"] = round(mon.stack_time_s, 3)
        time.sleep(warmup_s)
        warm_stack_s = mon.stack_time_s
        cpu0 = _cpu_sample(proc.pid)
        mon.mark()
        t0 = time.monotonic_ns()
        cpu1 = _cpu_sample(proc.pid)
        t_wall_end = time.monotonic() + duration_s
        while proc.poll() is None and time.monotonic() < t_wall_end:
            time.sleep(0.5)
            cpu1.update(_cpu_sample(proc.pid))
        t1 = time.monotonic_ns()
        ended_early = proc.poll() is not None
        mon.mark_end()
        if not ended_early:
            proc.send_signal(signal.SIGINT)  # tandem up's clean stop (Ctrl-C)
        stdout, _ = proc.communicate(timeout=120)
        time.sleep(0.3)  # the last health ("stopped") of each service
        try:
            summary = json.loads(stdout.strip().splitlines()[-1]) if stdout.strip() else {}
        except (json.JSONDecodeError, IndexError):
            summary = {}
        rows = _service_rows(mon, cpu0, cpu1)
        out.update(
            {
                "exit_code": proc.returncode,
                "ended_before_the_window": ended_early,
                "failures": summary.get("failures", []),
                "cpu_pinning": summary.get("cpu_pinning", {}),
                "window_s": round(cpu1.wall - cpu0.wall, 3),
                "stack_time_at_window_start_s": round(warm_stack_s, 3),
                "services": rows,
                "cpu_cores_total": round(sum(r.get("cpu_cores", 0.0) for r in rows.values()), 4),
                "misses_total": sum(r.get("misses_in_window") or 0 for r in rows.values()),
                "misses_whole_run_total": sum(r.get("misses", 0) for r in rows.values()),
                "late_total": sum(r.get("late_in_window") or 0 for r in rows.values()),
                **latencies(mon, t0, t1),
                "hop_at_bridge": _bridge_hop(mon),
            }
        )
        return out
    finally:
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(30)
            except subprocess.TimeoutExpired:
                proc.kill()
        if mon is not None:
            mon.close()
        err.close()


def _median(xs: list[Any]) -> float | None:
    v = [x for x in xs if x is not None]
    return float(np.median(v)) if v else None


def headline(runs: list[dict[str, Any]], profile: str) -> dict[str, Any]:
    ours = [r["ours"] for r in runs]
    base = [r["baseline"] for r in runs if "baseline" in r]

    def hop(x: dict[str, Any]) -> dict[str, Any]:  # the bridge's own measurement if it has one (robust under load)
        hb = x.get("hop_at_bridge") or {}
        return hb if hb.get("median_ms") is not None else x.get("hop", {})

    med = _median([hop(o).get("median_ms") for o in ours])
    p99s = [hop(o)["p99_ms"] for o in ours if hop(o).get("p99_ms") is not None]
    bmed = _median([hop(b).get("median_ms") for b in base])
    out: dict[str, Any] = {
        "profile": profile,
        "median_ms": med,
        "p99_ms": max(p99s) if p99s else None,
        "baseline_median_ms": bmed,
        "ratio": (bmed / med) if med and bmed else None,
        "cpu_cores_total": _median([o.get("cpu_cores_total") for o in ours]),
        "baseline_cpu_cores_total": _median([b.get("cpu_cores_total") for b in base]),
        "misses_total": max((o.get("misses_total", 0) for o in ours), default=None),
        "late_total": max((o.get("late_total", 0) for o in ours), default=None),
        "lidar_to_cmd_vel_median_ms": _median([o.get("lidar", {}).get("median_ms") for o in ours]),
        "teleop_to_applied_median_ms": _median([o.get("teleop", {}).get("median_ms") for o in ours]),
    }
    tg = TARGETS[profile]
    out["targets"] = {k: {"target": v, "got": out[k], "met": out[k] is not None and out[k] <= v} for k, v in tg.items()}
    return out


def _table(res: dict[str, Any]) -> None:
    for i, r in enumerate(res["runs"]):
        for kind in ("ours", "baseline"):
            x = r.get(kind)
            if x is None:
                continue
            print(
                f"run {i + 1} {kind}: exit {x.get('exit_code')}  cpu {x.get('cpu_cores_total')} cores  "
                f"misses {x.get('misses_total')}  late {x.get('late_total')}  {x.get('error', '')}"
            )
            print(
                f"  {'service':<12}{'cores':>7}{'main':>7}{'other':>7}{'rel':>8}{'miss':>6}{'late':>6}"
                f"{'late max':>9}{'jit p50':>8}{'jit p99':>8}{'jit max':>8}{'c p50':>7}{'c p99':>7}"
            )
            for n, s in x.get("services", {}).items():

                def f(k: str, fmt: str = "{:.3f}", s: dict[str, Any] = s) -> str:
                    v = s.get(k)
                    return "-" if v is None else fmt.format(v)

                print(
                    f"  {n:<12}{f('cpu_cores', '{:.2f}'):>7}{f('cpu_main_cores', '{:.2f}'):>7}"
                    f"{f('cpu_other_cores', '{:.2f}'):>7}{f('releases', '{}'):>8}{f('misses', '{}'):>6}"
                    f"{f('late', '{}'):>6}{f('late_max_ms', '{:.2f}'):>9}{f('jitter_ms_p50'):>8}"
                    f"{f('jitter_ms_p99'):>8}{f('jitter_ms_max', '{:.2f}'):>8}{f('compute_ms_p50'):>7}"
                    f"{f('compute_ms_p99'):>7}"
                )
            for k in ("hop_at_bridge", "hop", "lidar", "teleop"):
                lat = x.get(k, {})
                print(
                    f"  {k:<8} n {lat.get('n')}  median {lat.get('median_ms')}  p99 {lat.get('p99_ms')}  "
                    f"max {lat.get('max_ms')} [ms]"
                )
    print(json.dumps(res["headline"], indent=1))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="tandem bench stack", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--kinematic", action="store_true", help="the kinematic profile (no srb_mpc, no wbc)")
    p.add_argument(
        "--duration",
        type=float,
        default=60.0,
        help="seconds measured per run, after start-up and warm-up (default 60)",
    )
    p.add_argument("--runs", type=int, default=3, help="runs (default 3), each with its baseline")
    p.add_argument(
        "--warmup",
        type=float,
        default=3.0,
        help="seconds after every service releases, before measuring (default 3)",
    )
    p.add_argument("--no-baseline", action="store_true", help="skip the baseline runs")
    p.add_argument("--stack", default="sim", help="stack file or name (default sim)")
    p.add_argument("--scenario", default="lab_gA", help="scenario (default lab_gA)")
    p.add_argument(
        "--port", type=int, default=0, help="first router port (run i: PORT + 2i, its baseline + 1; default: free ones)"
    )
    p.add_argument(
        "--zenoh-mode",
        choices=("client", "peer"),
        default="client",
        help="the services' Zenoh mode, as tandem up's (default client: every message through the router)",
    )
    p.add_argument(
        "--cpu-latency",
        choices=("auto", "off"),
        default="auto",
        help="tandem up's --cpu-latency (default auto: the CPUs' wake-up latency held at 0 us when permitted)",
    )
    p.add_argument(
        "--zenoh-threads",
        choices=("one", "zenoh"),
        default="one",
        help="tandem up's --zenoh-threads (default one: Zenoh's rx, tx and API on one thread per service)",
    )
    p.add_argument(
        "--pinning",
        choices=("auto", "exclusive", "off"),
        default="auto",
        help="tandem up's --pinning (default auto: each 500 Hz loop on a core of its own, see tandem up --help)",
    )
    p.add_argument(
        "--watch-hop",
        action="store_true",
        help="also time the 500 Hz hop from a monitor session (two more 500 Hz streams: it loads the machine)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    a = p.parse_args(argv)
    if a.duration < 2.0 or a.warmup < 0:
        p.error(f"--duration must be at least 2 s and --warmup not negative, got {a.duration:g} and {a.warmup:g}")
    from deploy.progress import Progress

    work = Path(tempfile.mkdtemp(prefix="tandem-bench-stack-"))
    null = str(null_stack_file(a.stack, work / "null_stack.toml"))
    profile = "kinematic" if a.kinematic else "legged"
    bar = Progress(a.runs * (1 if a.no_baseline else 2), f"bench stack ({profile}, {a.duration:g} s)")
    runs: list[dict[str, Any]] = []
    for i in range(a.runs):
        r: dict[str, Any] = {}
        for kind, stack in (("ours", a.stack), ("baseline", null)):
            if kind == "baseline" and a.no_baseline:
                continue
            port = (a.port + 2 * i + (kind == "baseline")) if a.port else _free_port()
            r[kind] = run_once(
                stack,
                a.kinematic,
                a.duration,
                a.warmup,
                port,
                work,
                a.scenario,
                f"run{i + 1}_{kind}",
                a.zenoh_mode,
                a.watch_hop,
                a.cpu_latency,
                a.zenoh_threads,
                a.pinning,
            )
            bar.advance(note=f"run {i + 1} {kind}: cpu {r[kind].get('cpu_cores_total')} cores")
        runs.append(r)
    head = headline(runs, profile)
    res: dict[str, Any] = {**head, "headline": head, "machine": machine(), "work_dir": str(work), "runs": runs}
    emit(res, as_json=a.json, table=lambda: _table(res))
    return 0


if __name__ == "__main__":
    sys.exit(main())
