"""``tandem up`` tells the truth: real router, real processes, the launcher as users run it.

Router kill -9, a service that exits 0 early, kill -9 of ``tandem up`` itself, stops from a
sender that may not send them, and the stack file's restart rules.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import zenoh

import shared_msgs
from deploy.stack import StackError, load_stack
from services.runtime import RuntimeConfig, zenoh_config
from shared_msgs import Clock, Header, MissionStop
from tests.conftest import REPO, env, free_port


def _up(port: int, run_dir: Path, *args: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "deploy.cli", "up", "--port", str(port), "--run-dir", str(run_dir), "--json", *args],
        cwd=REPO,
        env=env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _pids_on(port: int) -> list[int]:
    """The processes (router and services) whose command line names the stack's port."""
    r = subprocess.run(["pgrep", "-f", "--", f"127.0.0.1:{port}"], capture_output=True, text=True)
    return [int(x) for x in r.stdout.split()]


def _wait_for(cond, timeout_s: float, what: str, seen=None) -> None:
    """Poll ``cond`` until true; on the time-out say what was waited for (and ``seen()``, if given)."""
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        if cond():
            return
        time.sleep(0.1)
    raise AssertionError(f"timed out after {timeout_s:g} s waiting for {what}" + (f"; {seen()}" if seen else ""))


def _router_listens(port: int) -> bool:
    try:
        socket.create_connection(("127.0.0.1", port), timeout=0.5).close()
        return True
    except OSError:
        return False


def _finish(up: subprocess.Popen, timeout_s: float = 180) -> tuple[dict, str]:
    try:
        out, err = up.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        up.kill()
        out, err = up.communicate()
        raise AssertionError(f"tandem up did not end in {timeout_s:g} s; stderr:\n{err[-3000:]}") from None
    lines = [ln for ln in out.splitlines() if ln.startswith("{")]
    assert lines, f"no JSON summary on stdout; stderr:\n{err[-3000:]}"
    return json.loads(lines[-1]), err


def _alive_seen(port: int, names: set[str], timeout_s: float = 90) -> None:
    _wait_for(lambda: _router_listens(port), 60, "the router to listen")
    s = zenoh.open(zenoh_config(RuntimeConfig(connect=[f"tcp/127.0.0.1:{port}"])))
    seen: set[str] = set()
    s.liveliness().declare_subscriber(
        "tandem/go2/alive/*",
        lambda smp: seen.add(str(smp.key_expr).rsplit("/", 1)[-1]) if smp.kind == zenoh.SampleKind.PUT else None,
        history=True,
    )
    try:
        _wait_for(lambda: names <= seen, timeout_s, f"liveliness of {sorted(names)}")
    finally:
        s.close()


def _pid_of(port: int, name: str) -> int:
    out = subprocess.check_output(["pgrep", "-f", "--", f"--name {name} .*127.0.0.1:{port}"]).split()
    return int(out[0])


@pytest.fixture
def cleanup():
    """Whatever a test leaves behind on its port is killed (by pid, after the test)."""
    ports: list[int] = []
    yield ports
    for port in ports:
        for pid in _pids_on(port):
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass


# ---- the router -------------------------------------------------------------------------------


def test_router_kill_9_is_a_failure_naming_the_router_and_the_outcome_is_the_sims(tmp_path, cleanup):
    port = free_port()
    cleanup.append(port)
    up = _up(port, tmp_path, "--kinematic", "--duration", "120", "--quiet")
    try:
        outcome = tmp_path / "sim_outcome.json"
        _wait_for(
            lambda: outcome.exists() and json.loads(outcome.read_text())["outcome"]["truth_samples"] > 500,
            180,
            "the sim to run",
        )
        router = [p for p in _pids_on(port) if b"services.runtime.router" in Path(f"/proc/{p}/cmdline").read_bytes()]
        assert len(router) == 1
        os.kill(router[0], signal.SIGKILL)
        summary, err = _finish(up)
    finally:
        if up.poll() is None:
            up.kill()
    assert up.returncode != 0
    assert summary["failures"], summary
    assert summary["failures"][0] == "router: died (signal 9) during the run"
    assert "FAILURE: router: died (signal 9)" in err
    # the outcome is the sim bridge's own, written after the router was gone
    sim = json.loads((tmp_path / "sim_outcome.json").read_text())
    assert sim["complete"] is True
    assert summary["truth_source"] == "sim_bridge"
    assert summary["fell"] is False and sim["outcome"]["fell"] is False
    assert summary["collisions"] == sim["outcome"]["collisions"] == 0
    assert summary["truth_samples"] == sim["outcome"]["truth_samples"] > 500
    assert summary["stack_time_s"] > 1.0
    assert _pids_on(port) == []


