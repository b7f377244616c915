"""Viewer node: the stack live in Foxglove, over Foxglove's WebSocket protocol (foxglove-sdk).

One more Zenoh subscriber, outside the lockstep barrier (paced by the wall clock), so it never
holds a control loop back: each Zenoh callback only keeps the newest payload of its key (a
newer one replaces it, counted as ``superseded``) and returns; at each 10 Hz release of wall
time the node decodes the newest message of every key, turns it into Foxglove messages
(:class:`~services.viewer.core.ViewerCore`) and logs them to the WebSocket server, whose
per-client queue drops the oldest message when a client is slow (foxglove-sdk's
``message_backlog_size``). Undecodable payloads and messages the core cannot draw are counted
as bad messages in health, never fatal.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from typing import Any
from urllib.parse import urlsplit

import zenoh

import shared_msgs
from services.common.scenario import Scenario
from services.runtime import Node, RuntimeConfig
from shared_msgs import topics
from shared_msgs.errors import TandemError

from .core import TOPICS_IN, ViewerCore, ViewerCoreConfig, ViewerInputError, log_out, open_channels

__all__ = ["ViewerConfig", "ViewerNode", "ViewerConfigError", "parse_ws_url"]

DEFAULT_URL = "ws://127.0.0.1:8765"


class ViewerConfigError(TandemError, ValueError):
    """A viewer setting that cannot be used (the message names it)."""


@dataclass
class ViewerConfig:
    listen: str = DEFAULT_URL  # where the Foxglove WebSocket server listens: ws://HOST:PORT
    scenario: str = ""  # the room, the cylinders, d_th and the goal
    rate_hz: float = 10.0  # releases of wall time: the newest message of every topic is drawn
    lidar_hz: float = 5.0  # point clouds at most this often [Hz of stack time]
    truth_hz: float = 20.0  # the sim's truth pose at most this often
    room_every_s: float = 2.0  # the static scene again this often, for clients that connect later [s]
    backlog: int = 256  # messages queued per client before the oldest is dropped


def parse_ws_url(url: str, flag: str = "--listen") -> tuple[str, int]:
    """``ws://HOST:PORT`` -> (host, port); anything else raises :class:`ViewerConfigError`."""
    u = urlsplit(url)
    try:
        port = u.port
    except ValueError:
        port = None
    if u.scheme != "ws" or not u.hostname or port is None or u.path not in ("", "/"):
        raise ViewerConfigError(f"{flag}: {url!r} is not ws://HOST:PORT (e.g. {DEFAULT_URL})")
    return u.hostname, port


