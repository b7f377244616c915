"""A fake Go2 on DDS for tests and bench work: publishes rt/lowstate, checks every rt/lowcmd.

    python -m services.go2_bridge.fake_robot --domain-id 42 --loopback --duration-s 5 --report out.json

It is a Go2 hung in the air: 12 joints with inertia and viscous friction driven by the
received motor commands (tau = kp (q_des - q) + kd (dq_des - dq) + tau_ff, clipped to the
Go2's torque limits), IMU level and still, feet unloaded. Every rt/lowcmd sample is checked:
payload length, decodability, CRC (the SDK's crc32_core over the packed struct), head
0xFE 0xEF, level_flag 0xFF (low level), motor mode 0x01 on every slot, finite gains with
kp, kd >= 0, unused slots at the stop values (PosStopF, VelStopF, zero gains and torque);
arrival times give the command rate and the largest gap. The report (JSON) lists counts and
the first violations.

Scripted behaviour: ``--sport-mode-until-s T`` keeps a writer on rt/sportmodestate (the
sport service is running) for T seconds, or until a ReleaseMode request; the fake serves
the motion_switcher service (CheckMode: "normal" while sport mode runs, "" after) unless
``--no-motion-switcher``; ``--malformed-every N`` replaces every N-th state
sample by a malformed one (cycling: wrong CRC, wrong head, garbage, NaN joint angle with a
valid CRC); ``--remote-*`` sets the wireless_remote bytes; ``--remote-estop-at-s`` (or SIGUSR1) holds
the e-stop combination (L2 + B) from then on. SIGTERM ends the run and writes the report.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import time

import numpy as np

from .core.layout import layout_of
from .core.lowlevel import (
    HEAD,
    LEVEL_LOW,
    MODE_SERVO,
    POS_STOP,
    VEL_STOP,
    DecodedLowCmd,
    MotorMap,
    SampleError,
    StateSample,
    decode_lowcmd,
    encode_lowstate,
)
from .core.remote import encode_remote
from .core.unitree_idl import LowCmd_
from .dds import LOWCMD_TOPIC, SPORTSTATE_TOPIC, DdsConfig, DdsLink

_LOWCMD_PAYLOAD = 4 + layout_of(LowCmd_).cdr_size  # header + XCDR1 body (808, a multiple of 4)
TORQUE_LIMITS = np.tile([23.7, 23.7, 45.43], 4)  # [N*m]


class CommandChecker:
    """Checks rt/lowcmd payloads; keeps counts, violations and arrival times."""

    def __init__(self, motor_map: MotorMap | None = None) -> None:
        self.mm = motor_map or MotorMap()
        self.n = 0
        self.ok = 0
        self.damping = 0
        self.active = 0
        self.violations: dict[str, int] = {}
        self.examples: list[str] = []
        self.arrivals: list[float] = []
        self.last: DecodedLowCmd | None = None

    def _bad(self, kind: str, why: str) -> None:
        self.violations[kind] = self.violations.get(kind, 0) + 1
        if len(self.examples) < 20:
            self.examples.append(f"{kind}: {why}")

    def check(self, payload: bytes, t: float):
        self.n += 1
        self.arrivals.append(t)
        if len(payload) != _LOWCMD_PAYLOAD:
            self._bad("length", f"{len(payload)} bytes")
            return None
        try:
            c = decode_lowcmd(payload)
        except SampleError as exc:
            self._bad("decode", str(exc))
            return None
        bad = False
        if not c.crc_ok:
            self._bad("crc", f"{c.crc:#010x} != {c.crc_expected:#010x}")
            bad = True
        if c.head != HEAD:
            self._bad("head", c.head.hex())
            bad = True
        if c.level_flag != LEVEL_LOW:
            self._bad("level_flag", hex(c.level_flag))
            bad = True
        if (c.mode != MODE_SERVO).any():
            self._bad("motor_mode", str(c.mode.tolist()))
            bad = True
        slots = list(self.mm.motor_of_joint)
        for name in ("q", "dq", "tau", "kp", "kd"):
            if not np.isfinite(getattr(c, name)).all():
                self._bad("non_finite", name)
                bad = True
        if (c.kp[slots] < 0).any() or (c.kd[slots] < 0).any():
            self._bad("gains", "negative kp or kd")
            bad = True
        for s in self.mm.unused_slots:
            if not (
                np.float32(c.q[s]) == np.float32(POS_STOP)
                and c.dq[s] == VEL_STOP
                and c.kp[s] == 0
                and c.kd[s] == 0
                and c.tau[s] == 0
            ):
                self._bad("unused_motor", f"slot {s} not at the stop values")
                bad = True
                break
        if bad:
            return None
        self.ok += 1
        if (c.kp[slots] == 0).all() and (c.kd[slots] > 0).all() and (c.tau[slots] == 0).all():
            self.damping += 1
        else:
            self.active += 1
        self.last = c
        return c

    def report(self) -> dict:
        a = np.array(self.arrivals)
        gaps = np.diff(a) * 1e3 if len(a) > 1 else np.zeros(0)
        return {
            "lowcmd_received": self.n,
            "lowcmd_valid": self.ok,
            "lowcmd_damping": self.damping,
            "lowcmd_active": self.active,
            "violations": self.violations,
            "violation_examples": self.examples,
            "rate_hz": float((len(a) - 1) / (a[-1] - a[0])) if len(a) > 1 and a[-1] > a[0] else 0.0,
            "gap_ms_p50": float(np.median(gaps)) if len(gaps) else 0.0,
            "gap_ms_p99": float(np.percentile(gaps, 99)) if len(gaps) else 0.0,
            "gap_ms_max": float(gaps.max()) if len(gaps) else 0.0,
            "first_lowcmd_s": float(a[0]) if len(a) else None,
        }


class HungGo2:
    """Joint dynamics of a Go2 hanging in the air (no contacts)."""

    def __init__(self, q0: np.ndarray, inertia: float = 0.02, friction: float = 0.1) -> None:
        self.q = np.array(q0, float)
        self.dq = np.zeros(12)
        self.tau = np.zeros(12)
        self.inertia, self.friction = inertia, friction

    def step(self, cmd, mm: MotorMap, dt: float) -> None:
        if cmd is not None:
            s = list(mm.motor_of_joint)
            kp, kd = cmd.kp[s], cmd.kd[s]
            q_err = np.where(kp > 0, cmd.q[s] - self.q, 0.0)  # PosStopF: no position loop
            dq_des = np.where(np.abs(cmd.dq[s]) >= VEL_STOP, self.dq, cmd.dq[s])
            self.tau = np.clip(kp * q_err + kd * (dq_des - self.dq) + cmd.tau[s], -TORQUE_LIMITS, TORQUE_LIMITS)
        else:
            self.tau = np.zeros(12)
        for _ in range(4):
            h = dt / 4
            self.dq += h * (self.tau - self.friction * self.dq) / self.inertia
            self.q += h * self.dq


class MotionSwitcherServer:
    """Answers CheckMode ("normal" while the sport service runs, "" after) and ReleaseMode."""

    def __init__(self, dp) -> None:
        from cyclonedds.pub import DataWriter
        from cyclonedds.sub import DataReader
        from cyclonedds.topic import Topic

        from .core.unitree_api import Request_, Response_
        from .motion_switcher import REQUEST_TOPIC, RESPONSE_TOPIC, RPC_READER_QOS, RPC_WRITER_QOS

        self.reader = DataReader(dp, Topic(dp, REQUEST_TOPIC, Request_), qos=RPC_READER_QOS)
        self.writer = DataWriter(dp, Topic(dp, RESPONSE_TOPIC, Response_), qos=RPC_WRITER_QOS)
        self.requests = 0

    def serve(self, sport_active: bool) -> bool:
        """Answer pending requests; True if a ReleaseMode arrived."""
        from .core.unitree_api import API_CHECK_MODE, API_RELEASE_MODE, Request_, Response_

        release = False
        for r in self.reader.take(N=16):
            if not isinstance(r, Request_):
                continue  # an InvalidSample: a client went away
            self.requests += 1
            rsp = Response_()
            rsp.header.identity.id = r.header.identity.id
            rsp.header.identity.api_id = r.header.identity.api_id
            if r.header.identity.api_id == API_CHECK_MODE:
                rsp.data = json.dumps({"form": "0", "name": "normal" if sport_active and not release else ""})
            elif r.header.identity.api_id == API_RELEASE_MODE:
                release = True
            else:
                rsp.header.status.code = 3104  # unsupported API (any non-zero code)
            self.writer.write(rsp)
        return release


def _malformed(k: int, good: StateSample, mm: MotorMap) -> bytes:
    kind = k % 4
    if kind == 0:
        return encode_lowstate(good, mm, corrupt_crc=True)
    if kind == 1:  # wrong head bytes (a truncated sample is refused by the DDS writer itself)
        p = bytearray(encode_lowstate(good, mm))
        p[4:6] = b"\x00\x00"
        return bytes(p)
    if kind == 2:
        return b"\x00\x01\x00\x00" + os.urandom(1176)
    bad = StateSample(**{**vars(good), "q": np.where(np.arange(12) == 3, np.nan, good.q)})
    return encode_lowstate(bad, mm)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m services.go2_bridge.fake_robot", description=__doc__.split("\n\n")[0])
    ap.add_argument("--domain-id", type=int, default=0)
    ap.add_argument("--interface", default="")
    ap.add_argument("--loopback", action="store_true", help="DDS on 127.0.0.1 only")
    ap.add_argument("--duration-s", type=float, default=10.0)
    ap.add_argument("--rate-hz", type=float, default=500.0)
    ap.add_argument("--report", default="", help="write the JSON report here (default: stdout)")
    ap.add_argument("--sport-mode-until-s", type=float, default=0.0, help="sport service runs for this long")
    ap.add_argument("--no-motion-switcher", action="store_true", help="do not serve rt/api/motion_switcher")
    ap.add_argument("--malformed-every", type=int, default=0)
    ap.add_argument("--remote-buttons", default="", help="e.g. L1 or L1+R1")
    ap.add_argument("--remote-ly", type=float, default=0.0)
    ap.add_argument("--remote-rx", type=float, default=0.0)
    ap.add_argument("--remote-estop-at-s", type=float, default=-1.0)
    ap.add_argument("--foot-force", type=float, default=0.0, help="constant foot force reading")
    a = ap.parse_args(argv)
    stop = {"flag": False}
    signal.signal(signal.SIGTERM, lambda *_: stop.__setitem__("flag", True))
    signal.signal(signal.SIGINT, lambda *_: stop.__setitem__("flag", True))
    estop_now = {"flag": False}
    signal.signal(signal.SIGUSR1, lambda *_: estop_now.__setitem__("flag", True))  # hold L2 + B from now on

    mm = MotorMap()
    link = DdsLink(DdsConfig(domain_id=a.domain_id, interface=a.interface, loopback=a.loopback), role="robot")
    sport = None
    if a.sport_mode_until_s > 0:
        from cyclonedds.pub import DataWriter
        from cyclonedds.topic import Topic

        from .core.unitree_idl import LowState_

        # stands in for the sport service's writer; the bridge's check is type-agnostic (discovery)
        sport = DataWriter(link.dp, Topic(link.dp, SPORTSTATE_TOPIC, LowState_))
    ms = None if a.no_motion_switcher else MotionSwitcherServer(link.dp)
    checker = CommandChecker(mm)
    robot = HungGo2(np.tile([0.0, 1.2, -2.6], 4))
    dt = 1.0 / a.rate_hz
    buttons = tuple(b for b in a.remote_buttons.split("+") if b)
    t0 = time.perf_counter()
    k = 0
    malformed_sent = 0
    sport_released_at = None
    last_cmd = None
    writers_seen = 0
    while not stop["flag"]:
        t = time.perf_counter() - t0
        if t >= a.duration_s:
            break
        if ms is not None and ms.serve(sport is not None) and sport is not None:
            a.sport_mode_until_s = t  # ReleaseMode received
        if sport is not None and t >= a.sport_mode_until_s:
            sport.__del__()  # deletes the DDS writer (the entity registry keeps it alive otherwise)
            sport = None
            sport_released_at = t
        for p in link.take_raw():
            c = checker.check(p, time.perf_counter() - t0)
            if c is not None:
                last_cmd = c
        robot.step(last_cmd, mm, dt)
        if k % 50 == 0:
            writers_seen = max(writers_seen, len(link.writers_on(LOWCMD_TOPIC)))
        b = buttons + (("L2", "B") if estop_now["flag"] or 0 <= a.remote_estop_at_s <= t else ())
        s = StateSample(
            q=robot.q,
            dq=robot.dq,
            tau_est=robot.tau,
            foot_force=np.full(4, a.foot_force),
            tick=int(t * 1000),
            wireless_remote=encode_remote(b, ly=a.remote_ly, rx=a.remote_rx),
        )
        if a.malformed_every and k % a.malformed_every == a.malformed_every - 1:
            link.write_raw(_malformed(malformed_sent, s, mm))
            malformed_sent += 1
        else:
            link.write_raw(encode_lowstate(s, mm))
        k += 1
        nxt = t0 + k * dt
        delay = nxt - time.perf_counter()
        if delay > 0:
            time.sleep(delay)
    rep = checker.report()
    rep.update(
        {
            "lowcmd_writers_seen": writers_seen,
            "lowstate_sent": k,
            "malformed_sent": malformed_sent,
            "sport_released_at_s": sport_released_at,
            "final_q": robot.q.tolist(),
            "final_dq": robot.dq.tolist(),
            "duration_s": time.perf_counter() - t0,
        }
    )
    txt = json.dumps(rep)
    if a.report:
        with open(a.report, "w") as f:
            f.write(txt)
    else:
        print(txt)
    link.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
