"""``tandem bench transport``: one-way hop latency between two processes over the router.

Two payloads: a ``LowState`` (the 500 Hz message) and a 20,000-point ``LidarScan`` (10 Hz).
Each is sent both through the runtime (``Publisher.put``: stamp, validate, encode; the
receiver's ``LatestInput``: decode and validate) and as a raw ``zenoh put`` of the same
encoded bytes received as bytes, interleaved message by message so both see the same
machine. Latency = receive time - send time on the shared CLOCK_MONOTONIC. The headline is
the runtime's overhead at p99 for the small message (goal: below 100 us).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path
from typing import IO, Any

import numpy as np

from bench.harness import emit, stats
from shared_msgs.topics import Topic

__all__ = ["main"]


def _payloads() -> dict[str, tuple[Topic, Any]]:
    import shared_msgs as m

    small = m.LowState(
        header=m.Header(),
        q=np.linspace(-1, 1, 12),
        dq=np.ones(12),
        tau_est=np.ones(12),
        imu_quat=np.array([1.0, 0, 0, 0]),
        gyro=np.ones(3),
        accel=np.ones(3),
        foot_force=np.ones(4),
    )
    rng = np.random.default_rng(0)
    n = 20_000
    big = m.LidarScan(
        header=m.Header(),
        points=rng.normal(size=(n, 3)).astype("<f4"),
        time_offsets=np.sort(rng.uniform(0, 0.1, n)).astype("<f4"),
        intensity=np.ones(n, dtype="<f4"),
        sensor_in_base=np.array([0.28, 0, 0.1, 1, 0, 0, 0.0]),
    )
    return {"small": (m.topics.LOW_STATE, small), "cloud": (m.topics.LIDAR, big)}


def _receiver(endpoint: str, out: str, counts: dict[str, int]) -> int:
    import zenoh

    from services.runtime import LatestInput, RuntimeConfig, zenoh_config
    from services.runtime.freshness import Admission, ArrivalClock

    s = zenoh.open(zenoh_config(RuntimeConfig(connect=[endpoint])))
    lat: dict[str, list[int]] = {f"{k}_{p}": [] for k in counts for p in ("raw", "runtime", "arrive")}
    subs = []
    for kind, (topic, _) in _payloads().items():
        # the sender stamps monotonic time: the receiver's clock is the same (the runtime's admission of
        # each message on arrival, future/backwards/replay checks included, is part of what is timed)
        clock = ArrivalClock("wall", wall_ns=time.monotonic_ns)
        inp: LatestInput[Any] = LatestInput(topic, lambda *_: None, admission=Admission(clock, 50.0))

        def on_rt(smp: zenoh.Sample, inp: LatestInput[Any] = inp, kind: str = kind) -> None:
            t_in = time.monotonic_ns()
            inp.on_payload(smp.payload.to_bytes())
            msg = inp.get()
            t_out = time.monotonic_ns()
            assert msg is not None, "a valid message was just given to the input"
            lat[f"{kind}_runtime"].append(t_out - msg.header.stamp_ns)
            lat[f"{kind}_arrive"].append(t_in - msg.header.stamp_ns)

        def on_raw(smp: zenoh.Sample, kind: str = kind) -> None:
            now = time.monotonic_ns()
            _ = smp.payload.to_bytes()
            att = smp.attachment
            assert att is not None, "the raw path stamps every message in its attachment"
            lat[f"{kind}_raw"].append(now - int(att.to_bytes().decode()))

        # both paths on Zenoh's receive thread, as the runtime's subscribers are
        subs.append(s.declare_subscriber(f"bench/rt/{kind}", zenoh.handlers.Callback(on_rt, indirect=False)))
        subs.append(s.declare_subscriber(f"bench/raw/{kind}", zenoh.handlers.Callback(on_raw, indirect=False)))
    print("RECEIVER READY", flush=True)
    sys.stdin.readline()  # the sender closes stdin when done
    time.sleep(0.5)
    Path(out).write_text(json.dumps(lat))
    s.close()
    return 0


def _pipe(stream: IO[str] | None) -> IO[str]:
    assert stream is not None, "started with a pipe"
    return stream


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="tandem bench transport", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("--small", type=int, default=2500, help="small messages per path (at 500 Hz)")
    p.add_argument("--clouds", type=int, default=40, help="point clouds per path (at 10 Hz)")
    p.add_argument(
        "--cpu-latency",
        choices=("hold", "off"),
        default="off",
        help="hold the CPUs' wake-up latency at 0 us while measuring (PM QoS, as tandem up --realtime does; "
        "needs root); default off: the machine as it comes",
    )
    p.add_argument("--role", default="sender", help=argparse.SUPPRESS)
    p.add_argument("--endpoint", default="", help=argparse.SUPPRESS)
    p.add_argument("--out", default="", help=argparse.SUPPRESS)
    a = p.parse_args(argv)
    if a.role == "receiver":
        return _receiver(a.endpoint, a.out, {"small": a.small, "cloud": a.clouds})

    import socket
    import tempfile

    import zenoh

    import shared_msgs as m
    from deploy.wakeup import hold_wakeup_latency
    from services.runtime import Publisher, RuntimeConfig, zenoh_config

    wake = hold_wakeup_latency(0) if a.cpu_latency == "hold" else None
    if wake is not None:
        print(f"[bench transport] {wake.message}", file=sys.stderr)
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    ep = f"tcp/127.0.0.1:{port}"
    tmp = Path(tempfile.mkdtemp(prefix="tandem-bench-"))
    router = subprocess.Popen(
        [sys.executable, "-m", "services.runtime.router", "--listen", ep],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    assert "ROUTER READY" in _pipe(router.stdout).readline()
    recv = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "bench.transport",
            "--role",
            "receiver",
            "--endpoint",
            ep,
            "--out",
            str(tmp / "lat.json"),
            "--small",
            str(a.small),
            "--clouds",
            str(a.clouds),
        ],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    assert "RECEIVER READY" in _pipe(recv.stdout).readline()
    s = zenoh.open(zenoh_config(RuntimeConfig(connect=[ep])))
    block = zenoh.CongestionControl.BLOCK
    time.sleep(1.0)
    plan = [("small", a.small, 1 / 500), ("cloud", a.clouds, 1 / 10)]
    payloads = _payloads()
    for kind, count, period in plan:
        topic, msg = payloads[kind]
        zpub = s.declare_publisher(f"bench/rt/{kind}", congestion_control=block, express=True)
        rt_pub: Publisher[Any] = Publisher(topic, zpub, "bench", time.monotonic_ns)
        raw_pub = s.declare_publisher(f"bench/raw/{kind}", congestion_control=block, express=True)
        raw_bytes = m.encode(msg)
        print(f"[bench transport] {kind}: {count} messages per path at {1 / period:g} Hz", file=sys.stderr)
        t_next = time.monotonic()
        for i in range(count):
            t_next += period
            # alternate which path goes first after the pacing sleep, so neither gets the
            # systematically warmer (or colder) network thread
            if i % 2 == 0:
                raw_pub.put(raw_bytes, attachment=str(time.monotonic_ns()).encode())
                time.sleep(period / 4)
                rt_pub.put(msg)  # header.stamp_ns = send time (the bench's stamp function)
            else:
                rt_pub.put(msg)
                time.sleep(period / 4)
                raw_pub.put(raw_bytes, attachment=str(time.monotonic_ns()).encode())
            d = t_next - time.monotonic()
            if d > 0:
                time.sleep(d)
    _pipe(recv.stdin).close()
    recv.wait(timeout=60)
    s.close()
    router.terminate()
    router.wait(timeout=10)
    if wake is not None:
        wake.release()
    lat = json.loads((tmp / "lat.json").read_text())
    res: dict[str, Any] = {}
    for kind in ("small", "cloud"):
        for path in ("runtime", "raw", "arrive"):
            v = lat[f"{kind}_{path}"]
            st = stats(ns / 1e6 for ns in v)  # [ms]; NaN when nothing arrived
            res[f"{kind}_{path}_p50_us"] = 1e3 * st.median_ms
            res[f"{kind}_{path}_p99_us"] = 1e3 * st.p99_ms
            res[f"{kind}_{path}_received"] = len(v)
    overhead_p99 = res["small_runtime_p99_us"] - res["small_raw_p99_us"]
    out = {
        "cpu_wakeup_latency": "off" if wake is None else ("held at 0 us" if wake.granted else wake.message),
        "median_ms": res["small_runtime_p50_us"] / 1e3,
        "p99_ms": res["small_runtime_p99_us"] / 1e3,
        "baseline_median_ms": res["small_raw_p50_us"] / 1e3,
        "baseline_p99_ms": res["small_raw_p99_us"] / 1e3,
        "ratio": res["small_raw_p50_us"] / res["small_runtime_p50_us"],
        "runtime_overhead_p99_us": overhead_p99,
        "runtime_overhead_p50_us": res["small_runtime_p50_us"] - res["small_raw_p50_us"],
        "goal_overhead_p99_us": 100.0,
        **res,
    }

    def table() -> None:
        print(f"{'path':<18}{'p50 [us]':>10}{'p99 [us]':>10}{'received':>10}")
        for kind in ("small", "cloud"):
            for path in ("runtime", "raw"):
                print(
                    f"{kind + ' ' + path:<18}{res[f'{kind}_{path}_p50_us']:>10.1f}{res[f'{kind}_{path}_p99_us']:>10.1f}"
                    f"{res[f'{kind}_{path}_received']:>10d}"
                )
        print(
            f"runtime overhead, small message: p50 {out['runtime_overhead_p50_us']:.1f} us, "
            f"p99 {overhead_p99:.1f} us (goal < 100 us); ratio raw/runtime p50 {out['ratio']:.2f}"
        )

    emit(out, as_json=a.json, table=table)
    return 0


if __name__ == "__main__":
    sys.exit(main())