# ---- services that end early ------------------------------------------------------------------


def test_a_service_exiting_0_before_the_end_is_a_failure(tmp_path, cleanup):
    port = free_port()
    cleanup.append(port)
    up = _up(port, tmp_path, "--stack", "toy", "--duration", "300", "--quiet")
    try:
        _alive_seen(port, {"toy_master", "a", "b", "c"})
        b = _pid_of(port, "b")
        os.kill(b, signal.SIGTERM)  # not the launcher's stop: b leaves the run cleanly, exit 0
        summary, err = _finish(up)
    finally:
        if up.poll() is None:
            up.kill()
    assert summary["exit_codes"]["b"] == 0
    assert up.returncode == 1
    assert summary["failures"] and summary["failures"][0].startswith(
        "b: exited (code 0) before the run's end without being told to"
    ), summary["failures"]
    assert "FAILURE: b: exited (code 0)" in err


def test_an_ordinary_end_is_not_a_failure(tmp_path, cleanup):
    port = free_port()
    cleanup.append(port)
    summary, err = _finish(_up(port, tmp_path, "--stack", "toy", "--duration", "3", "--quiet"))
    assert summary["failures"] == [], err
    assert all(c == 0 for c in summary["exit_codes"].values()), summary["exit_codes"]
    assert {s["verdict"] for s in summary["stops_seen"]} == {"expected"}
    # the 500 Hz follower listens to clock itself: there is no clock/hz/500
    assert {s["key"] for s in summary["stops_seen"]} == {"clock", "clock/hz/10", "clock/hz/60"}


# ---- tandem up itself dies ---------------------------------------------------------------------


def test_kill_9_of_tandem_up_leaves_no_router_and_no_service(tmp_path, cleanup):
    port = free_port()
    cleanup.append(port)
    up = _up(port, tmp_path, "--stack", "toy", "--duration", "300", "--quiet")
    _alive_seen(port, {"toy_master", "a", "b", "c"})
    before = _pids_on(port)
    assert len(before) == 5, before  # the router and four services
    os.kill(up.pid, signal.SIGKILL)
    up.communicate(timeout=10)

    def gone() -> bool:
        return _pids_on(port) == []

    _wait_for(gone, 40, f"the children of tandem up to end (left: {_pids_on(port)})")
    guard_log = (tmp_path / "logs" / "guard.log").read_text()
    assert "tandem up is gone: stopping" in guard_log
    # every service is gone: on its SIGTERM, or (a service that did not stop in 20 s, seen once on a loaded
    # machine) on the guard's SIGKILL after it; the log says which
    print(guard_log)
    assert not _router_listens(port)


def test_ctrl_c_during_the_shutdown_neither_interrupts_it_nor_leaves_children(tmp_path, cleanup):
    """Ctrl-C again and again while tandem up stops its services: the shutdown runs to its end,
    with the summary and without a traceback, and nothing is left running."""
    port = free_port()
    cleanup.append(port)
    up = _up(port, tmp_path, "--stack", "toy", "--duration", "300", "--quiet")
    _alive_seen(port, {"toy_master", "a", "b", "c"})
    for _ in range(60):  # every 50 ms for up to 3 s: several land while the children are stopping
        if up.poll() is not None:
            break
        up.send_signal(signal.SIGINT)
        time.sleep(0.05)
    summary, err = _finish(up, 120)
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err[-3000:]
    assert set(summary["exit_codes"]) == {"toy_master", "a", "b", "c"}
    _wait_for(lambda: _pids_on(port) == [], 10, f"nothing left on the port (left: {_pids_on(port)})")


