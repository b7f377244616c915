"""Toy services for testing the runtime: a clock master and rate-R services.

A toy service publishes one counter message per release on ``toy/<name>`` and records,
for every release, what it consumed from the other toy topics (producer, producer's
release tick, visibility stamp). At stop it writes that log as JSON to ``--record FILE``
together with a SHA-256 digest of it, so tests can check logical execution time exactly and
compare runs.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import time
from dataclasses import dataclass
from typing import Any

from shared_msgs import Header
from shared_msgs.codec import f64, i64, message, text
from shared_msgs.topics import Topic

from .cli import service_main
from .config import RuntimeConfig
from .node import Node

__all__ = ["ToyMsg", "ToyService", "ToyMaster", "main"]


@message("ToyMsg")
class ToyMsg:
    header: Header
    producer: str = text()
    release_tick: int = i64(0)
    value: float = f64(0.0)


def toy_topic(name: str) -> Topic:
    return Topic(f"toy/{name}", ToyMsg, 0)


@dataclass
class ToyCfg:
    name: str = "toy"
    rate_hz: float = 10.0
    deadline_ms: float = 0.0  # 0: next release
    listen: str = ""  # comma-separated toy names to consume
    work_ms: float = 0.0  # busy work per release [ms] (wall time; must not change results)
    record: str = ""  # write the consumption log here at stop


class _Toy(Node):
    """What both toys do: publish a counter per release and log what they consumed."""

    def __init__(self, cfg: ToyCfg, rt: RuntimeConfig, rate_hz: float, master: bool) -> None:
        deadline_ms = None if master else (cfg.deadline_ms or None)
        super().__init__(rt, name=cfg.name, rate_hz=rate_hz, deadline_ms=deadline_ms, clock_master=master)
        self.cfg = cfg
        self.out = self.publisher(toy_topic(cfg.name))
        self.ins = {n: self.latest(toy_topic(n)) for n in cfg.listen.split(",") if n}
        self.log_rows: list[list[Any]] = []  # [tick, {producer: [release tick, stamp ns, value] | None}]

    def step(self, t_ns: int) -> None:
        if self.cfg.work_ms > 0:
            t_end = time.perf_counter() + self.cfg.work_ms / 1e3
            while time.perf_counter() < t_end:
                pass
        seen: dict[str, list[Any] | None] = {}
        for n, inp in self.ins.items():
            m = inp.get()
            seen[n] = None if m is None else [m.release_tick, m.header.stamp_ns, m.value]
        self.log_rows.append([self.tick, seen])
        self.out.put(ToyMsg(header=Header(), producer=self.name, release_tick=self.tick, value=float(self.tick) * 0.5))

    def on_stop(self) -> None:
        if self.cfg.record:
            blob = json.dumps(self.log_rows, sort_keys=True)
            with open(self.cfg.record, "w") as f:
                json.dump(
                    {
                        "service": self.name,
                        "rows": self.log_rows,
                        "digest": hashlib.sha256(blob.encode()).hexdigest(),
                        "deadline_misses": self.deadline_misses,
                        "bad_messages": self.bad_messages,
                    },
                    f,
                )


class ToyService(_Toy):
    """A follower of rate ``cfg.rate_hz``."""

    def __init__(self, cfg: ToyCfg, rt: RuntimeConfig) -> None:
        super().__init__(cfg, rt, cfg.rate_hz, master=False)


class ToyMaster(_Toy):
    """A 500 Hz clock master with no physics: publishes a tick counter on toy/<name>."""

    def __init__(self, cfg: ToyCfg, rt: RuntimeConfig) -> None:
        rt.clock_master = True
        super().__init__(cfg, rt, 1e9 / rt.tick_ns, master=True)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    master = "--master" in argv
    if master:
        argv.remove("--master")

    def extra(p: argparse.ArgumentParser) -> None:
        p.add_argument("--master", action="store_true", help="run as the clock master")

    def overrides(a: argparse.Namespace) -> dict[str, Any]:
        return {"clock_master": True} if master else {}

    def make_node(cfg: ToyCfg, rt: RuntimeConfig, _args: argparse.Namespace) -> Node:
        return ToyMaster(cfg, rt) if master else ToyService(cfg, rt)

    return service_main(
        make_node,
        ToyCfg,
        argv,
        name="runtime.toy",
        description="Toy service for runtime tests.",
        extra_args=extra,
        runtime_overrides=overrides,
    )


if __name__ == "__main__":
    sys.exit(main())
