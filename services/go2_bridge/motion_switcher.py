"""Client of the Go2's ``motion_switcher`` service: is sport mode released? release it.

    python -m services.go2_bridge.motion_switcher check   --interface eth0
    python -m services.go2_bridge.motion_switcher release --interface eth0   # the robot goes limp: hang it first

The bridge uses :class:`MotionSwitcherClient` without blocking: :meth:`poll` sends a
CheckMode request every ``period_s`` and collects replies; :attr:`released` is True only if
a reply younger than ``max_age_s`` named no mode. No reply -> not released (fail safe).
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

from .core.unitree_api import API_CHECK_MODE, API_RELEASE_MODE, Request_, Response_, parse_check_mode

__all__ = ["MotionSwitcherClient", "REQUEST_TOPIC", "RESPONSE_TOPIC", "main"]

REQUEST_TOPIC = "rt/api/motion_switcher/request"
RESPONSE_TOPIC = "rt/api/motion_switcher/response"
# writers reliable (match any reader), readers best effort (match any writer); a few deep, so a
# CheckMode written right after a ReleaseMode does not replace it in a reader's cache
RPC_WRITER_QOS = Qos(Policy.Reliability.Reliable(max_blocking_time=100_000_000), Policy.History.KeepLast(32))
RPC_READER_QOS = Qos(Policy.Reliability.BestEffort, Policy.History.KeepLast(32))
_ids = itertools.count(int(time.time() * 1e3) % (1 << 40))


class MotionSwitcherClient:
    def __init__(self, dp, period_s: float = 0.5, max_age_s: float = 1.5) -> None:
        self.req = DataWriter(dp, Topic(dp, REQUEST_TOPIC, Request_), qos=RPC_WRITER_QOS)
        self.rsp = DataReader(dp, Topic(dp, RESPONSE_TOPIC, Response_), qos=RPC_READER_QOS)
        self.period_s, self.max_age_s = period_s, max_age_s
        self.pending: dict[int, int] = {}  # request id -> api id
        self.mode_name: str | None = None  # last reported mode ("" = released)
        self.last_reply_s: float | None = None
        self.bad_replies = 0
        self.last_error = ""
        self._next_check = 0.0

    def send(self, api_id: int, parameter: str = "") -> int:
        r = Request_(parameter=parameter)
        r.header.identity.id = next(_ids)
        r.header.identity.api_id = api_id
        self.pending[r.header.identity.id] = api_id
        if len(self.pending) > 64:
            self.pending.pop(next(iter(self.pending)))
        self.req.write(r)
        return r.header.identity.id

    def poll(self, now_s: float) -> None:
        if now_s >= self._next_check:
            self._next_check = now_s + self.period_s
            self.send(API_CHECK_MODE)
        try:
            replies = self.rsp.take(N=16)
        except Exception as exc:  # a sample the binding cannot deserialize
            self.bad_replies += 1
            self.last_error = f"undecodable reply: {exc}"
            return
        for s in replies:
            if not isinstance(s, Response_):
                continue  # an InvalidSample: a writer went away
            ident = s.header.identity
            if self.pending.pop(ident.id, None) != API_CHECK_MODE or ident.api_id != API_CHECK_MODE:
                continue  # someone else's reply, or not a CheckMode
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
    a = ap.parse_args(argv)
    link = DdsLink(
        DdsConfig(domain_id=a.domain_id, interface=a.interface, loopback=a.loopback), role="bridge", dry_run=True
    )
    ms = MotionSwitcherClient(link.dp, period_s=0.3)
    t0 = time.monotonic()
    if a.action == "release":
        time.sleep(0.5)  # discovery
        ms.send(API_RELEASE_MODE)
        print("ReleaseMode sent; checking ...", file=sys.stderr)
    while time.monotonic() - t0 < a.timeout_s:
        now = time.monotonic()
        ms.poll(now)
        if ms.last_reply_s is not None and (a.action == "check" or ms.released(now)):
            break
        time.sleep(0.02)
    now = time.monotonic()
    print(ms.describe(now))
    link.close()
    return 0 if ms.released(now) else 1


if __name__ == "__main__":
    sys.exit(main())
