"""A Go2 made of Unitree's own SDK code (run in the SDK environment, cyclonedds 0.10.2).

    .venv-unitree/bin/python tests/go2_bridge/unitree_sdk/sdk_robot.py --domain-id 60 --dds-xml "$XML" \\
        --report robot.json

What is the SDK's, unchanged: the message classes (``unitree_sdk2py.idl.unitree_go`` /
``unitree_api``), the DDS channels (``ChannelFactoryInitialize``, ``ChannelPublisher``,
``ChannelSubscriber``), the RPC server (``unitree_sdk2py.rpc.server.Server``, which answers
``rt/api/<service>/request`` on ``.../response`` as the robot's services do) and the CRC
(``unitree_sdk2py.utils.crc.CRC``: its own packing of the C struct and its pure-Python CRC).

What stands in for what the wheel lacks (see :mod:`_sdk`): the compiled CRC library (the pure
Python one is used), and the robot's services themselves: ``motion_switcher`` (CheckMode 1001,
ReleaseMode 1003) and ``sport`` (StandDown 1005) are SDK ``Server`` objects with handlers
written here that model the robot: a mode ``normal`` until ReleaseMode, and a ReleaseMode
while the robot stands is recorded as a violation (the real robot would drop).

The DDS configuration is the one the test passes (``--dds-xml``: loopback, unicast discovery)
in place of the SDK's interface XML; everything else of ``ChannelFactory`` is the SDK's.

rt/lowstate: 500 Hz from a ring of ``--ring`` states prepared at start (the SDK's pure-Python
CRC takes ~9 ms per LowState_, too slow for 500 Hz live), each with its own tick, joint angles,
temperatures and battery values. ``--wrong-state-crc`` publishes every state with its CRC
off by one (a robot whose CRC differs from ours); ``--stand-down-fails N`` answers the first
N StandDown requests with an error status.
rt/lowcmd: every sample is checked: head, level_flag 0xFF, mode 0x01 on all 20 slots, and its
CRC against the SDK's CRC of that sample (computed once per distinct sample content, so a
stream of identical damping commands costs one CRC).
At SIGTERM/SIGINT (or ``--max-s``) the report (JSON) is written.
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import sys
import threading
import time

from _sdk import cyclonedds_version, load_sdk, sdk_crc

MODE_NAME = "normal"


class Robot:
    def __init__(self, a: argparse.Namespace) -> None:
        load_sdk()
        import unitree_sdk2py.core.channel as ch
        from unitree_sdk2py.idl.default import unitree_go_msg_dds__LowState_
        from unitree_sdk2py.idl.unitree_go.msg.dds_ import LowCmd_, LowState_
        from unitree_sdk2py.rpc.server import Server

        self.a = a
        self.lock = threading.Lock()
        self.crc = sdk_crc()
        ch.ChannelConfigHasInterface = a.dds_xml  # the test's loopback configuration (no $__IF_NAME__$ in it)
        ch.ChannelFactoryInitialize(a.domain_id, "lo")
        self.mode = "" if a.released else MODE_NAME
        self.standing = not a.released
        self.stand_down_fails = a.stand_down_fails
        self.requests: list[dict] = []
        self.violations: dict[str, int] = {}
        self.examples: list[str] = []
        self.cmd_n = 0
        self.cmd_crc_fail = 0
        self.cmd_active = 0
        self.cmd_damping = 0
        self.cmd_while_mode = 0
        self.cmd_first_t: float | None = None
        self.cmd_last_q: list[float] | None = None
        self.cmd_last_kp: list[float] | None = None
        self._crc_of: dict[bytes, bool] = {}
        self.t0 = time.monotonic()

        t = time.perf_counter()
        self.ring = [self._state(k, unitree_go_msg_dds__LowState_()) for k in range(a.ring)]
        self.ring_s = time.perf_counter() - t

        self.pub = ch.ChannelPublisher("rt/lowstate", LowState_)
        self.pub.Init()
        self.sub = ch.ChannelSubscriber("rt/lowcmd", LowCmd_)
        self.sub.Init(self._on_cmd, 64)

        self.ms = Server("motion_switcher")
        self.ms._RegistHandler(1001, self._check_mode, False)
        self.ms._RegistHandler(1003, self._release_mode, False)
        self.ms.Start()
        self.sport = Server("sport")
        self.sport._RegistHandler(1005, self._stand_down, False)
        self.sport.Start()

    # -- the robot's state ------------------------------------------------------------------
    def _state(self, k: int, s):
        ph = 2 * math.pi * k / self.a.ring
        s.head = [0xFE, 0xEF]
        s.level_flag = 0xFF
        s.tick = 2 * k
        s.imu_state.quaternion = [math.cos(0.01 * math.sin(ph)), math.sin(0.01 * math.sin(ph)), 0.0, 0.0]
        s.imu_state.gyroscope = [0.01 * math.cos(ph), 0.0, 0.0]
        s.imu_state.accelerometer = [0.0, 0.0, 9.81]
        s.imu_state.temperature = 40
        for i in range(12):
            m = s.motor_state[i]
            m.mode = 0x01
            m.q = [0.0, 0.9, -1.8][i % 3] + 0.02 * math.sin(ph + i)
            m.dq = 0.02 * math.cos(ph + i)
            m.tau_est = 0.1 * math.sin(ph)
            m.temperature = 30 + i
        s.bms_state.soc = 87
        s.power_v = 28.6
        s.power_a = 1.5
        s.foot_force = [20, 21, 22, 23]
        s.crc = self.crc.Crc(s) ^ (1 if self.a.wrong_state_crc else 0)
        return s

    # -- rt/lowcmd --------------------------------------------------------------------------
    def _bad(self, what: str, detail: str) -> None:
        self.violations[what] = self.violations.get(what, 0) + 1
        if len(self.examples) < 10:
            self.examples.append(f"{what}: {detail}")

    def _on_cmd(self, c) -> None:
        key = c.serialize()
        with self.lock:
            self.cmd_n += 1
            if self.cmd_first_t is None:
                self.cmd_first_t = time.monotonic() - self.t0
            if self.mode:
                self.cmd_while_mode += 1
            ok = self._crc_of.get(key)
            if ok is None:
                ok = self._crc_of[key] = self.crc.Crc(c) == c.crc
            if not ok:
                self.cmd_crc_fail += 1
            if list(c.head) != [0xFE, 0xEF]:
                self._bad("head", str(list(c.head)))
            if c.level_flag != 0xFF:
                self._bad("level_flag", hex(c.level_flag))
            if any(m.mode != 0x01 for m in c.motor_cmd):
                self._bad("motor_mode", str([m.mode for m in c.motor_cmd]))
            kp = [m.kp for m in c.motor_cmd[:12]]
            if any(m.kp > 0 for m in c.motor_cmd[:12]):
                self.cmd_active += 1
                self.cmd_last_q = [m.q for m in c.motor_cmd[:12]]
                self.cmd_last_kp = kp
            elif all(m.kd > 0 for m in c.motor_cmd[:12]):
                self.cmd_damping += 1

    # -- services ---------------------------------------------------------------------------
    def _log(self, service: str, api: int, parameter: str) -> None:
        with self.lock:
            self.requests.append(
                {"t": round(time.monotonic() - self.t0, 3), "service": service, "api": api, "parameter": parameter}
            )

    def _check_mode(self, parameter: str):
        self._log("motion_switcher", 1001, parameter)
        return 0, json.dumps({"form": "0", "name": self.mode})

    def _release_mode(self, parameter: str):
        self._log("motion_switcher", 1003, parameter)
        if self.standing:
            self._bad("released_while_standing", "ReleaseMode before StandDown")
        self.mode = ""
        return 0, ""

    def _stand_down(self, parameter: str):
        self._log("sport", 1005, parameter)
        if self.stand_down_fails > 0:  # the sport service cannot lie down now (e.g. mid-motion)
            self.stand_down_fails -= 1
            return 3204, ""
        self.standing = False
        return 0, ""

    # -- run --------------------------------------------------------------------------------
    def run(self, stop: threading.Event) -> dict:
        period = 1.0 / self.a.rate_hz
        n, t_next, t_start = 0, time.monotonic(), time.monotonic()
        while not stop.is_set() and time.monotonic() - t_start < self.a.max_s:
            self.pub.Write(self.ring[n % len(self.ring)])
            n += 1
            t_next += period
            dt = t_next - time.monotonic()
            if dt > 0:
                time.sleep(dt)
            elif dt < -0.1:
                t_next = time.monotonic()  # fell behind: do not burst
        dur = time.monotonic() - t_start
        with self.lock:
            return {
                "cyclonedds": cyclonedds_version(),
                "ring_states": len(self.ring),
                "ring_prepare_s": round(self.ring_s, 3),
                "lowstate_published": n,
                "lowstate_rate_hz": round(n / dur, 1) if dur > 0 else 0.0,
                "wrong_state_crc": self.a.wrong_state_crc,
                "lowcmd_received": self.cmd_n,
                "lowcmd_crc_failures": self.cmd_crc_fail,
                "lowcmd_distinct": len(self._crc_of),
                "lowcmd_active": self.cmd_active,
                "lowcmd_damping": self.cmd_damping,
                "lowcmd_while_sport_mode": self.cmd_while_mode,
                "lowcmd_first_s": self.cmd_first_t,
                "lowcmd_last_active_q": self.cmd_last_q,
                "lowcmd_last_active_kp": self.cmd_last_kp,
                "violations": self.violations,
                "violation_examples": self.examples,
                "requests": self.requests,
                "mode": self.mode,
                "standing": self.standing,
            }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--domain-id", type=int, required=True)
    ap.add_argument("--dds-xml", required=True, help="CycloneDDS XML configuration")
    ap.add_argument("--report", required=True)
    ap.add_argument("--rate-hz", type=float, default=500.0)
    ap.add_argument("--ring", type=int, default=100)
    ap.add_argument("--max-s", type=float, default=120.0)
    ap.add_argument("--released", action="store_true", help="start with no active mode, lying down")
    ap.add_argument("--wrong-state-crc", action="store_true")
    ap.add_argument("--stand-down-fails", type=int, default=0, help="answer the first N StandDown with an error")
    a = ap.parse_args()
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    robot = Robot(a)
    print("SDK ROBOT READY", flush=True)
    rep = robot.run(stop)
    with open(a.report, "w") as f:
        json.dump(rep, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
