"""Client of the Go2's ``motion_switcher`` service: is sport mode released? release it.

    python -m services.go2_bridge.motion_switcher check   --interface eth0
    python -m services.go2_bridge.motion_switcher release --interface eth0   # the robot lies down, then goes limp

The bridge uses :class:`MotionSwitcherClient` without blocking: :meth:`poll` sends a
CheckMode request every ``period_s`` and collects replies; :attr:`released` is True only if
a reply younger than ``max_age_s`` named no mode. No reply -> not released (fail safe).

``release`` hands sport mode over the way Unitree's own examples do: CheckMode; if a mode is
active, the sport service's StandDown (the robot lies down), a pause for the motion, then
ReleaseMode, then CheckMode again until it names no mode. If the sport service does not
confirm StandDown, nothing is released and the command says why: releasing a standing
robot drops it. Every request carries ``"{}"`` as its parameter, as Unitree's clients send.
"""

from __future__ import annotations

import argparse
import itertools
import sys
import time

from cyclonedds.core import Policy, Qos
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic

from .core.unitree_api import (
    API_CHECK_MODE,
    API_RELEASE_MODE,
    SPORT_API_STAND_DOWN,
    Request_,
    Response_,
    parse_check_mode,
)

__all__ = [
    "MotionSwitcherClient",
    "RpcClient",
    "REQUEST_TOPIC",
    "RESPONSE_TOPIC",
    "SPORT_REQUEST_TOPIC",
    "SPORT_RESPONSE_TOPIC",
    "release_sport_mode",
    "main",
]

REQUEST_TOPIC = "rt/api/motion_switcher/request"
RESPONSE_TOPIC = "rt/api/motion_switcher/response"
SPORT_REQUEST_TOPIC = "rt/api/sport/request"
SPORT_RESPONSE_TOPIC = "rt/api/sport/response"
# writers reliable (match any reader), readers best effort (match any writer); a few deep, so a
# CheckMode written right after a ReleaseMode does not replace it in a reader's cache
RPC_WRITER_QOS = Qos(Policy.Reliability.Reliable(max_blocking_time=100_000_000), Policy.History.KeepLast(32))
RPC_READER_QOS = Qos(Policy.Reliability.BestEffort, Policy.History.KeepLast(32))
_ids = itertools.count(int(time.time() * 1e3) % (1 << 40))


class RpcClient:
    """Requests to one Unitree RPC service (``rt/api/<service>/request``), replies by request id."""

    def __init__(self, dp, request_topic: str, response_topic: str) -> None:
        self.req = DataWriter(dp, Topic(dp, request_topic, Request_), qos=RPC_WRITER_QOS)
        self.rsp = DataReader(dp, Topic(dp, response_topic, Response_), qos=RPC_READER_QOS)
        self.pending: dict[int, int] = {}  # request id -> api id
        self.bad_replies = 0
        self.last_error = ""

    def send(self, api_id: int, parameter: str = "{}") -> int:
        r = Request_(parameter=parameter)
        r.header.identity.id = next(_ids)
        r.header.identity.api_id = api_id
        self.pending[r.header.identity.id] = api_id
        if len(self.pending) > 64:
            self.pending.pop(next(iter(self.pending)))
        self.req.write(r)
        return r.header.identity.id

    def replies(self) -> list[Response_]:
        """Replies to this client's own pending requests (others' replies and invalid samples dropped)."""
        try:
            got = self.rsp.take(N=16)
        except Exception as exc:  # a sample the binding cannot deserialize
            self.bad_replies += 1
            self.last_error = f"undecodable reply: {exc}"
            return []
        out = []
        for s in got:
            if not isinstance(s, Response_):
                continue  # an InvalidSample: a writer went away
            ident = s.header.identity
            if self.pending.get(ident.id) != ident.api_id:
                continue  # someone else's reply
            self.pending.pop(ident.id)
            out.append(s)
        return out

    def call(self, api_id: int, timeout_s: float, parameter: str = "{}") -> Response_ | None:
        """Blocking request (CLI use only): the reply, or None after ``timeout_s``."""
        rid = self.send(api_id, parameter)
        t_end = time.monotonic() + timeout_s
        while time.monotonic() < t_end:
            for r in self.replies():
                if r.header.identity.id == rid:
                    return r
            time.sleep(0.01)
        return None