# ---- stops from a sender that may not send them -------------------------------------------------


@pytest.mark.parametrize("source", ["intruder", "toy_master"])
def test_a_forged_stop_clock_is_reported(tmp_path, cleanup, source):
    sessions: list[zenoh.Session] = []
    port = free_port()
    cleanup.append(port)
    up = _up(port, tmp_path, "--stack", "toy", "--duration", "300", "--quiet")
    try:
        _alive_seen(port, {"toy_master", "a", "b", "c"})
        time.sleep(1.0)
        s = zenoh.open(zenoh_config(RuntimeConfig(connect=[f"tcp/127.0.0.1:{port}"])))
        sessions.append(s)
        c = Clock(header=Header(source=source), tick=5, stop=True, delivered=[], delivered_ticks=np.zeros(0, np.int64))
        s.put("tandem/go2/clock/hz/10", shared_msgs.encode(c))
        # reported, but the run goes on (the followers judge the clock themselves): stop it by hand
        time.sleep(3.0)
        assert up.poll() is None, "a forged stop must not end the run"
        up.send_signal(signal.SIGINT)
        summary, err = _finish(up)
    finally:
        if up.poll() is None:
            up.kill()
        for x in sessions:
            x.close()
    assert up.returncode == 1
    forged = [x for x in summary["stops_seen"] if x["verdict"] != "expected"]
    assert forged and forged[0]["key"] == "clock/hz/10" and forged[0]["source"] == source, summary["stops_seen"]
    assert summary["failures"][0].startswith("stop not from its sender: stop clock on clock/hz/10"), summary
    assert "FAILURE: stop not from its sender" in err
    if source == "intruder":
        assert "not from the clock master 'toy_master'" in summary["failures"][0]
    else:  # a forged name: the master's next clock on that key gives it away
        assert "the clock master went on" in summary["failures"][0]


def test_a_mission_stop_from_a_service_that_may_not_send_it_is_reported(tmp_path, cleanup):
    sessions: list[zenoh.Session] = []
    port = free_port()
    cleanup.append(port)
    up = _up(port, tmp_path, "--stack", "toy", "--duration", "300", "--quiet")
    try:
        _alive_seen(port, {"toy_master", "a", "b", "c"})
        s = zenoh.open(zenoh_config(RuntimeConfig(connect=[f"tcp/127.0.0.1:{port}"])))
        sessions.append(s)
        s.put(
            "tandem/go2/mission/stop",
            shared_msgs.encode(MissionStop(header=Header(source="planner"), reason="goal reached")),
        )
        time.sleep(3.0)
        if up.poll() is None:  # the master had it as stale (its stack time already past 0.5 s): stop by hand
            up.send_signal(signal.SIGINT)
        summary, err = _finish(up)
    finally:
        if up.poll() is None:
            up.kill()
        for x in sessions:
            x.close()
    assert up.returncode == 1
    m = [x for x in summary["stops_seen"] if x["kind"] == "mission"]
    assert len(m) == 1 and m[0]["source"] == "planner"
    assert m[0]["verdict"].startswith("not from a service that may end the mission (allowed: none in this stack)")
    assert any(f.startswith("stop not from its sender: mission/stop (goal reached)") for f in summary["failures"])


# ---- restart rules in the stack file -------------------------------------------------------------


def _stack_with(tmp_path: Path, extra: dict[str, str], without: str = "") -> Path:
    """The shipped sim stack with lines added to some services' entries (and one service left out)."""
    text = (REPO / "deploy" / "stacks" / "sim.toml").read_text()
    if without:
        blocks = text.split("[[service]]")
        text = "[[service]]".join(b for b in blocks if f'name = "{without}"' not in b)
    for name, lines in extra.items():
        text = text.replace(f'name = "{name}"\n', f'name = "{name}"\n{lines}\n', 1)
    p = tmp_path / "stack.toml"
    p.write_text(text)
    return p


