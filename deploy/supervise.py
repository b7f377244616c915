"""What ``tandem up`` needs to tell the truth about a run.

* :class:`GuardLink`: the guard process (``deploy.guard``) that stops the router and the
  services when ``tandem up`` itself dies.
* :class:`StopObserver`: every stop seen on the bus (a ``Clock`` with ``stop`` on ``clock`` or
  ``clock/hz/*``, a ``MissionStop``), and those not sent by whom the stack says may send them.
* :func:`restart_refusal`: whether a service's ``restart = "on-failure"`` applies to this run.
* :func:`apply_sim_outcome`: the run's outcome (reached, contacts, fell) from the sim bridge's
  own end-of-run file, which it writes whether or not the router or the recorder survived.
"""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .guard import proc_start_ticks

if TYPE_CHECKING:
    import zenoh

    from .stack import ServiceSpec

__all__ = [
    "GuardLink",
    "StopObserver",
    "SeenStop",
    "restart_refusal",
    "apply_sim_outcome",
    "SIM_OUTCOME_FILE",
    "MISSION_STOP_MODULES",
    "FORGED_AFTER_S",
]

SIM_OUTCOME_FILE = "sim_outcome.json"  # written by the sim bridge into the run dir
MISSION_STOP_MODULES = ("services.teleop",)  # the services that may end a run with mission/stop
STOP_TRUE = b"\xc3"  # msgpack true: the last byte of an encoded Clock with stop set
DRAIN_MAX = 50_000  # clocks handled per poll at most: the launcher's loop never stalls on them
MAX_KEPT = 200  # stops kept for the summary (a flood of forged ones is counted beyond)
FORGED_AFTER_S = 10.0  # a stop clock the clock master does not follow by its exit within this is not its [s]


class GuardLink:
    """The launcher's end of the pipe to its guard (see ``deploy/guard.py``)."""

    def __init__(self, cwd: Path, env: dict[str, str], log_path: Path) -> None:
        self._log = open(log_path, "a")
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "deploy.guard"],
            stdin=subprocess.PIPE,
            stdout=self._log,
            stderr=subprocess.STDOUT,
            cwd=cwd,
            env=env,
            text=True,
            start_new_session=True,
        )

    def _send(self, line: str) -> None:
        stdin = self.proc.stdin
        if stdin is None or stdin.closed:
            return
        try:
            stdin.write(line + "\n")
            stdin.flush()
        except (BrokenPipeError, OSError):
            pass

    def child(self, pid: int, name: str, router: bool = False) -> None:
        self._send(f"{'router' if router else 'child'} {pid} {proc_start_ticks(pid)} {name}")

    def gone(self, pid: int) -> None:
        self._send(f"gone {pid}")

    def close(self) -> None:
        """After the launcher's own shutdown: nothing left for the guard to do."""
        self._send("done")
        try:
            if self.proc.stdin is not None:
                self.proc.stdin.close()
            self.proc.wait(timeout=5)
        except (OSError, subprocess.TimeoutExpired):
            self.proc.kill()
        self._log.close()


@dataclass
class SeenStop:
    """One stop seen on the bus."""

    kind: str  # "clock" | "mission"
    key: str  # the topic under tandem/<robot>/
    source: str  # the header's source
    tick: int  # clock: its tick; mission: its stamp in ticks of 2 ms
    reason: str = ""
    wall: float = field(default_factory=time.monotonic)
    verdict: str = ""  # "" (from the expected sender, as far as can be seen) or why not

    def as_dict(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "key": self.key,
            "source": self.source,
            "tick": self.tick,
            "reason": self.reason,
            "verdict": self.verdict or "expected",
        }

    def describe(self) -> str:
        what = "stop clock" if self.kind == "clock" else f"mission/stop ({self.reason or 'no reason'})"
        return f"{what} on {self.key} at tick {self.tick} from {self.source!r}: {self.verdict}"


