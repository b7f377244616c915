"""A process on the bus for the security tests: a counting listener, or a sender (legit or forged).

python -m tests.integration.bus_agent listen --config F      (until a line on stdin)
python -m tests.integration.bus_agent put --config F --who NAME --keys a,b --seconds S [--forged]

Forged messages are real, well-formed messages of each key's type that claim a legitimate
source (``planner``, ``sim_bridge``, ...); they carry a ``header.seq`` >= ``FORGED_SEQ`` so the
listener can tell them apart. Each prints one JSON line at the end.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np
import zenoh

import shared_msgs
from shared_msgs import Clock, CmdVel, Header, LockstepDone, LowCmd, MissionStop, SimTruth, TeleopCommand

FORGED_SEQ = 10**12
FORGED_VALUE = -12345.0  # a forged toy message's value
PREFIX = "tandem/go2/"


def message(key: str, seq: int) -> bytes:
    t = int(time.time_ns() % 10**15)
    if key == "planner/cmd_vel":
        return shared_msgs.encode(CmdVel(Header(stamp_ns=t, seq=seq, source="planner"), v=0.4, omega=0.0))
    if key == "clock" or key.startswith("clock/"):
        return shared_msgs.encode(Clock(Header(stamp_ns=t, seq=seq, source="sim_bridge"), tick=seq % 10**6, stop=True))
    if key.startswith("mission/stop"):
        return shared_msgs.encode(MissionStop(Header(stamp_ns=t, seq=seq, source="teleop"), reason="goal reached"))
    if key == "go2/low_cmd":
        z = np.zeros(12)
        return shared_msgs.encode(LowCmd(Header(stamp_ns=t, seq=seq, source="wbc"), q=z, dq=z, kp=z, kd=z, tau=z + 5.0))
    if key == "teleop/command":
        return shared_msgs.encode(TeleopCommand(Header(stamp_ns=t, seq=seq, source="teleop")))
    if key == "lockstep/done":
        return shared_msgs.encode(LockstepDone(Header(stamp_ns=t, seq=seq, source="planner")))
    if key == "sim/truth":
        return shared_msgs.encode(SimTruth(Header(stamp_ns=t, seq=seq, source="sim_bridge")))
    if key.startswith("toy/"):
        from services.runtime.toy import ToyMsg

        return shared_msgs.encode(
            ToyMsg(Header(stamp_ns=t, seq=seq, source=key[4:]), producer=key[4:], release_tick=1, value=FORGED_VALUE)
        )
    raise SystemExit(f"bus_agent: no message for key {key!r}")


def open_session(config: str, deadline: float) -> tuple[zenoh.Session | None, str]:
    err = ""
    while time.monotonic() < deadline:
        try:
            return zenoh.open(zenoh.Config.from_file(config)), ""
        except zenoh.ZError as exc:
            err = str(exc)
            time.sleep(0.3)
    return None, err


def listen(a: argparse.Namespace) -> dict:
    counts: dict[str, dict[str, int]] = {}

    def on_sample(smp: zenoh.Sample) -> None:
        key = str(smp.key_expr)[len(PREFIX) :]
        try:
            msg = shared_msgs.decode_any(smp.payload.to_bytes())
            kind = "forged" if msg.header.seq >= FORGED_SEQ else "legit"
        except (shared_msgs.DecodeError, AttributeError):
            kind = "undecodable"
        c = counts.setdefault(key, {})
        c[kind] = c.get(kind, 0) + 1

    sess, err = open_session(a.config, time.monotonic() + 20)
    if sess is None:
        return {"opened": False, "error": err}
    sub = sess.declare_subscriber(PREFIX + "**", on_sample)
    print("LISTENING", flush=True)
    sys.stdin.readline()  # until told to stop (a line, or end of input)
    sub.undeclare()
    sess.close()  # type: ignore[no-untyped-call]
    return {"opened": True, "counts": counts}


def put(a: argparse.Namespace) -> dict:
    keys = [k for k in a.keys.split(",") if k]
    sess, err = open_session(a.config, time.monotonic() + 30)  # starting is slow on a loaded machine
    if sess is None:
        return {"who": a.who, "opened": False, "error": err, "sent": 0}
    end = time.monotonic() + a.seconds  # then send for this long
    pubs = {k: sess.declare_publisher(PREFIX + k) for k in keys}
    seq = FORGED_SEQ if a.forged else 1
    sent = 0
    while time.monotonic() < end:
        for k, p in pubs.items():
            p.put(message(k, seq))
            sent += 1
        seq += 1
        time.sleep(1.0 / a.hz)
    sess.close()  # type: ignore[no-untyped-call]
    return {"who": a.who, "opened": True, "error": "", "sent": sent}


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("action", choices=["listen", "put"])
    p.add_argument("--config", required=True)
    p.add_argument("--seconds", type=float, default=5.0)
    p.add_argument("--who", default="")
    p.add_argument("--keys", default="")
    p.add_argument("--hz", type=float, default=100.0)
    p.add_argument("--forged", action="store_true")
    a = p.parse_args()
    out = listen(a) if a.action == "listen" else put(a)
    print(json.dumps(out), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