class ViewerNode(Node):
    SERVICE = "viewer"

    def __init__(self, cfg: ViewerConfig, rt: RuntimeConfig):
        self.host, self.port = parse_ws_url(cfg.listen)
        if not cfg.rate_hz > 0:
            raise ViewerConfigError(f"--rate-hz: {cfg.rate_hz!r} is not a positive rate")
        super().__init__(rt, name="viewer", rate_hz=cfg.rate_hz)
        self.cfg = cfg
        self.scenario: Scenario | None = None
        if cfg.scenario:
            from services.common.scenario import load_scenario

            self.scenario = load_scenario(cfg.scenario)
        self.core = ViewerCore(self.scenario, ViewerCoreConfig(lidar_hz=cfg.lidar_hz, truth_hz=cfg.truth_hz))
        self._lock = threading.Lock()
        self._newest: dict[str, bytes] = {}  # key -> newest payload not drawn yet
        self.received: dict[str, int] = {}
        self.superseded = 0  # payloads replaced by a newer one before they were drawn (dropped)
        self.drawn = 0  # Foxglove messages logged
        self._subs: list[Any] = []
        self._server: Any = None
        self._ctx: Any = None
        self._channels: dict[str, Any] = {}
        self._room_at = 0.0
        self._last_t = 0
        self._prefix = f"{topics.PREFIX}/{rt.robot}/"
        self._serve()  # before the bus: a port already taken is refused at once, with its reason

    def _serve(self) -> None:
        import foxglove

        ctx = self._ctx = foxglove.Context()  # kept: the channels close with their context
        self._channels = open_channels(ctx)
        try:
            self._server = foxglove.start_server(
                name=f"tandem {self.rt.robot}",
                host=self.host,
                port=self.port,
                context=ctx,
                message_backlog_size=self.cfg.backlog,
            )
        except Exception as exc:  # the port is taken, the address is not this machine's: say so and stop
            raise ViewerConfigError(f"cannot serve Foxglove on {self.cfg.listen}: {exc}") from None
        self.log.info("Foxglove WebSocket server on ws://%s:%d", self.host, self._server.port)

    def on_start(self) -> None:
        def on_sample(smp: zenoh.Sample) -> None:  # Zenoh's receive thread: keep the newest, return
            key = str(smp.key_expr)
            payload = smp.payload.to_bytes()
            with self._lock:
                if key in self._newest:
                    self.superseded += 1
                self._newest[key] = payload
                self.received[key] = self.received.get(key, 0) + 1

        def on_clock(smp: zenoh.Sample) -> None:  # the clock master's stop clock ends the viewer too
            try:
                if shared_msgs.decode(smp.payload.to_bytes(), shared_msgs.Clock).stop and not self.stopping:
                    self.log.info("the clock master ended the run")
                    self.request_stop()
            except shared_msgs.DecodeError:
                self._count_bad(str(smp.key_expr), "undecodable clock")

        # the recorder's (1 Hz) and the planner's (10 Hz) release clocks carry the stop too: cheap to hear
        for rate in ("1", "10"):
            k = self._prefix + f"clock/hz/{rate}"
            self._subs.append(self.session.declare_subscriber(k, zenoh.handlers.Callback(on_clock, indirect=False)))
        for t in TOPICS_IN:
            k = self._prefix + (t + "/*" if t == "health" else t)
            self._subs.append(self.session.declare_subscriber(k, zenoh.handlers.Callback(on_sample, indirect=False)))

    @property
    def server_port(self) -> int:
        return int(self._server.port) if self._server is not None else 0

    def step(self, t_ns: int) -> None:
        with self._lock:
            batch, self._newest = self._newest, {}
        now = time.monotonic()
        if now - self._room_at >= self.cfg.room_every_s:
            self._room_at = now
            self.drawn += log_out(self._channels, self.core.room(self.core_time()))
        # the sim's truth before the odometry, so that the newest of both shows together
        for key in sorted(batch, key=lambda k: (not k.endswith("/sim/truth"), k)):
            name = key[len(self._prefix) :]
            if name == f"health/{self.name}":  # our own, stamped on the wall clock: not the stack's time
                continue
            cls = _topic_type(name)
            if cls is None:
                self._count_bad(name, "not a topic the viewer draws")
                continue
            try:
                msg = shared_msgs.decode(batch[key], cls)
            except shared_msgs.DecodeError as exc:
                self._count_bad(name, f"undecodable: {exc}")
                continue
            try:
                outs = self.core.feed(name, msg)
            except ViewerInputError as exc:
                self._count_bad(name, str(exc))
                continue
            self.drawn += log_out(self._channels, outs)
            if not name.startswith("health/"):
                self._last_t = max(self._last_t, msg.header.stamp_ns)

    def core_time(self) -> int:
        """The newest stack time seen [ns] (the static scene's stamp)."""
        return self._last_t

    def on_stop(self) -> None:
        for s in self._subs:
            try:
                s.undeclare()
            except Exception:
                pass
        self._subs = []
        if self._server is not None:
            self._server.stop()
            self._server = None

    def health_detail(self) -> dict[str, Any]:
        with self._lock:
            received = sum(self.received.values())
            superseded = self.superseded
        return {
            "listen": self.cfg.listen,
            "received": received,
            "superseded": superseded,
            "drawn": self.drawn,
            "rejected": dict(self.core.rejected),
        }


def _topic_type(name: str) -> type[Any] | None:
    for t in topics.ALL:
        if t.name == name:
            return t.type
    if name.startswith("health/") and name.count("/") == 1:
        return shared_msgs.Health
    return None