@pytest.mark.parametrize("svc", ["sim_bridge", "wbc", "srb_mpc", "teleop", "perception"])
def test_restart_is_refused_for_the_500_hz_loops_and_others(tmp_path, svc):
    with pytest.raises(StackError, match=rf'restart: "on-failure" is not allowed for {svc}') as e:
        load_stack(_stack_with(tmp_path, {svc: 'restart = "on-failure"'}))
    if svc in ("sim_bridge", "wbc", "srb_mpc"):
        assert "the 500 Hz loops (sim/go2 bridge, wbc, srb_mpc) must not come back mid-motion" in str(e.value)
    if svc == "perception":
        assert "starts its odometry again at the scenario's start pose" in str(e.value)


def test_restart_policy_keys_are_checked(tmp_path):
    st = load_stack(
        _stack_with(tmp_path, {"planner": 'restart = "on-failure"\nrestart_backoff_s = 0.5\nrestart_max = 2'})
    )
    planner = next(s for s in st.services if s.name == "planner")
    assert (planner.restart, planner.restart_backoff_s, planner.restart_max) == ("on-failure", 0.5, 2)
    with pytest.raises(StackError, match=r"restart_backoff_s: expected a number of seconds in \[0, 60\], got -1"):
        load_stack(_stack_with(tmp_path, {"planner": 'restart = "on-failure"\nrestart_backoff_s = -1'}))
    with pytest.raises(StackError, match=r"restart_max: expected an integer in \[1, 100\], got 0"):
        load_stack(_stack_with(tmp_path, {"planner": 'restart = "on-failure"\nrestart_max = 0'}))
    with pytest.raises(StackError, match=r'need restart = "on-failure"'):
        load_stack(_stack_with(tmp_path, {"planner": "restart_max = 2"}))


# ---- a restart in a real-time run, the robot held stopped meanwhile -------------------------------


class _Watch:
    """sim/truth, perception/odometry and planner/cmd_vel as the test sees them live (stack time [s])."""

    def __init__(self, port: int) -> None:
        import threading

        self.s = zenoh.open(zenoh_config(RuntimeConfig(connect=[f"tcp/127.0.0.1:{port}"])))
        self.subs = {
            k: self.s.declare_subscriber(f"tandem/go2/{k}", zenoh.handlers.RingChannel(1 << 16))
            for k in ("sim/truth", "perception/odometry", "planner/cmd_vel")
        }
        self.truth: list[tuple[float, float, float]] = []
        self.stamps: dict[str, list[float]] = {"perception/odometry": [], "planner/cmd_vel": []}
        self.ups: dict[str, int] = {}
        self.last_cmd = ""
        self.s.liveliness().declare_subscriber(
            "tandem/go2/alive/*",
            lambda smp: self._up(str(smp.key_expr).rsplit("/", 1)[-1]) if smp.kind == zenoh.SampleKind.PUT else None,
            history=True,
        )
        self._stop = threading.Event()
        self._t = threading.Thread(target=self._drain, daemon=True)
        self._t.start()

    def _up(self, svc: str) -> None:
        self.ups[svc] = self.ups.get(svc, 0) + 1

    def _drain(self) -> None:
        while not self._stop.wait(0.05):
            self._drain_once()
        self._drain_once()  # what is left at the close

    def _drain_once(self) -> None:
        for k, sub in self.subs.items():
            while (smp := sub.try_recv()) is not None:
                m = shared_msgs.decode_any(smp.payload.to_bytes())
                t = m.header.stamp_ns / 1e9
                if k == "sim/truth":
                    if not self.truth or t > self.truth[-1][0]:
                        self.truth.append((t, float(m.position[0]), float(m.position[1])))
                else:
                    self.stamps[k].append(t)
                    if k == "planner/cmd_vel":
                        self.last_cmd = f"v {m.v:.2f} stop {m.stop} mode {m.mode} reason {m.reason!r}"

    def moving_for(self, span_s: float) -> bool:
        """The base has moved faster than 0.05 m/s over each 0.2 s of the last ``span_s``, and the
        planner has commanded in the last 0.5 s (both in stack time, as the test has seen them)."""
        truth, cmds = self.truth[:], self.stamps["planner/cmd_vel"][:]
        if not truth or not cmds or truth[-1][0] - cmds[-1] > 0.5:
            return False
        t_end = truth[-1][0]
        return t_end > span_s and all(
            _speed_before(truth, t_end - k * 0.2) > 0.05 for k in range(int(round(span_s / 0.2)))
        )

    def seen(self) -> str:
        """What the watch has seen, for a time-out's message."""
        truth, cmds = self.truth[:], self.stamps["planner/cmd_vel"][:]
        last = f"truth up to {truth[-1][0]:.2f} s at ({truth[-1][1]:.2f}, {truth[-1][2]:.2f})" if truth else "no truth"
        speed = f", speed {_speed_before(truth, truth[-1][0]):.2f} m/s" if len(truth) > 1 else ""
        at = f"{cmds[-1]:.2f} s ({self.last_cmd})" if cmds else "-"
        return f"{last}{speed}; {len(cmds)} planner commands, the last at {at}; ups {self.ups}"

    def close(self) -> None:
        self._stop.set()
        self._t.join()
        self.s.close()


