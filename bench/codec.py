"""``tandem bench codec``: the cost of encoding and decoding each message on the real-time path.

Ours: the per-class codec generated from the message's fields (``shared_msgs.encode`` /
``decode``). Baseline, in the same run, interleaved batch by batch on the same messages: the
generic field-by-field code it replaces (``shared_msgs.codec._encode_fields`` /
``_decode_fields``), which does the same checks. Each sample is the thread CPU of a batch of
calls divided by its size [us per call]. The headline is the ``LowState`` decode, the most
frequent one (every 500 Hz state, in the wbc, srb_mpc and the recorder).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from typing import Any

import msgpack
import numpy as np

from bench.harness import emit, machine, stats

__all__ = ["main", "messages"]


def messages() -> dict[str, Any]:
    """One message of each type the stack sends most often, with realistic contents."""
    import shared_msgs as m

    rng = np.random.default_rng(0)
    h = m.Header(stamp_ns=123_456_000_000, seq=61_728, source="sim_bridge")
    n = 25  # knots of the SRB plan
    return {
        "LowState": m.LowState(
            header=h,
            q=rng.normal(size=12),
            dq=rng.normal(size=12),
            tau_est=rng.normal(size=12),
            imu_quat=np.array([1.0, 0, 0, 0]),
            gyro=rng.normal(size=3),
            accel=rng.normal(size=3),
            foot_force=rng.uniform(0, 50, 4),
            tick=61_728,
        ),
        "BaseState": m.BaseState(
            header=h, position=rng.normal(size=3), quat=np.array([1.0, 0, 0, 0]), lin_vel=rng.normal(size=3)
        ),
        "LowCmd": m.LowCmd(header=h, q=rng.normal(size=12), kp=np.full(12, 30.0), kd=np.full(12, 1.0)),
        "SimTruth": m.SimTruth(header=h, position=rng.normal(size=3), quat=np.array([1.0, 0, 0, 0]), tick=61_728),
        "Clock": m.Clock(header=h, tick=61_728, period_ns=2_000_000),
        "LocoPlan": m.LocoPlan(
            header=h,
            base_pos=rng.normal(size=(n, 3)),
            base_rpy=rng.normal(size=(n, 3)),
            base_vel=rng.normal(size=(n, 3)),
            base_omega=rng.normal(size=(n, 3)),
            grf=rng.normal(size=(n, 12)),
            contact=np.ones((n, 4), dtype=np.uint8),
        ),
    }


def _per_call_us(fn: Callable[[], object], batch: int) -> float:
    t0 = time.thread_time_ns()
    for _ in range(batch):
        fn()
    return (time.thread_time_ns() - t0) / batch / 1e3


def _cases(msg: Any, data: bytes) -> dict[str, Callable[[], object]]:
    """The four calls timed for one message: ours and the generic code, each way."""
    import shared_msgs as m
    from shared_msgs.codec import _decode_fields, _encode_fields

    cls = type(msg)
    return {
        "decode": lambda: m.decode(data, cls),
        "decode_generic": lambda: _decode_fields(cls, msgpack.unpackb(data, raw=False), cls.__name__),
        "encode": lambda: m.encode(msg),
        "encode_generic": lambda: _encode_fields(msg),
    }


def run(batches: int = 60, batch: int = 200) -> dict[str, Any]:
    """Per message type: ours and the generic code, encode and decode [us per call, thread CPU]."""
    import shared_msgs as m
    from shared_msgs.codec import _encode_fields

    out: dict[str, Any] = {}
    for name, msg in messages().items():
        data = m.encode(msg)
        if data != _encode_fields(msg):
            raise SystemExit(f"bench codec: the two encoders disagree on {name}")
        cases = _cases(msg, data)
        samples: dict[str, list[float]] = {k: [] for k in cases}
        for fn in cases.values():  # warm-up
            _per_call_us(fn, batch)
        for _ in range(batches):
            for k, fn in cases.items():
                samples[k].append(_per_call_us(fn, batch))
        row: dict[str, Any] = {"bytes": len(data)}
        for k, v in samples.items():
            row[f"{k}_us"] = round(stats(v).median_ms, 2)  # the harness's median of plain numbers [us here]
        row["decode_ratio"] = round(row["decode_generic_us"] / row["decode_us"], 2)
        row["encode_ratio"] = round(row["encode_generic_us"] / row["encode_us"], 2)
        out[name] = row
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="tandem bench codec",
        description="Encode and decode cost of the real-time messages: the generated codec beside the generic one.",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("--batches", type=int, default=60, help="samples per case (default 60)")
    p.add_argument("--batch", type=int, default=200, help="calls per sample (default 200)")
    a = p.parse_args(argv)
    if a.batches < 1 or a.batch < 1:
        p.error("--batches and --batch must be at least 1")
    per_type = run(a.batches, a.batch)
    low = per_type["LowState"]
    result = {
        "median_ms": low["decode_us"] / 1e3,
        "baseline_median_ms": low["decode_generic_us"] / 1e3,
        "ratio": low["decode_ratio"],
        "per_type_us": per_type,
        "machine": machine(),
    }

    def table() -> None:
        cols = f"{'decode':>8s} {'generic':>8s} {'x':>5s}  {'encode':>8s} {'generic':>8s} {'x':>5s}"
        print(f"{'message':10s} {'bytes':>6s} {cols}  [us, thread CPU]")
        for name, r in per_type.items():
            dec = f"{r['decode_us']:8.2f} {r['decode_generic_us']:8.2f} {r['decode_ratio']:5.2f}"
            enc = f"{r['encode_us']:8.2f} {r['encode_generic_us']:8.2f} {r['encode_ratio']:5.2f}"
            print(f"{name:10s} {r['bytes']:6d} {dec}  {enc}")

    emit(result, as_json=a.json, table=table)
    return 0


if __name__ == "__main__":
    sys.exit(main())
