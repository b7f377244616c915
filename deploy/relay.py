"""An impairment relay: a TCP proxy that delays, holds back and cuts the link it carries.

For trying the stack on a bad link where the kernel's netem is not available. Between the
workstation and the robot's router::

    python -m deploy.relay --listen 127.0.0.1:27100 --target 127.0.0.1:27101 \\
        --delay-ms 50 --delay-fraction 0.2 --extra-delay-ms 200 --cut 8:2 --cut 16:2

Every chunk read from one side is written to the other ``delay_ms`` later; a fraction
``delay_fraction`` of the chunks (drawn from a seeded generator) is held ``extra_delay_ms``
more; during a cut (``AT:DURATION`` seconds after the relay started) nothing is forwarded
either way and what arrives is held until the cut ends (TCP keeps the connection, as over a
link that drops out for a few seconds), or, with ``--cut-mode reset``, every connection is
closed at the cut and new ones are refused until it ends. With ``--control stdin`` a line
``cut SECONDS`` cuts the link at once (for a caller that decides when, e.g. once the stack
runs). The byte stream stays in order, as TCP's does: a chunk never overtakes an earlier one,
so one held chunk delays those behind it.

The scheduling (``Impairment``, ``Direction``) is pure and testable without sockets; the
asyncio proxy (``serve``) only applies it. ``RELAY READY`` on stdout once listening; on
SIGINT/SIGTERM it stops and prints its counters as one JSON line (``--stats FILE`` too).
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import math
import random
import signal
import sys
import time
from dataclasses import dataclass, field

from shared_msgs.errors import TandemError

__all__ = ["Impairment", "Direction", "Cut", "RelayError", "parse_cut", "serve", "main"]


class RelayError(TandemError, ValueError):
    """A relay setting out of range (names the flag and the value)."""


@dataclass(frozen=True)
class Cut:
    """The link is down from ``at_s`` for ``duration_s`` [s after the relay started]."""

    at_s: float
    duration_s: float

    @property
    def end_s(self) -> float:
        return self.at_s + self.duration_s


def parse_cut(text: str) -> Cut:
    """``AT:DURATION`` in seconds, e.g. ``8:2``."""
    at, sep, dur = text.partition(":")
    try:
        if not sep:
            raise ValueError
        c = Cut(float(at), float(dur))
    except ValueError:
        raise RelayError(f"--cut {text!r}: expected AT:DURATION in seconds, e.g. 8:2") from None
    if not (0.0 <= c.at_s < 1e6 and 0.0 < c.duration_s < 1e6):
        raise RelayError(f"--cut {text!r}: AT must be in [0, 1e6) s and DURATION in (0, 1e6) s")
    return c


@dataclass
class Impairment:
    """What the relay does to a chunk arriving at time t [s since the relay started]."""

    delay_ms: float = 0.0
    delay_fraction: float = 0.0
    extra_delay_ms: float = 0.0
    cuts: tuple[Cut, ...] = ()
    seed: int = 0
    rng: random.Random = field(init=False, repr=False)

    def __post_init__(self) -> None:
        for name, v, hi in (("delay-ms", self.delay_ms, 60e3), ("extra-delay-ms", self.extra_delay_ms, 60e3)):
            if not (0.0 <= v <= hi):
                raise RelayError(f"--{name} {v!r}: must be in [0, {hi:g}] ms")
        if not (0.0 <= self.delay_fraction <= 1.0):
            raise RelayError(f"--delay-fraction {self.delay_fraction!r}: must be in [0, 1]")
        self.cuts = tuple(sorted(self.cuts, key=lambda c: c.at_s))
        self.rng = random.Random(self.seed)

    def add_cut(self, at_s: float, duration_s: float) -> Cut:
        """A cut decided while running (``--control stdin``: a line ``cut SECONDS`` cuts now)."""
        if not (0.0 < duration_s < 1e6) or not math.isfinite(at_s):
            raise RelayError(f"cut of {duration_s!r} s at {at_s!r} s: the duration must be in (0, 1e6) s")
        c = Cut(at_s, duration_s)
        self.cuts = tuple(sorted((*self.cuts, c), key=lambda k: k.at_s))
        return c

    def cut_at(self, t: float) -> Cut | None:
        """The cut the link is in at time t, if any."""
        for c in self.cuts:
            if c.at_s <= t < c.end_s:
                return c
        return None

    def link_up_at(self, t: float) -> float:
        """The first time >= t at which the link is up (cuts may follow each other)."""
        c = self.cut_at(t)
        while c is not None:
            t = c.end_s
            c = self.cut_at(t)
        return t

    def plan(self, t_arrival: float) -> tuple[float, bool]:
        """(time this chunk may leave, whether it was one of the extra-delayed), ignoring order.

        A chunk arriving in a cut waits for its end; a chunk whose departure falls in a cut
        waits for the cut's end too (it was on the wire when the link dropped).
        """
        extra = self.delay_fraction > 0 and self.rng.random() < self.delay_fraction
        t = self.link_up_at(t_arrival) + (self.delay_ms + (self.extra_delay_ms if extra else 0.0)) / 1e3
        return self.link_up_at(t), extra


@dataclass
class Direction:
    """One direction of one connection: keeps the stream in order."""

    imp: Impairment
    last_release: float = float("-inf")
    chunks: int = 0
    bytes: int = 0
    extra_delayed: int = 0
    held_by_cut: int = 0

    def schedule(self, t_arrival: float, n_bytes: int) -> float:
        """When the chunk arriving at t_arrival is written: its plan, never before the previous chunk."""
        if self.imp.cut_at(t_arrival) is not None:
            self.held_by_cut += 1
        t, extra = self.imp.plan(t_arrival)
        self.extra_delayed += int(extra)
        self.chunks += 1
        self.bytes += n_bytes
        self.last_release = max(t, self.last_release)
        return self.last_release

    def counters(self) -> dict[str, int]:
        return {
            "chunks": self.chunks,
            "bytes": self.bytes,
            "extra_delayed": self.extra_delayed,
            "held_by_cut": self.held_by_cut,
        }


def _host_port(text: str, flag: str) -> tuple[str, int]:
    host, sep, port = text.rpartition(":")
    if text.startswith("tcp/"):
        host, sep, port = text[4:].rpartition(":")
    try:
        p = int(port)
        if not sep or not (0 < p < 65536):
            raise ValueError
    except ValueError:
        raise RelayError(f"{flag} {text!r}: expected HOST:PORT (or tcp/HOST:PORT)") from None
    return host.strip("[]") or "127.0.0.1", p


@dataclass
class _Stats:
    connections: int = 0
    refused_in_cut: int = 0
    reset_by_cut: int = 0
    up: dict[str, int] = field(default_factory=dict)  # client -> target
    down: dict[str, int] = field(default_factory=dict)  # target -> client

    def add(self, d: dict[str, int], c: dict[str, int]) -> None:
        for k, v in c.items():
            d[k] = d.get(k, 0) + v


async def serve(
    listen: tuple[str, int],
    target: tuple[str, int],
    imp: Impairment,
    stop: asyncio.Event,
    ready: asyncio.Event | None = None,
    reset_on_cut: bool = False,
    control_stdin: bool = False,
) -> dict[str, object]:
    """Run the relay until ``stop`` is set; returns its counters."""
    loop = asyncio.get_running_loop()
    t0 = loop.time()
    stats = _Stats()
    live: set[asyncio.Task[None]] = set()

    def now() -> float:
        return loop.time() - t0

    async def pump(reader: asyncio.StreamReader, writer: asyncio.StreamWriter, d: Direction) -> None:
        q: asyncio.Queue[tuple[float, bytes] | None] = asyncio.Queue()

        async def send() -> None:
            while True:
                item = await q.get()
                if item is None:
                    break
                t_out, data = item
                wait = t_out - now()
                if wait > 0:
                    await asyncio.sleep(wait)
                writer.write(data)
                await writer.drain()

        sender = asyncio.create_task(send())
        try:
            while True:
                data = await reader.read(65536)
                if not data:
                    break
                q.put_nowait((d.schedule(now(), len(data)), data))
        finally:
            q.put_nowait(None)
            with contextlib.suppress(Exception):
                await sender
            writer.close()

    async def handle(cr: asyncio.StreamReader, cw: asyncio.StreamWriter) -> None:
        if reset_on_cut and imp.cut_at(now()) is not None:
            stats.refused_in_cut += 1
            cw.close()
            return
        try:
            tr, tw = await asyncio.open_connection(*target)
        except OSError:
            cw.close()
            return
        stats.connections += 1
        up, down = Direction(imp), Direction(imp)
        task = asyncio.current_task()
        assert task is not None
        live.add(task)  # type: ignore[arg-type]
        try:
            await asyncio.gather(pump(cr, tw, up), pump(tr, cw, down), return_exceptions=True)
        except asyncio.CancelledError:
            stats.reset_by_cut += int(imp.cut_at(now()) is not None)
            for w in (cw, tw):
                w.transport.abort()
        finally:
            live.discard(task)  # type: ignore[arg-type]
            stats.add(stats.up, up.counters())
            stats.add(stats.down, down.counters())

    async def cutter() -> None:  # --cut-mode reset: close every connection as a cut starts
        for c in imp.cuts:
            wait = c.at_s - now()
            if wait > 0:
                await asyncio.sleep(wait)
            for t in list(live):
                t.cancel()

    async def control() -> None:  # lines on stdin: "cut SECONDS" cuts the link now
        reader = asyncio.StreamReader()
        await loop.connect_read_pipe(lambda: asyncio.StreamReaderProtocol(reader), sys.stdin)
        while line := await reader.readline():
            parts = line.decode(errors="replace").split()
            try:
                if len(parts) != 2 or parts[0] != "cut":
                    raise RelayError(f"control line {line!r}: expected 'cut SECONDS'")
                c = imp.add_cut(now(), float(parts[1]))
                print(f"CUT {c.at_s:.3f} {c.duration_s:g}", flush=True)
                if reset_on_cut:
                    for t in list(live):
                        t.cancel()
            except (RelayError, ValueError) as exc:
                print(f"relay: {exc}", file=sys.stderr, flush=True)

    server = await asyncio.start_server(handle, *listen)
    cut_task = asyncio.create_task(cutter()) if reset_on_cut else None
    ctl_task = asyncio.create_task(control()) if control_stdin else None
    if ready is not None:
        ready.set()
    try:
        await stop.wait()
    finally:
        server.close()
        for t in list(live):
            t.cancel()
        await asyncio.sleep(0)
        for task in (cut_task, ctl_task):
            if task is not None:
                task.cancel()
    return {
        "connections": stats.connections,
        "refused_in_cut": stats.refused_in_cut,
        "reset_by_cut": stats.reset_by_cut,
        "client_to_target": stats.up,
        "target_to_client": stats.down,
        "seconds": round(now(), 3),
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m deploy.relay", description=__doc__.split("\n\n")[0])
    p.add_argument("--listen", required=True, help="HOST:PORT the relay accepts on")
    p.add_argument("--target", required=True, help="HOST:PORT it connects each client to")
    p.add_argument("--delay-ms", type=float, default=0.0, help="delay of every chunk, each way [ms]")
    p.add_argument("--delay-fraction", type=float, default=0.0, help="fraction of chunks delayed more [0..1]")
    p.add_argument("--extra-delay-ms", type=float, default=200.0, help="the extra delay of those [ms]")
    p.add_argument("--cut", action="append", default=[], metavar="AT:DURATION", help="link down [s], repeatable")
    p.add_argument("--cut-mode", choices=("hold", "reset"), default="hold", help="hold data or close connections")
    p.add_argument("--seed", type=int, default=0, help="seed of the delayed-chunk draw")
    p.add_argument("--control", choices=("none", "stdin"), default="none", help="stdin: a line 'cut S' cuts now")
    p.add_argument("--stats", default="", help="also write the counters to this JSON file at the end")
    a = p.parse_args(argv)
    try:
        imp = Impairment(
            a.delay_ms, a.delay_fraction, a.extra_delay_ms, tuple(parse_cut(c) for c in a.cut), seed=a.seed
        )
        listen, target = _host_port(a.listen, "--listen"), _host_port(a.target, "--target")
    except RelayError as exc:
        print(f"relay: error: {exc}", file=sys.stderr)
        return 2

    async def run() -> dict[str, object]:
        stop, ready = asyncio.Event(), asyncio.Event()
        loop = asyncio.get_running_loop()
        for s in (signal.SIGINT, signal.SIGTERM):
            loop.add_signal_handler(s, stop.set)
        task = asyncio.create_task(
            serve(
                listen, target, imp, stop, ready, reset_on_cut=a.cut_mode == "reset", control_stdin=a.control == "stdin"
            )
        )
        await asyncio.wait([task, asyncio.create_task(ready.wait())], return_when=asyncio.FIRST_COMPLETED)
        if task.done():
            return task.result()
        print("RELAY READY", flush=True)
        return await task

    t0 = time.monotonic()
    try:
        out = asyncio.run(run())
    except OSError as exc:
        print(f"relay: error: cannot listen on {a.listen}: {exc}", file=sys.stderr)
        return 2
    out["wall_s"] = round(time.monotonic() - t0, 3)
    line = json.dumps(out)
    print(line, flush=True)
    if a.stats:
        with open(a.stats, "w") as f:
            f.write(line + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
