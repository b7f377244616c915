"""The launcher's guard: when ``tandem up`` dies, however it dies, its router and services die too.

``tandem up`` starts this small process first, in its own session (so a terminal's Ctrl-C or a
kill of ``tandem up``'s process group does not reach it), with a pipe on its stdin. Over the
pipe the launcher tells it each child it starts (``child <pid> <start ticks> <name>``; the
router as ``router ...``) and, after its own orderly shutdown, ``done``. The end of the pipe
without ``done`` means the launcher is gone (kill -9 included: the kernel closes the pipe):
the guard then stops the services as the launcher would (SIGTERM to each one's process group,
so the clock master ends the run and the bridges damp), waits, kills what is left, and stops
the router last, so the services' last messages still have a path.

The services also carry the parent-death signal (``PR_SET_PDEATHSIG``, SIGTERM; see
:func:`pdeathsig_preexec`): the kernel tells them at once even if the guard is gone too, and the
guard escalates to SIGKILL. The router has no parent-death signal: it must outlive the
services' shutdown, and the guard stops it.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass

__all__ = ["main", "pdeathsig_preexec", "proc_start_ticks", "Child"]

PR_SET_PDEATHSIG = 1
SERVICE_STOP_S = 20.0  # services get this long after SIGTERM before SIGKILL [s]
ROUTER_STOP_S = 3.0


def pdeathsig_preexec(sig: int = signal.SIGTERM) -> Callable[[], None]:
    """A preexec_fn (runs in the child between fork and exec): ``sig`` when the parent thread dies.

    Linux only (a no-op elsewhere). The signal fires when the *thread* that forked dies, so the
    launcher forks from its main thread only.
    """

    def apply() -> None:
        if not sys.platform.startswith("linux"):
            return
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(PR_SET_PDEATHSIG, int(sig), 0, 0, 0)
        except (OSError, AttributeError):
            pass  # no prctl: the guard still stops the child

    return apply


def proc_start_ticks(pid: int) -> int:
    """The process's start time (clock ticks after boot, /proc/<pid>/stat field 22); -1 if unknown.

    With the pid it names one process for good: a reused pid has another start time.
    """
    try:
        with open(f"/proc/{pid}/stat") as f:
            stat = f.read()
    except OSError:
        return -1
    # the command name (field 2) is in parentheses and may hold spaces: split after its ')'
    fields = stat[stat.rfind(")") + 2 :].split()
    try:
        return int(fields[19])
    except (IndexError, ValueError):
        return -1


@dataclass
class Child:
    pid: int
    start: int  # proc_start_ticks at spawn
    name: str
    router: bool = False

    def alive(self) -> bool:
        if self.start < 0:
            try:
                os.kill(self.pid, 0)
            except OSError:
                return False
            return True
        return proc_start_ticks(self.pid) == self.start and not _zombie(self.pid)

    def signal(self, sig: int) -> None:
        if not self.alive():
            return
        try:
            if self.router:
                os.kill(self.pid, sig)
            else:
                os.killpg(self.pid, sig)  # each service leads its own process group
        except OSError:
            pass


def _zombie(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            stat = f.read()
    except OSError:
        return True
    return stat[stat.rfind(")") + 2 :].startswith("Z")


def _wait_gone(children: list[Child], timeout_s: float) -> list[Child]:
    t_end = time.monotonic() + timeout_s
    left = [c for c in children if c.alive()]
    while left and time.monotonic() < t_end:
        time.sleep(0.05)
        left = [c for c in left if c.alive()]
    return left


def teardown(children: list[Child], say: Callable[[str], None]) -> None:
    """Services first (SIGTERM, then SIGKILL after SERVICE_STOP_S), the router last."""
    services = [c for c in children if not c.router and c.alive()]
    routers = [c for c in children if c.router and c.alive()]
    if not services and not routers:
        return
    say(f"tandem up is gone: stopping {', '.join(c.name for c in services + routers)}")
    for c in services:
        c.signal(signal.SIGTERM)
    for c in _wait_gone(services, SERVICE_STOP_S):
        say(f"{c.name} did not stop in {SERVICE_STOP_S:g} s: killed")
        c.signal(signal.SIGKILL)
    for c in routers:
        c.signal(signal.SIGTERM)
    for c in _wait_gone(routers, ROUTER_STOP_S):
        c.signal(signal.SIGKILL)


def main(argv: list[str] | None = None) -> int:
    for s in (signal.SIGINT, signal.SIGHUP, signal.SIGPIPE):
        signal.signal(s, signal.SIG_IGN)  # only the end of the pipe ends the guard
    children: dict[int, Child] = {}

    def say(msg: str) -> None:
        try:
            print(f"[tandem guard] {msg}", file=sys.stderr, flush=True)
        except OSError:
            pass

    for line in sys.stdin:
        parts = line.split(maxsplit=3)
        if not parts:
            continue
        if parts[0] == "done":
            return 0
        if parts[0] in ("child", "router") and len(parts) == 4:
            try:
                pid, start = int(parts[1]), int(parts[2])
            except ValueError:
                say(f"ignored a malformed line from the launcher: {line.strip()!r}")
                continue
            children[pid] = Child(pid, start, parts[3].strip(), router=parts[0] == "router")
        elif parts[0] == "gone" and len(parts) >= 2:
            try:
                children.pop(int(parts[1]), None)
            except ValueError:
                pass
        else:
            say(f"ignored a malformed line from the launcher: {line.strip()!r}")
    teardown(list(children.values()), say)
    return 0


if __name__ == "__main__":
    sys.exit(main())
