"""The safety stage on the runtime: every velocity command, filtered, on the robot.

Released at ``rate_hz`` (default 50 Hz) on the stack clock. Per release (read, compute, write):

* read: the latest ``planner/cmd_vel`` (whoever sent it; max age ``cmd_timeout_ms``),
  ``perception/odometry``, ``perception/obstacles``, ``teleop/command`` (e-stop) and every
  ``go2/base_state`` since the last release (the pose is carried forward with it);
* compute: :class:`~services.safety.core.stage.SafetyStage` (pure);
* write: ``safety/cmd_vel``, what srb_mpc and the kinematic base consume (visible at the
  next release, held for one period).
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from services.common.geometry import yaw_of_quat
from services.common.scenario import load_scenario
from services.runtime import Node, RuntimeConfig
from shared_msgs import topics
from shared_msgs.codec import Header
from shared_msgs.planner import CmdVel

from .core.config import SafetyConfig
from .core.errors import SafetyInputError
from .core.footprint import go2_footprint
from .core.stage import SafetyStage, StageInputs, StageOutput

__all__ = ["SafetyNodeConfig", "SafetyNode", "room_walls"]


@dataclass(frozen=True)
class SafetyNodeConfig:
    scenario: str = ""  # optional scenario: its room's walls join perception's (the map)
    summary: str = ""  # write a JSON summary (counts, smallest barrier value) here at stop
    safety: SafetyConfig = field(default_factory=SafetyConfig)


def room_walls(size_x: float, size_y: float) -> np.ndarray:
    """(4, 4) segments (x1, y1, x2, y2) of the rectangular room [0, size_x] x [0, size_y]."""
    sx, sy = float(size_x), float(size_y)
    return np.array([[0, 0, sx, 0], [sx, 0, sx, sy], [sx, sy, 0, sy], [0, sy, 0, 0]], float)


class SafetyNode(Node):
    SERVICE = "safety"

    def __init__(self, cfg: SafetyNodeConfig, rt: RuntimeConfig) -> None:
        c = cfg.safety
        super().__init__(rt, name="safety", rate_hz=c.rate_hz)
        self.cfg = cfg
        map_walls = None
        if cfg.scenario:
            sc = load_scenario(cfg.scenario)
            if sc.world.walls:
                map_walls = room_walls(*sc.world.size[:2])
        self.core = SafetyStage(c, go2_footprint(c.footprint_length, c.footprint_width), map_walls)
        self.cmd = self.latest(topics.CMD_VEL, max_age_ms=c.cmd_timeout_ms)
        self.odom = self.latest(topics.ODOMETRY, max_age_ms=c.odometry_max_age_ms)
        self.obstacles = self.latest(topics.OBSTACLES, max_age_ms=c.obstacles_max_age_ms)
        self.teleop = self.latest(topics.TELEOP_COMMAND, max_age_ms=200.0)
        self.base = self.queue(topics.BASE_STATE, maxlen=2000, pull=True, at_my_rate=True)
        self.out = self.publisher(topics.SAFE_CMD_VEL)
        self.bad_input: dict[str, int] = {}
        self.sources: dict[str, int] = {}  # commands used, by header.source
        self.last: StageOutput | None = None

    def on_start(self) -> None:
        fp = self.core.footprint
        self.log.info(
            "safety config: %s; footprint x [%.3f, %.3f] m, |y| <= %.3f m, %d circles of r %.3f m",
            asdict(self.cfg),
            fp.rear,
            fp.front,
            fp.half_width,
            len(self.core.circles.offsets),
            self.core.circles.radius,
        )

    def _bad(self, why: str, exc: Exception) -> None:
        if why not in self.bad_input:
            self.log.error("bad input (%s): %s", why, exc)
        self.bad_input[why] = self.bad_input.get(why, 0) + 1

    def _read(self, t_ns: int) -> StageInputs:
        for bs in self.base.drain():
            try:
                self.core.add_base_state(
                    bs.header.stamp_ns, float(bs.position[0]), float(bs.position[1]), yaw_of_quat(bs.quat)
                )
            except SafetyInputError as exc:
                self._bad("base_state", exc)
        c = self.cmd.get()
        tc = self.teleop.get()
        o = self.odom.get()
        ob = self.obstacles.get()
        obs = walls = None
        if ob is not None:
            obs = np.column_stack([np.asarray(ob.centres, float).reshape(-1, 2), np.asarray(ob.radii, float)])
            walls = np.asarray(ob.walls, float).reshape(-1, 4)
        if c is not None:
            self.sources[c.header.source] = self.sources.get(c.header.source, 0) + 1
        return StageInputs(
            t_ns=t_ns,
            command=None if c is None else (float(c.v), float(c.omega), bool(c.stop)),
            command_age_ms=self.cmd.age_ms(),
            estop=bool(tc is not None and tc.estop and self.teleop.fresh()),
            pose=None if o is None else (o.x, o.y, o.yaw),
            pose_valid_ns=0 if o is None else (o.valid_ns or o.header.stamp_ns),
            pose_degraded=bool(o is not None and o.degraded),
            obstacles=obs,
            obstacles_age_ms=self.obstacles.age_ms(),
            walls=walls,
        )

    def step(self, t_ns: int) -> None:
        inp = self._read(t_ns)
        try:
            d = self.core.release(inp)
        except SafetyInputError as exc:  # obstacles or walls perception should never send: stop, say so
            self._bad("obstacles", exc)
            d = self.core._stop("bad_input")
        self.last = d
        c = self.cmd.get()
        mode = "fallback" if d.stop or c is None else c.mode
        self.out.put(CmdVel(header=Header(), v=d.v, omega=d.omega, stop=d.stop, mode=mode))

    def health_state(self) -> str:
        d = self.last
        if d is None or d.action == "pass":
            return "ok"
        return "fallback" if d.stop else "degraded"

    def health_detail(self) -> dict[str, Any]:
        d = self.last
        mh = self.core.min_h
        return {
            "actions": dict(self.core.counts),
            "last": "" if d is None else (d.action + (":" + d.reason if d.reason else "")),
            "min_barrier": None if not math.isfinite(mh) else round(mh, 5),
            "bad_input": dict(self.bad_input),
            "sources": dict(self.sources),
            "filter": "on" if self.cfg.safety.enabled else "off",
        }

    def on_stop(self) -> None:
        if self.cfg.summary:
            with open(self.cfg.summary, "w") as f:
                json.dump({"releases": self.core.releases, **self.health_detail()}, f, indent=1)
