"""Runtime configuration shared by every service: Zenoh session, clock mode, robot name."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Literal

from shared_msgs.errors import TandemError

if TYPE_CHECKING:
    import zenoh

__all__ = ["RuntimeConfig", "zenoh_config", "DEFAULT_ROUTER", "RuntimeConfigError"]

DEFAULT_ROUTER = "tcp/127.0.0.1:7447"


class RuntimeConfigError(TandemError, ValueError):
    """Bad runtime options (endpoint, mode, config file)."""


@dataclass
class RuntimeConfig:
    """How a service joins the stack."""

    robot: str = "go2"  # key prefix tandem/<robot>/ so several stacks share a LAN
    connect: list[str] = field(default_factory=lambda: [DEFAULT_ROUTER])  # Zenoh endpoints
    zenoh_config: str = ""  # Zenoh JSON5 config file (TLS, auth, access control); overrides connect
    # client: every message goes through the router, one FIFO path per source (what the
    # lockstep barrier relies on, and the same topology on one machine as on a LAN);
    # peer: direct peer links learned by gossip through the router.
    zenoh_mode: Literal["peer", "client"] = "client"
    # lockstep: follow `clock` with the logical-execution-time barrier (simulation default);
    # follow: follow `clock` as it comes, no barrier (sim --realtime);
    # wall: pace on the wall clock (hardware).
    clock: Literal["lockstep", "follow", "wall"] = "lockstep"
    tick_ns: int = 2_000_000  # stack tick [ns] (wall mode; in sim the master's Clock says)
    health_period_s: float = 1.0  # wall-clock period of health messages [s]
    # a received stamp further ahead of the receiver's stack time at arrival is rejected
    # (services/runtime/freshness.py): real time [ms of wall time], lockstep [ms of stack time]
    future_tolerance_ms: float = 50.0
    lockstep_lead_ms: float = 2000.0
    log_level: str = "INFO"
    # clock master only
    clock_master: bool = False
    expect: list[str] = field(default_factory=list)  # services the lockstep master waits for
    duration_s: float = 0.0  # master: stop after this much stack time (0 = run until stopped)
    join_timeout_s: float = 60.0  # master: give up if expected services have not joined [s wall]

    def validate(self) -> None:
        if self.clock not in ("lockstep", "follow", "wall"):
            raise RuntimeConfigError(f"clock: {self.clock!r} is not one of lockstep, follow, wall")
        if self.zenoh_mode not in ("peer", "client"):
            raise RuntimeConfigError(f"zenoh_mode: {self.zenoh_mode!r} is not one of peer, client")
        for ep in self.connect:
            if "/" not in ep or ep.split("/", 1)[0] not in ("tcp", "udp", "tls", "quic", "unixsock-stream", "ws"):
                raise RuntimeConfigError(f"connect: {ep!r} is not a Zenoh endpoint like tcp/HOST:PORT")
        if not self.robot or "/" in self.robot or "*" in self.robot:
            raise RuntimeConfigError(f"robot: {self.robot!r} must be a plain name (no '/' or '*')")
        for name in ("future_tolerance_ms", "lockstep_lead_ms"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and 0 <= v <= 60_000):
                raise RuntimeConfigError.out_of_range(name, v, 0, 60_000, "ms")
        if self.zenoh_config and not Path(self.zenoh_config).is_file():
            raise RuntimeConfigError(f"zenoh_config: file {self.zenoh_config!r} not found")


def zenoh_config(rt: RuntimeConfig) -> zenoh.Config:
    """A zenoh.Config connected to the router(s), multicast scouting off.

    With ``zenoh_config`` set, that file is loaded as is (TLS, user/password authentication,
    access control and the endpoints live there); ``connect`` and ``zenoh_mode`` are not used.
    """
    import zenoh

    if rt.zenoh_config:
        try:
            loaded: zenoh.Config = zenoh.Config.from_file(rt.zenoh_config)
        except zenoh.ZError as exc:
            raise RuntimeConfigError(f"zenoh_config {rt.zenoh_config!r}: {exc}") from None
        return loaded
    conf: zenoh.Config = zenoh.Config()
    conf.insert_json5("mode", json.dumps(rt.zenoh_mode))
    conf.insert_json5("connect/endpoints", json.dumps(list(rt.connect)))
    conf.insert_json5("scouting/multicast/enabled", "false")
    return conf
