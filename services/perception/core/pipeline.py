"""One perception frame: validate, deskew, KISS-ICP, detect, update the map."""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .config import ConfigError, PerceptionConfig
from .detection import FrameDetections, band_points, detect_in_band
from .obstacle_map import ObstacleMap, Track
from .odometry import BasePrior, LidarOdometry, OdometryEstimate
from .scan import BadScan, PreparedScan, prepare_scan

__all__ = ["FrameResult", "PerceptionCore"]


@dataclass
class FrameResult:
    odometry: OdometryEstimate
    obstacles: list[Track]  # published tracks (confidence >= publish_confidence)
    walls: NDArray[np.float64]  # (K, 4) wall segments x0 y0 x1 y1, odometry frame [m]
    detections: FrameDetections | None  # this frame's raw detections (None if skipped)
    bad_input: str  # "" or the reason the scan was skipped


class PerceptionCore:
    """The pure perception pipeline; one call of :meth:`process` per LiDAR frame."""

    def __init__(self, cfg: PerceptionConfig | None = None, map_walls: ArrayLike | None = None):
        """``map_walls`` (K, 4): the room's walls x0 y0 x1 y1 in the odometry frame, when the scenario
        gives them (``walls.room_walls``); used unless ``cfg.detection.use_map_walls`` is off."""
        self.cfg = cfg or PerceptionConfig()
        mw = None if map_walls is None else np.asarray(map_walls, dtype=float)
        if mw is not None and (mw.ndim != 2 or mw.shape[1] != 4 or not np.isfinite(mw).all()):
            raise ConfigError(f"map_walls: expected finite (K, 4) segments x0 y0 x1 y1, got shape {mw.shape}")
        self.map_walls = mw if self.cfg.detection.use_map_walls and mw is not None and len(mw) else None
        self.odometry = LidarOdometry(self.cfg.odometry)
        self.map = ObstacleMap(self.cfg.map, self.cfg.detection, self.map_walls)
        self.rng = np.random.default_rng(self.cfg.detection.seed)
        self.bad_input: dict[str, int] = {}
        self.frames = 0
        self._window: deque[NDArray[np.float64]] = deque(maxlen=self.cfg.detection.accumulate_frames)

    def set_reference(self, prior: BasePrior) -> None:
        """The base_state at the scenario start (see :meth:`LidarOdometry.set_reference`)."""
        self.odometry.set_reference(prior)

    def _count(self, reason: str) -> None:
        self.bad_input[reason] = self.bad_input.get(reason, 0) + 1

    def odometry_step(
        self,
        points: ArrayLike,
        time_offsets: ArrayLike,
        sensor_in_base: ArrayLike,
        frame_period: float,
        prior: BasePrior | None,
    ) -> tuple[OdometryEstimate, PreparedScan | None, str]:
        """Validate and register a frame; bad input is counted and skipped (degraded pose)."""
        self.frames += 1
        if prior is not None and not prior.valid():
            self._count("base_state")
            prior = None
        c = self.cfg.odometry
        try:
            scan = prepare_scan(
                points,
                time_offsets,
                sensor_in_base,
                frame_period,
                c.min_range,
                c.max_range,
                c.min_points,
                self.odometry.deskew_twist(prior, float(frame_period)),
            )
        except BadScan as e:
            self._count(e.reason)
            return self.odometry.skip(prior, f"bad_scan:{e.reason}"), None, e.reason
        return self.odometry.register(scan, prior), scan, ""

    def detection_step(self, est: OdometryEstimate, scan: PreparedScan) -> FrameDetections:
        """Detect in the registered frame and fold the detections into the map."""
        R, t = est.pose[:3, :3], est.pose[:3, 3]
        world = scan.points @ R.T + t
        sensor_xy = (est.pose @ scan.sensor_in_base)[:2, 3]
        band, found = band_points(world, self.cfg.detection)
        self._window.append(band)
        stacked = np.vstack(list(self._window))
        current = np.zeros(len(stacked), dtype=bool)
        current[len(stacked) - len(band) :] = True
        det = detect_in_band(
            stacked, current, sensor_xy, self.cfg.detection, self.map.walls.segments(), self.rng, self.map_walls
        )
        det.ground_found = found
        self.map.update(det.circles, det.walls, sensor_xy, det.band_points)
        return det

    def process(
        self,
        points: ArrayLike,
        time_offsets: ArrayLike,
        sensor_in_base: ArrayLike,
        frame_period: float,
        prior: BasePrior | None = None,
    ) -> FrameResult:
        """One LiDAR frame (LidarScan arrays) and the base_state at its end -> odometry and obstacles."""
        est, scan, bad = self.odometry_step(points, time_offsets, sensor_in_base, frame_period, prior)
        det = None
        if scan is not None and not (est.degraded and est.reason == "icp_rejected"):
            det = self.detection_step(est, scan)
        return FrameResult(est, self.map.published(), self.map.walls.segments(), det, bad)
