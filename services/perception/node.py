"""The perception node: go2/lidar + go2/base_state in, perception/odometry + obstacles out.

Released at 10 Hz (the LiDAR frame rate). Per release (read, compute, write):

* read: the new ``go2/lidar`` frames (a queue; normally one; a late release in real time finds
  several and registers the newest ``max_frames_per_release``, the older ones skipped and counted in
  health ``skipped_frames``) and the ``go2/base_state``
  messages since the last release (a queue, kept for 1 s); the base_state nearest to a
  frame's end (stamp + frame_period) is its prior. The first base_state ever seen aligns
  the odometry frame with the scenario start pose.
* compute: :class:`~services.perception.core.PerceptionCore` (pure).
* write: ``perception/odometry`` and ``perception/obstacles`` per frame. Without any frame
  for more than two frame periods the node keeps publishing odometry predicted from the
  base_state, flagged ``degraded`` with a growing covariance (bad_input "no_lidar").
"""

from __future__ import annotations

import logging
import time
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from services.common.scenario import load_scenario
from services.runtime import Node, RuntimeConfig
from shared_msgs import topics
from shared_msgs.codec import Header
from shared_msgs.perception import Obstacles, Odometry

from .core import BasePrior, DetectionCfg, FrameResult, MapCfg, OdometryCfg, PerceptionConfig, PerceptionCore
from .core.config import ConfigError
from .core.quality import QualityCfg, Registration, judge, wall_drift
from .core.walls import room_walls

__all__ = [
    "PerceptionNodeCfg",
    "PerceptionNode",
    "newest_frames",
    "prior_from_base_state",
    "obstacles_message",
    "odometry_message",
]

log = logging.getLogger("perception")


@dataclass
class PerceptionNodeCfg:
    """The node's config: the scenario (for the start pose) and the core's settings."""

    scenario: str = ""  # scenario file or shipped name; its robot.start aligns the odometry frame
    rate_hz: float = 10.0  # releases per second (the LiDAR frame rate)
    summary: str = ""  # write a JSON summary (counters, final pose, map) here at stop
    odometry: OdometryCfg = field(default_factory=OdometryCfg)
    detection: DetectionCfg = field(default_factory=DetectionCfg)
    map: MapCfg = field(default_factory=MapCfg)
    quality: QualityCfg = field(default_factory=QualityCfg)
    # a late release (real time, a starved process) registers only the newest frames it finds queued: a
    # backlog registered whole made the next release later still (one release took 4-12 s with 15 frames
    # queued, the odometry seconds old); 0 = every queued frame (the behaviour before). In lockstep a
    # release finds one frame.
    max_frames_per_release: int = 1

    def core_config(self) -> PerceptionConfig:
        od = self.odometry
        if self.scenario:
            x, y, yaw = load_scenario(self.scenario).robot.start
            od.start = (float(x), float(y), float(yaw))
        return PerceptionConfig(odometry=od, detection=self.detection, map=self.map)


def newest_frames(scans: list, cap: int) -> tuple[list, int]:
    """(the frames a release registers, how many it skips): the newest ``cap`` of those queued, in
    arrival order; ``cap`` 0: all of them."""
    if cap <= 0 or len(scans) <= cap:
        return scans, 0
    return scans[-cap:], len(scans) - cap


def prior_from_base_state(bs) -> BasePrior:
    return BasePrior(
        np.array(bs.position, dtype=float),
        np.array(bs.quat, dtype=float),
        np.array(bs.lin_vel, dtype=float),
        np.array(bs.ang_vel, dtype=float),
    )


def odometry_message(
    res: FrameResult, valid_ns: int = 0, reg: Registration | None = None, drift: float = -1.0, quality: str = ""
) -> Odometry:
    """The odometry of one frame; ``quality`` non-empty (core.quality.judge) marks it degraded too."""
    o = res.odometry
    reg = reg or Registration()
    degraded = bool(o.degraded) or bool(quality)
    return Odometry(
        header=Header(),
        x=float(o.x),
        y=float(o.y),
        yaw=float(o.yaw),
        covariance=np.ascontiguousarray(o.covariance, dtype="<f8"),
        degraded=degraded,
        valid_ns=max(0, int(valid_ns)),
        fitness=float(min(1.0, max(-1.0, reg.fitness))),
        correspondences=int(reg.correspondences),
        wall_drift=float(max(-1.0, drift)),
        quality=(o.reason if o.degraded else quality) if degraded else "",
    )


