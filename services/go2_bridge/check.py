"""``tandem go2 check``: a read-only bring-up check on the robot's network, before anything moves.

    tandem go2 check --interface eth0            # the Go2 on its wired network, DDS domain 0
    tandem go2 check --loopback --domain-id 60   # a test robot on this machine

It listens for ``--seconds`` (3) from the first sample (waiting up to ``--discovery-s``, 10,
for it) and prints a table and a verdict: DDS discovery of
``rt/lowstate`` (writers, their type name), whether the writer's type information equals the
bridge's (the hash announced in discovery; a mismatch means no sample will ever flow), the
samples' decoding and CRC, their rate, battery and motor temperatures, the motion_switcher's
mode, other writers on ``rt/lowcmd``, and the remote (e-stop combination, buttons).

**Nothing is ever commanded**: no ``rt/lowcmd`` writer is created (the robot cannot even
discover one); the only request sent is the motion_switcher's CheckMode query, as the bridge's
dry run sends it. Exit status 0 if no row FAILs, 1 otherwise.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass, field
from typing import Any

__all__ = ["Row", "CheckReport", "run_check", "battery_row", "temperature_row", "main"]

RATE_NOMINAL_HZ = 500.0
TEMP_WARN_C = 70  # motor temperature worth a look before a session [degC]
TEMP_FAIL_C = 90
SOC_WARN = 20  # [%]


@dataclass
class Row:
    item: str
    value: str
    status: str  # OK | WARN | FAIL | INFO
    note: str = ""


@dataclass
class CheckReport:
    rows: list[Row] = field(default_factory=list)
    facts: dict[str, Any] = field(default_factory=dict)

    def add(self, item: str, value: Any, status: str, note: str = "") -> None:
        self.rows.append(Row(item, str(value), status, note))

    @property
    def failed(self) -> list[Row]:
        return [r for r in self.rows if r.status == "FAIL"]

    def verdict(self) -> str:
        if self.failed:
            return "FAIL: do not run the bridge: " + "; ".join(f"{r.item}: {r.note or r.value}" for r in self.failed)
        warn = [r for r in self.rows if r.status == "WARN"]
        s = "OK: the robot's low-level interface answers as the bridge expects; next: the dry run (docs/hardware.md)"
        if warn:
            s += "; look at: " + "; ".join(f"{r.item} ({r.note or r.value})" for r in warn)
        return s

    def table(self) -> str:
        w = max(len(r.item) for r in self.rows) if self.rows else 10
        v = min(44, max((len(r.value) for r in self.rows), default=10))
        out = [f"{'check':<{w}}  {'value':<{v}}  status  note", "-" * (w + v + 20)]
        out += [f"{r.item:<{w}}  {r.value:<{v}}  {r.status:<6}  {r.note}" for r in self.rows]
        return "\n".join(out)


def battery_row(soc: int, volt: float) -> Row:
    low = soc < SOC_WARN
    return Row("battery", f"{soc} % ({volt:.1f} V)", "WARN" if low else "OK", f"below {SOC_WARN} %" if low else "")


def temperature_row(temps: list[int]) -> Row:
    hot = max(temps)
    st = "OK" if hot < TEMP_WARN_C else ("WARN" if hot < TEMP_FAIL_C else "FAIL")
    note = "" if st == "OK" else f"hot (WARN from {TEMP_WARN_C} C, FAIL from {TEMP_FAIL_C} C)"
    return Row("motor temperatures", f"max {hot} C (motor {temps.index(hot)})", st, note)


def _hash_of(type_id: Any) -> str | None:
    try:
        return bytes(type_id.value).hex()
    except (AttributeError, TypeError):
        return None


def run_check(
    domain_id: int = 0, interface: str = "", loopback: bool = False, seconds: float = 3.0, discovery_s: float = 10.0
) -> CheckReport:
    """Listen on the robot's DDS domain for ``seconds`` from the first sample and judge what was seen (read-only).

    No sample within ``discovery_s``: the rows say so (nothing discovered, no samples)."""
    from .core.layout import layout_of
    from .core.lowlevel import MotorMap, SampleError, StateCrcError, decode_lowstate
    from .core.remote import RemoteError, decode_remote
    from .core.unitree_idl import LowState_
    from .dds import LOWCMD_TOPIC, LOWSTATE_TOPIC, DdsConfig, DdsLink
    from .motion_switcher import MotionSwitcherClient

    rep = CheckReport()
    link = DdsLink(DdsConfig(domain_id=domain_id, interface=interface, loopback=loopback), role="bridge", dry_run=True)
    if link.writer is not None:  # read-only: no rt/lowcmd writer may exist
        raise RuntimeError("tandem go2 check: the DDS link has an rt/lowcmd writer")
    ms = MotionSwitcherClient(link.dp, period_s=0.5)
    lay = layout_of(LowState_)
    ix = lay.index
    n = crc_bad = other_bad = 0
    last_err = ""
    t_first = t_last = None
    last_flat: tuple | None = None
    last_remote: bytes | None = None
    t0 = time.monotonic()
    t_window: float | None = None  # the listening window starts with the first sample (after discovery)
    try:
        while True:
            now = time.monotonic()
            if (t_window is None and now - t0 > discovery_s) or (t_window is not None and now - t_window > seconds):
                break
            ms.poll(now)
            for payload in link.take_raw(256):
                t_window = now if t_window is None else t_window
                try:
                    s = decode_lowstate(payload, MotorMap(), check_crc=True)
                except StateCrcError as exc:
                    crc_bad += 1
                    last_err = str(exc)
                    continue
                except SampleError as exc:
                    other_bad += 1
                    last_err = str(exc)
                    continue
                n += 1
                t_first = now if t_first is None else t_first
                t_last = now
                last_flat = lay.unpack_cdr(payload)
                last_remote = s.wireless_remote
            time.sleep(0.005)
        writers = [p for p in link._pubs.read(N=512, condition=link._alive) if p.topic_name == LOWSTATE_TOPIC]
        lowcmd_writers = len(link.writers_on(LOWCMD_TOPIC))
        now = time.monotonic()
        mode, ms_ok = ms.mode_name, ms.last_reply_s is not None and now - ms.last_reply_s <= ms.max_age_s
    finally:
        link.close()

    # discovery and types
    rep.add("rt/lowstate writers", len(writers), "OK" if writers else "FAIL", "" if writers else "none discovered")
    want_name = "unitree_go::msg::dds_::LowState_"
    names = sorted({w.type_name for w in writers})
    if writers:
        ok = names == [want_name]
        rep.add("type name", ", ".join(names), "OK" if ok else "FAIL", "" if ok else f"expected {want_name}")
    info = LowState_.__idl__.get_type_info()
    ours = bytes(info.complete.typeid_with_size.type_id.value).hex()
    theirs = sorted({h for h in (_hash_of(w.type_id) for w in writers) if h})
    if writers:
        if not theirs:
            rep.add("type information", "not announced", "WARN", "the writer announces no XTypes type id")
        elif theirs == [ours]:
            rep.add("type information", ours[:12] + "...", "OK", "the writer's type hash equals the bridge's")
        else:
            rep.add("type information", ", ".join(h[:12] + "..." for h in theirs), "FAIL", f"the bridge's is {ours}")
    rep.facts.update(type_hash_ours=ours, type_hash_theirs=theirs, type_names=names)

    # samples, CRC, rate
    total = n + crc_bad + other_bad
    rep.add(
        "samples",
        f"{total} in {seconds:g} s",
        "OK" if n else "FAIL",
        "" if n else ("none valid" if total else f"no sample within {discovery_s:g} s"),
    )
    if crc_bad:
        rep.add(
            "CRC",
            f"{crc_bad} of {total} wrong",
            "FAIL",
            "the robot's state CRC differs from the bridge's: the bridge will refuse to arm",
        )
    elif n:
        rep.add("CRC", f"{n} of {total} valid", "OK")
    if other_bad:
        rep.add("malformed", other_bad, "FAIL", last_err)
    rate = 0.0
    if n > 1 and t_first is not None and t_last is not None and t_last > t_first:
        rate = (n - 1) / (t_last - t_first)
    if n:
        st = "OK" if rate >= 0.8 * RATE_NOMINAL_HZ else "WARN"
        rep.add("rate", f"{rate:.0f} Hz", st, "" if st == "OK" else f"the Go2 publishes {RATE_NOMINAL_HZ:g} Hz")
    rep.facts.update(samples=n, crc_failures=crc_bad, malformed=other_bad, rate_hz=rate, last_error=last_err)

    # battery, temperatures (from the newest valid sample)
    if last_flat is not None:
        soc = int(last_flat[ix["bms_state.soc"]])
        volt = float(last_flat[ix["power_v"]])
        temps = [int(last_flat[ix[f"motor_state[{i}].temperature"]]) for i in range(12)]
        rep.rows += [battery_row(soc, volt), temperature_row(temps)]
        rep.facts.update(soc=soc, power_v=volt, motor_temperatures=temps)

    # motion switcher, other controllers, remote
    if not ms_ok:
        rep.add("motion_switcher", "no answer", "WARN", "CheckMode unanswered: the bridge will not arm")
    elif mode:
        rep.add("motion_switcher", f"mode {mode!r}", "INFO", "sport mode active: release it before arming")
    else:
        rep.add("motion_switcher", "no active mode", "INFO", "sport mode released: the legs are limp")
    rep.facts["motion_switcher_mode"] = mode if ms_ok else None
    rep.add(
        "rt/lowcmd writers",
        lowcmd_writers,
        "OK" if lowcmd_writers == 0 else "WARN",
        ""
        if lowcmd_writers == 0
        else "another rt/lowcmd writer (a controller, a running bridge): a bridge started now will not arm",
    )
    rep.facts["lowcmd_writers"] = lowcmd_writers
    if last_remote is not None:
        try:
            r = decode_remote(last_remote)
            estop = {"L2", "B"} <= r.buttons
            pressed = sorted(r.buttons)
            rep.add(
                "remote",
                "idle" if r.idle else ("buttons " + "+".join(pressed) if pressed else "sticks moved"),
                "WARN" if estop else "OK",
                "e-stop combination (L2+B) held" if estop else "",
            )
            rep.facts["remote_idle"] = r.idle
        except RemoteError as exc:
            rep.add("remote", "undecodable", "WARN", str(exc))
    return rep


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="tandem go2 check", description=__doc__.split("\n\n")[0])
    ap.add_argument("--interface", default="", help='NIC on the robot\'s network (e.g. "eth0"); "" = Cyclone\'s choice')
    ap.add_argument("--domain-id", type=int, default=0, help="the Go2's DDS domain (0)")
    ap.add_argument("--loopback", action="store_true", help="DDS on 127.0.0.1 only (a test robot on this machine)")
    ap.add_argument("--seconds", type=float, default=3.0, help="how long to listen from the first sample [s]")
    ap.add_argument("--discovery-s", type=float, default=10.0, help="how long to wait for the first sample [s]")
    a = ap.parse_args(argv)
    rep = run_check(a.domain_id, a.interface, a.loopback, a.seconds, a.discovery_s)
    print(rep.table())
    print()
    print("verdict: " + rep.verdict())
    return 1 if rep.failed else 0


if __name__ == "__main__":
    sys.exit(main())