def _last_motion(truth: list[tuple[float, float, float]], after_s: float, until_s: float) -> tuple[float, float]:
    """(when the base last moved between ``after_s`` and ``until_s``, how long the truth covers the
    rest of that span) [s]. A tick at rest and then moving again (a turn in place, a one-tick stop of
    the safety stage while the last command is still fresh) is motion, so the time returned is when the
    base came to rest for good before ``until_s``."""
    t_moved = after_s
    t_seen = after_s
    for (t0, x0, y0), (t1, x1, y1) in zip(truth, truth[1:], strict=False):
        if t1 <= after_s or t1 - t0 <= 0:
            continue
        if t1 > until_s:
            break
        t_seen = t1
        if ((x1 - x0) ** 2 + (y1 - y0) ** 2) ** 0.5 / (t1 - t0) >= 1e-3:
            t_moved = t1
    return t_moved, t_seen - t_moved


def _speed_before(truth: list[tuple[float, float, float]], t_s: float) -> float:
    pts = [p for p in truth if t_s - 0.2 <= p[0] <= t_s]
    (t0, x0, y0), (t1, x1, y1) = pts[0], pts[-1]
    return ((x1 - x0) ** 2 + (y1 - y0) ** 2) ** 0.5 / max(t1 - t0, 1e-9)


def _gap_after(stamps: list[float], t_s: float) -> tuple[float, float]:
    """The first gap longer than 0.5 s in a 10 Hz topic's stamps after ``t_s``: (last before, first after) [s]."""
    for a, b in zip(stamps, stamps[1:], strict=False):
        if b > t_s and b - a > 0.5:
            return a, b
    raise AssertionError(f"no gap in the stamps after {t_s:.2f} s")