def obstacles_message(res: FrameResult) -> Obstacles:
    tr = res.obstacles
    return Obstacles(
        header=Header(),
        centres=np.array([t.centre for t in tr], dtype="<f8").reshape(-1, 2),
        radii=np.array([t.radius for t in tr], dtype="<f8").reshape(-1),
        ids=np.array([t.id for t in tr], dtype="<i8").reshape(-1),
        confidence=np.array([t.confidence for t in tr], dtype="<f8").reshape(-1),
        walls=np.ascontiguousarray(res.walls, dtype="<f8").reshape(-1, 4),
    )


FRAME_QUEUE = 20  # LiDAR frames kept for a late release (2 s at the L1's 10 Hz)
BASE_HISTORY = 1500  # base states kept (3 s at 500 Hz): the frame queue's span and a second more


class PerceptionNode(Node):
    SERVICE = "perception"

    def __init__(self, cfg: PerceptionNodeCfg, rt: RuntimeConfig, args: object = None):
        super().__init__(rt, name="perception", rate_hz=cfg.rate_hz)
        self.cfg = cfg
        if cfg.max_frames_per_release < 0:
            raise ConfigError(
                f"PerceptionNodeCfg.max_frames_per_release: must be >= 0 (0 = every queued frame), "
                f"got {cfg.max_frames_per_release!r}"
            )
        self.core_cfg = cfg.core_config()
        # a starved release finds up to 2 s of frames queued (it registers every one with
        # max_frames_per_release 0, else the newest); each needs the base states of its own
        # time, so the base-state ring and history reach back further than the oldest queued frame
        # (shorter, and the late frames lose their motion prior and register on a constant-velocity
        # guess)
        self.lidar = self.queue(topics.LIDAR, maxlen=FRAME_QUEUE)
        self.base = self.queue(topics.BASE_STATE, maxlen=BASE_HISTORY, pull=True, at_my_rate=True)
        self.pub_odom = self.publisher(topics.ODOMETRY)
        self.pub_obst = self.publisher(topics.OBSTACLES)
        self._base: deque = deque(maxlen=BASE_HISTORY)  # (stamp_ns, BasePrior)
        self._ref_set = False
        self._last_frame_ns: int | None = None
        self.frames = 0
        self.skipped_frames = 0  # queued frames a late release did not register (max_frames_per_release)
        self._skip_releases = 0
        self.degraded = 0
        self.compute_ms = 0.0
        self._last: FrameResult | None = None
        self.reasons: dict[str, int] = {}
        self.quality: dict[str, int] = {}  # frames degraded by core.quality, by reason
        self._last_why = ""
        self.last_quality: tuple[float, int, float] = (-1.0, 0, -1.0)  # fitness, correspondences, wall drift [m]
        self.map_walls: np.ndarray | None = None  # the scenario room's walls (x1, y1, x2, y2) [m]
        if cfg.scenario:
            w = load_scenario(cfg.scenario).world
            if w.walls:
                self.map_walls = room_walls(w.size)
        # the detector takes them as known walls unless detection.use_map_walls is off
        self.core = PerceptionCore(self.core_cfg, self.map_walls)

    def on_start(self) -> None:
        self.log.info("perception config: %s", self.core_cfg.as_dict())

    def _prior_at(self, t_ns: int) -> BasePrior | None:
        if not self._base:
            return None
        stamp, prior = min(self._base, key=lambda sp: abs(sp[0] - t_ns))
        return prior if abs(stamp - t_ns) <= 50_000_000 else None

    def step(self, t_ns: int) -> None:
        for bs in self.base.drain():
            p = prior_from_base_state(bs)
            if not self._ref_set and p.valid():
                self.core.set_reference(p)
                self._ref_set = True
            self._base.append((bs.header.stamp_ns, p))
        scans = self.lidar.drain()
        scans, skipped = newest_frames(scans, self.cfg.max_frames_per_release)
        if skipped:
            self.skipped_frames += skipped
            self._skip_releases += 1
            if self._skip_releases <= 5 or self._skip_releases % 100 == 0:
                self.log.warning(
                    "release at %.3f s found %d LiDAR frames queued: registering the newest %d (%d skipped so far)",
                    t_ns * 1e-9,
                    len(scans) + skipped,
                    len(scans),
                    self.skipped_frames,
                )
        t0 = time.perf_counter()
        for scan in scans:
            end_ns = scan.header.stamp_ns + int(round(scan.frame_period * 1e9))
            if end_ns > t_ns:
                # the runtime stamps a message with its publication time (the frame end),
                # not the frame start that LidarScan's doc promises: take the stamp as the end
                end_ns = scan.header.stamp_ns
            res = self.core.process(
                scan.points, scan.time_offsets, scan.sensor_in_base, scan.frame_period, self._prior_at(end_ns)
            )
            self._publish(res, end_ns)
            self._last_frame_ns = t_ns
        if (
            not scans
            and self._last_frame_ns is not None
            and self._base
            and t_ns - self._last_frame_ns > 2.5e9 / self.cfg.rate_hz
        ):
            self.core._count("no_lidar")
            est = self.core.odometry.skip(self._base[-1][1], "no_lidar")
            res = FrameResult(est, self.core.map.published(), self.core.map.walls.segments(), None, "no_lidar")
            self._publish(res, self._base[-1][0])
        self.compute_ms = (time.perf_counter() - t0) * 1e3

    def _publish(self, res: FrameResult, valid_ns: int) -> None:
        self.frames += 1
        reg = self.core.odometry.last_registration
        # this frame's wall evidence, not the wall map's: a segment the map keeps from one bad frame
        # (a spurious line 0.27 m off the top wall, seen once) would hold every later frame degraded,
        # and a robot stopped on degraded odometry never moves to see it corrected; a real drift
        # shows in every frame's walls
        seen = res.detections.walls if res.detections is not None else np.zeros((0, 4))
        drift = -1.0 if self.map_walls is None else wall_drift(seen, self.map_walls, self.cfg.quality)
        why = judge(reg, drift, self.cfg.quality)
        self.last_quality = (reg.fitness, reg.correspondences, drift)
        self._last_why = why
        if why:
            self.quality[why] = self.quality.get(why, 0) + 1
        self.degraded += int((res.odometry.degraded and res.odometry.reason != "bootstrap") or bool(why))
        self._last = res
        key = f"{res.odometry.reason or 'registered'}/{res.odometry.guess}"
        self.reasons[key] = self.reasons.get(key, 0) + 1
        self.pub_odom.put(odometry_message(res, valid_ns, reg, drift, why))
        self.pub_obst.put(obstacles_message(res))

    def health_state(self) -> str:
        return (
            "degraded"
            if self._last_why
            or (self._last is not None and self._last.odometry.degraded and self._last.odometry.reason != "bootstrap")
            else "ok"
        )

    def health_detail(self) -> dict:
        return {
            "frames": self.frames,
            "skipped_frames": self.skipped_frames,
            "degraded_frames": self.degraded,
            "odometry": dict(self.reasons),
            "quality_degraded": dict(self.quality),
            "fitness": round(self.last_quality[0], 3),
            "correspondences": self.last_quality[1],
            "wall_drift_m": round(self.last_quality[2], 4),
            "bad_input": dict(self.core.bad_input),
            "tracks": len(self.core.map.tracks),
            "walls": len(self.core.map.walls.walls),
            "compute_ms": round(self.compute_ms, 2),
        }

    def on_stop(self) -> None:
        if self.cfg.summary:
            import json

            r = self._last
            summary = {
                "frames": self.frames,
                "degraded_frames": self.degraded,
                "odometry_reasons": dict(self.reasons),
                "quality_degraded": dict(self.quality),
                "bad_input": dict(self.core.bad_input),
                "bad_messages": getattr(self, "bad_messages", {}),
                "pose": None if r is None else [r.odometry.x, r.odometry.y, r.odometry.yaw],
                "obstacles": []
                if r is None
                else [[float(t.centre[0]), float(t.centre[1]), float(t.radius), int(t.id)] for t in r.obstacles],
                "walls": 0 if r is None else int(len(r.walls)),
            }
            with open(self.cfg.summary, "w") as f:
                json.dump(summary, f)
