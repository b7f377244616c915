"""The Go2 bridge on the runtime: 500 Hz on the wall clock (hardware), same topics as the sim bridge.

Per release (2 ms): read ``go2/low_cmd`` (latest, with its age) and ``teleop/command``
(its e-stop), run :meth:`.bridge.Go2Bridge.tick` (rt/lowstate in, rt/lowcmd out), publish
``go2/low_state``, ``go2/base_state`` (the estimator) and, at 50 Hz while the Go2 remote is
in use, ``teleop/command`` with ``device="go2_remote"``. Health carries the bridge mode and
its counters. At stop the bridge sends 200 ms of damping if it was commanding.
"""

from __future__ import annotations

from services.runtime import Node, RuntimeConfig
from shared_msgs import topics

from .bridge import Go2Bridge
from .config import Go2BridgeConfig
from .core.safety import Mode

__all__ = ["Go2BridgeNode"]


class Go2BridgeNode(Node):
    SERVICE = "go2_bridge"

    def __init__(self, cfg: Go2BridgeConfig, rt: RuntimeConfig):
        super().__init__(rt, name="go2_bridge", rate_hz=500.0, deadline_ms=2.0)
        self.cfg = cfg
        self.bridge = Go2Bridge(cfg)
        self.low_cmd = self.latest(topics.LOW_CMD, max_age_ms=cfg.cmd_timeout_ms)
        self.teleop = self.latest(topics.TELEOP_COMMAND, max_age_ms=500.0)
        self.pub_low = self.publisher(topics.LOW_STATE)
        self.pub_base = self.publisher(topics.BASE_STATE)
        self.pub_teleop = self.publisher(topics.TELEOP_COMMAND)
        self.log.info(
            "go2_bridge: DDS domain %d, interface %r%s%s",
            cfg.domain_id,
            cfg.interface,
            " (loopback)" if cfg.loopback else "",
            " DRY RUN: rt/lowcmd is never published" if cfg.dry_run else "",
        )

    def step(self, t_ns: int) -> None:
        cmd = self.low_cmd.get()
        age = self.low_cmd.age_ms() if cmd is not None else None
        tel = self.teleop.get()
        estop = bool(tel is not None and tel.estop and tel.device != "go2_remote")
        r = self.bridge.tick(t_ns, cmd, age, estop)
        if r.low_state is not None:
            self.pub_low.put(r.low_state)
        if r.base_state is not None:
            self.pub_base.put(r.base_state)
        if r.teleop is not None:
            self.pub_teleop.put(r.teleop)

    def health_detail(self) -> dict:
        return self.bridge.health()

    def health_state(self) -> str:
        d = self.bridge.last_decision
        if d is None or d.mode == Mode.WAIT:
            return "degraded"
        return "ok" if d.mode == Mode.ACTIVE else "fallback"

    def on_stop(self) -> None:
        n = self.bridge.damp_out()
        if n:
            self.log.info("sent %d damping commands at stop", n)
        self.bridge.close()