class MotionSwitcherClient(RpcClient):
    def __init__(self, dp, period_s: float = 0.5, max_age_s: float = 1.5) -> None:
        super().__init__(dp, REQUEST_TOPIC, RESPONSE_TOPIC)
        self.period_s, self.max_age_s = period_s, max_age_s
        self.mode_name: str | None = None  # last reported mode ("" = released)
        self.last_reply_s: float | None = None
        self._next_check = 0.0

    def poll(self, now_s: float) -> None:
        if now_s >= self._next_check:
            self._next_check = now_s + self.period_s
            self.send(API_CHECK_MODE)
        for s in self.replies():
            if s.header.identity.api_id != API_CHECK_MODE:
                continue
            if s.header.status.code != 0:
                self.bad_replies += 1
                self.last_error = f"CheckMode status {s.header.status.code}"
                continue
            try:
                self.mode_name = parse_check_mode(s.data)
                self.last_reply_s = now_s
            except ValueError as exc:
                self.bad_replies += 1
                self.last_error = str(exc)

    def released(self, now_s: float) -> bool:
        return self.last_reply_s is not None and now_s - self.last_reply_s <= self.max_age_s and self.mode_name == ""

    def describe(self, now_s: float) -> str:
        if self.last_reply_s is None:
            return "motion_switcher has not answered CheckMode"
        if now_s - self.last_reply_s > self.max_age_s:
            return f"motion_switcher silent for {now_s - self.last_reply_s:.1f} s"
        return f"motion_switcher reports mode {self.mode_name!r}" if self.mode_name else "motion_switcher: released"


def _mode_of(r: Response_ | None) -> str | None:
    """The mode named by a CheckMode reply; None if there was no good reply."""
    if r is None or r.header.status.code != 0:
        return None
    try:
        return parse_check_mode(r.data)
    except ValueError:
        return None


def release_sport_mode(dp, stand_down_wait_s: float = 3.0, timeout_s: float = 3.0, say=print) -> tuple[bool, str]:
    """Hand sport mode over as Unitree does: StandDown, ReleaseMode, then check. (ok, what happened)."""
    ms = MotionSwitcherClient(dp)
    sport = RpcClient(dp, SPORT_REQUEST_TOPIC, SPORT_RESPONSE_TOPIC)
    time.sleep(0.5)  # discovery
    r = ms.call(API_CHECK_MODE, timeout_s)
    mode = _mode_of(r)
    if mode is None:
        why = "did not answer" if r is None else f"answered status {r.header.status.code} / data {r.data[:60]!r}"
        return False, f"motion_switcher CheckMode {why}: nothing was sent"
    if mode == "":
        return True, "no active mode: sport mode is already released"
    say(f"motion_switcher reports mode {mode!r}; asking the sport service to StandDown")
    r = sport.call(SPORT_API_STAND_DOWN, timeout_s)
    if r is None or r.header.status.code != 0:
        why = "did not answer" if r is None else f"answered status {r.header.status.code}"
        return False, (
            f"the sport service {why} to StandDown: ReleaseMode NOT sent (a standing robot would drop). "
            "Lay the robot down with the remote or hang it, then retry"
        )
    say(f"StandDown confirmed; waiting {stand_down_wait_s:.1f} s for the robot to lie down")
    time.sleep(stand_down_wait_s)
    r = ms.call(API_RELEASE_MODE, timeout_s)
    if r is None or r.header.status.code != 0:
        why = "did not answer" if r is None else f"answered status {r.header.status.code}"
        return False, f"motion_switcher {why} to ReleaseMode: mode {mode!r} may still be active"
    last: str | None = mode
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        last = _mode_of(ms.call(API_CHECK_MODE, 0.5))
        if last == "":
            return True, f"released: motion_switcher reports no active mode (was {mode!r})"
        time.sleep(0.2)
    return False, f"after ReleaseMode the motion_switcher still reports mode {last!r}"


def main(argv: list[str] | None = None) -> int:
    from .dds import DdsConfig, DdsLink

    ap = argparse.ArgumentParser(
        prog="python -m services.go2_bridge.motion_switcher", description=__doc__.split("\n\n")[0]
    )
    ap.add_argument("action", choices=["check", "release"])
    ap.add_argument("--domain-id", type=int, default=0)
    ap.add_argument("--interface", default="")
    ap.add_argument("--loopback", action="store_true")
    ap.add_argument("--timeout-s", type=float, default=3.0)
    ap.add_argument("--stand-down-wait-s", type=float, default=3.0, help="pause after StandDown before ReleaseMode")
    a = ap.parse_args(argv)
    link = DdsLink(
        DdsConfig(domain_id=a.domain_id, interface=a.interface, loopback=a.loopback), role="bridge", dry_run=True
    )
    try:
        if a.action == "release":
            ok, msg = release_sport_mode(
                link.dp, a.stand_down_wait_s, a.timeout_s, say=lambda m: print(m, file=sys.stderr)
            )
            print(msg)
            return 0 if ok else 1
        ms = MotionSwitcherClient(link.dp, period_s=0.3)
        t0 = time.monotonic()
        while time.monotonic() - t0 < a.timeout_s:
            now = time.monotonic()
            ms.poll(now)
            if ms.last_reply_s is not None:
                break
            time.sleep(0.02)
        now = time.monotonic()
        print(ms.describe(now))
        return 0 if ms.released(now) else 1
    finally:
        link.close()


if __name__ == "__main__":
    sys.exit(main())