class StopObserver:
    """Watches ``clock``, ``clock/hz/*`` and ``mission/stop`` for stops and judges their senders.

    Clocks arrive at 500 Hz and more; they go into a ring that Zenoh fills without Python (and
    that never blocks the receive path: when full it drops the oldest) and :meth:`poll` drains
    from the launcher's loop (only stop clocks are kept).

    A stop is reported (``verdict``) when its header names another sender than the clock
    master (a stop clock) or than the services that may end a mission (``mission_sources``),
    when a clock of a later tick follows a stop clock on the same key (the master went on),
    or when the clock master has not ended the run ``FORGED_AFTER_S`` after a stop clock.
    An access-control list makes these impossible; this only says what was seen.
    """

    def __init__(self, robot: str, master: str | None, mission_sources: set[str]) -> None:
        self.robot = robot
        self.master = master
        self.mission_sources = mission_sources
        self.seen: list[SeenStop] = []
        self._lock = threading.Lock()
        self._new_forged: list[SeenStop] = []
        self._open_clock_stops: dict[str, SeenStop] = {}  # key -> the last stop clock on it
        self._chan: Any = None
        self._prefix = ""
        self.bad = 0  # undecodable clocks / mission stops
        self.dropped = 0  # stops seen beyond MAX_KEPT

    def attach(self, session: zenoh.Session) -> list[Any]:
        import zenoh

        import shared_msgs
        from shared_msgs import topics

        self._prefix = f"{topics.PREFIX}/{self.robot}/"

        def on_mission(smp: zenoh.Sample) -> None:
            try:
                m = shared_msgs.decode(smp.payload.to_bytes(), shared_msgs.MissionStop)
            except shared_msgs.DecodeError:
                with self._lock:
                    self.bad += 1
                return
            s = SeenStop("mission", topics.MISSION_STOP.name, m.header.source, m.header.stamp_ns // 2_000_000, m.reason)
            if m.header.source not in self.mission_sources:
                allowed = ", ".join(sorted(self.mission_sources)) or "none in this stack"
                s.verdict = f"not from a service that may end the mission (allowed: {allowed})"
            self._add(s)

        clock_sub = session.declare_subscriber(
            f"{self._prefix}{topics.CLOCK.name}/**", zenoh.handlers.RingChannel(1 << 14)
        )
        self._chan = clock_sub
        mission_sub = session.declare_subscriber(self._prefix + topics.MISSION_STOP.name, on_mission)
        return [clock_sub, mission_sub]

    def _add(self, s: SeenStop) -> None:
        with self._lock:
            if len(self.seen) < MAX_KEPT:
                self.seen.append(s)
            else:
                self.dropped += 1
            if s.verdict:
                self._new_forged.append(s)

    def poll(self, master_running: bool) -> list[SeenStop]:
        """Drain the clocks received so far; the stops newly judged not from their sender."""
        import shared_msgs

        sub = self._chan
        for _ in range(DRAIN_MAX if sub is not None else 0):
            smp = sub.try_recv()
            if smp is None:
                break
            key = str(smp.key_expr)[len(self._prefix) :]
            payload = smp.payload.to_bytes()
            prev = self._open_clock_stops.get(key)
            # ``stop`` is a Clock's last field: a valid clock ends in msgpack true (0xc3) exactly when
            # it stops. Only those are decoded, and the clocks after an unjudged stop on its key.
            if payload[-1:] != STOP_TRUE and (prev is None or prev.verdict):
                continue
            try:
                c = shared_msgs.decode(payload, shared_msgs.Clock)
            except shared_msgs.DecodeError:
                self.bad += 1
                continue
            if c.stop:
                s = SeenStop("clock", key, c.header.source, c.tick)
                if self.master is not None and c.header.source != self.master:
                    s.verdict = f"not from the clock master {self.master!r}"
                self._open_clock_stops[key] = s
                self._add(s)
            elif prev is not None and not prev.verdict and c.tick > prev.tick:
                prev.verdict = f"the clock master went on (tick {c.tick} after the stop)"
                with self._lock:
                    self._new_forged.append(prev)
        now = time.monotonic()
        for s in self._open_clock_stops.values():
            if not s.verdict and master_running and now - s.wall > FORGED_AFTER_S:
                s.verdict = f"the clock master was still running {FORGED_AFTER_S:g} s after it"
                with self._lock:
                    self._new_forged.append(s)
        with self._lock:
            out, self._new_forged = self._new_forged, []
        return out

    def master_stop_seen(self) -> bool:
        """True once a stop clock from the clock master has been drained."""
        with self._lock:
            return any(s.kind == "clock" and s.source == self.master for s in self.seen)

    def drain_until_master_stop(self, timeout_s: float) -> list[SeenStop]:
        """After the master's exit: drain until its stop clock is in (it may still be on its way through
        the router when the launcher sees the process gone), at most ``timeout_s``; the stops newly
        judged not from their sender."""
        out = self.poll(master_running=False)
        end = time.monotonic() + timeout_s
        while not self.master_stop_seen() and time.monotonic() < end:
            time.sleep(0.02)
            out += self.poll(master_running=False)
        return out

    def summary(self) -> list[dict[str, Any]]:
        with self._lock:
            return [s.as_dict() for s in self.seen]


def restart_refusal(spec: ServiceSpec, lockstep: bool) -> str:
    """Why the stack's ``restart = "on-failure"`` of ``spec`` does not apply to this run ("" if it does).

    The stack file already refuses it for every service but the planner and the recorder.
    In lockstep a restarted service cannot rejoin the barrier: the clock master fixes its
    members before tick 0 and drops a member that is gone (a run must stay a pure function of
    scenario and seed), so restarts apply only to runs paced by the wall clock.
    """
    if spec.restart != "on-failure":
        return ""
    if lockstep and spec.lockstep:  # one outside the barrier (the viewer) may come back any time
        return (
            f'restart = "on-failure" of {spec.name} does not apply in lockstep: a restarted service '
            f"cannot rejoin the barrier (its members are fixed before tick 0); it applies with --realtime "
            f"and on the robot"
        )
    return ""


def apply_sim_outcome(summary: dict[str, Any], run_dir: Path) -> tuple[dict[str, Any], str]:
    """``summary`` with the outcome keys taken from the sim bridge's own file, and a note.

    The note is "" when the file is there and complete; otherwise it says what is missing
    (the figures then stay the recorder's, if any, and ``truth_source`` says so).
    """
    from services.common.outcome import OUTCOME_KEYS

    path = run_dir / SIM_OUTCOME_FILE
    out = dict(summary)
    if not path.exists():
        out["truth_source"] = "recorder" if "reached" in summary else "none"
        return out, f"the sim bridge wrote no {SIM_OUTCOME_FILE}: the outcome is the recorder's, if any"
    try:
        sim = json.loads(path.read_text())
        outcome = sim["outcome"]
        complete = bool(sim.get("complete", False))
    except (json.JSONDecodeError, KeyError, TypeError) as exc:
        out["truth_source"] = "recorder" if "reached" in summary else "none"
        return out, f"{path.name} is unreadable ({exc}): the outcome is the recorder's, if any"
    checked = ("reached", "fell", "collisions", "contacts")
    disagree = [k for k in checked if k in summary and k in outcome and summary[k] != outcome[k]]
    for k in OUTCOME_KEYS:
        if k in outcome:
            out[k] = outcome[k]
    if isinstance(sim.get("ended_by"), dict):  # what the clock master acted on, not the first stop recorded
        out["ended_by"] = sim["ended_by"]
    elif complete:  # the master ended without a mission stop: a stop the recorder saw (forged, stale) did not end it
        out["ended_by"] = {"reason": "time limit or stop"}
    out["truth_source"] = "sim_bridge" if complete else "sim_bridge (cut: its last periodic write)"
    if disagree:
        out["recorder_disagrees_on"] = {k: summary[k] for k in disagree}
    note = "" if complete else f"the sim bridge did not finish its run: {path.name} is its last periodic write"
    return out, note