def test_planner_restarts_in_real_time_with_the_robot_held_stopped(tmp_path, cleanup):
    port = free_port()
    cleanup.append(port)
    policy = 'restart = "on-failure"\nrestart_backoff_s = 0.5\nrestart_max = 2'
    # without the recorder: the outcome is the sim bridge's own, and on this 2-core machine a real-time
    # recorder falls behind and loses the stop clock (its own matter, not the restarts')
    stack = _stack_with(tmp_path, {"planner": policy}, without="recorder")
    run_dir = tmp_path / "run"
    up = _up(port, run_dir, "--stack", str(stack), "--kinematic", "--realtime", "--duration", "30", "--quiet")
    kills: list[float] = []

    w: _Watch | None = None
    try:
        _wait_for(lambda: _router_listens(port), 60, "the router to listen")
        w = _Watch(port)  # records for the analysis below; the kills go by the robot's own motion
        for n in (2, 3):  # twice: the second restart waits twice as long
            # kill while the planner drives the robot: on a loaded machine the planner's start (and
            # its restart) takes a varying time, so no fixed stack time is sure to find it driving
            _wait_for(lambda w=w: w.moving_for(1.0), 120, "the robot to drive for 1 s", w.seen)
            kills.append(w.stamps["planner/cmd_vel"][-1])
            os.kill(_pid_of_module(port, "services.planner"), signal.SIGKILL)
            _wait_for(lambda n=n, w=w: w.ups.get("planner", 0) >= n, 90, "the planner to come back", w.seen)
        summary, err = _finish(up)
    finally:
        if up.poll() is None:
            up.kill()
        if w is not None:
            w.close()
    assert summary["failures"] == [], err[-3000:]
    assert up.returncode == 0
    assert [(r["service"], r["died"], r["restart"]) for r in summary["restarts"]] == [
        ("planner", "signal 9", 1),
        ("planner", "signal 9", 2),
    ]
    first, second = (r["restarted_after_s"] for r in summary["restarts"])
    assert first >= 0.5 and second >= 1.0  # the stack's backoff, doubled
    # the CPU pinning (the stack file's bridge on core 1): the plan as said and the cores read back
    pin = summary["cpu_pinning"]
    if pin["applied"]:  # a core for the bridge and one more: it runs alone on its core
        assert pin["plan"].startswith("CPU pinning: sim_bridge on core")
        bridge = pin["applied"]["sim_bridge"]
        assert len(bridge) == 1 and bridge[0] not in pin["applied"]["router"]
        assert pin["applied"]["planner"] == pin["applied"]["router"]  # the rest: the other cores
    else:  # one core: nothing pinned, and the plan says why
        assert "not applied" in pin["plan"]
    assert summary["collisions"] == 0 and summary["wall_collisions"] == 0 and summary["fell"] is False
    assert w is not None
    figures = []
    for k in kills:
        last, back = _gap_after(w.stamps["planner/cmd_vel"], k - 0.05)  # k: the newest command seen at the kill
        assert _speed_before(w.truth, last) > 0.05, "the robot was not moving when the planner died"
        t_rest, held = _last_motion(w.truth, last, back)
        figures.append(
            {"stopped_after_s": round(t_rest - last, 3), "outage_s": round(back - last, 2), "held_s": round(held, 2)}
        )
        # the base's last motion before the restarted planner commands again ends within 0.5 s of the
        # planner's last command (the sim bridge's cmd_vel time-out, counted from the command's arrival:
        # its stamp plus the planner's compute and transport, allowed 50 ms here); after it, at rest
        assert t_rest - last <= 0.5 + 0.05, figures
        # and the truth covers the outage to within 0.2 s of the restart (the rest above is seen, not assumed)
        assert held >= back - last - 0.5 - 0.05 - 0.2, figures
    print("after the planner's last command:", figures)


def test_a_lockstep_run_does_not_restart(tmp_path, cleanup):
    port = free_port()
    cleanup.append(port)
    stack = _stack_with(tmp_path, {"planner": 'restart = "on-failure"\nrestart_backoff_s = 0.2'}, without="recorder")
    up = _up(port, tmp_path, "--stack", str(stack), "--kinematic", "--duration", "120")
    try:
        _alive_seen(port, {"planner", "sim_bridge"})
        time.sleep(1.0)
        os.kill(_pid_of_module(port, "services.planner"), signal.SIGKILL)
        summary, err = _finish(up)
    finally:
        if up.poll() is None:
            up.kill()
    assert up.returncode == 1
    assert summary["failures"][0] == "planner: died (signal 9)"
    assert summary["restarts"] == []
    assert any("does not apply in lockstep" in n for n in summary["notes"])


def _pid_of_module(port: int, module: str) -> int:
    out = subprocess.check_output(["pgrep", "-f", "--", f"-m {module} .*127.0.0.1:{port}"]).split()
    return int(out[0])


def test_the_progress_line_shows_the_robots_pose_from_the_truths_10_hz_copy(tmp_path, cleanup):
    """tandem up reads the sim bridge's 10 Hz copy of sim/truth (not the 500 Hz stream) for its
    progress line: the line shows the pose, and the truth is the run's."""
    port = free_port()
    cleanup.append(port)
    summary, err = _finish(_up(port, tmp_path, "--kinematic", "--duration", "4"))
    assert summary["failures"] == [], err
    lines = [ln for ln in err.splitlines() if ln.startswith("[run]") and "pose (" in ln]
    assert lines, err[-2000:]
    assert "to goal" in lines[-1] and "nearest obstacle" in lines[-1]
