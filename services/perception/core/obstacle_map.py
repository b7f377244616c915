"""Persistent obstacle map in the odometry frame: association, refit, confidence, merge, forget.

Each track keeps the cluster points of every frame it was detected in (up to
``max_track_points``, newest kept) and refits its circle on all of them, so the estimate
improves as the robot sees the cylinder from more sides. Confidence rises on a detection
(c += g (1 - c)) and falls only on *negative evidence*: rays of the current frame that
pass through the track's disc and return beyond it (the obstacle is gone). Occluded or
out-of-view tracks keep their confidence and are forgotten after ``forget_after_frames``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .circle_fit import fit_circle
from .config import DetectionCfg, MapCfg
from .detection import CircleDetection
from .walls import WallMap

__all__ = ["Track", "ObstacleMap"]


@dataclass
class Track:
    id: int
    centre: NDArray[np.float64]  # (2,) [m]
    radius: float  # [m]
    confidence: float  # [0, 1]
    points: NDArray[np.float64]  # (M, 2) accumulated [m]
    hits: int
    first_frame: int
    last_frame: int
    rms: float = 0.0
    confirmed: bool = True  # published only when confirmed (see MapCfg.confirm_min_span)


class ObstacleMap:
    """Cylinder tracks and wall segments, updated once per frame."""

    def __init__(self, cfg: MapCfg, det: DetectionCfg, map_walls: NDArray[np.float64] | None = None):
        self.cfg = cfg
        self.det = det
        # the room's walls given by the scenario (None: map-free); a track on or behind one is dropped
        # and a first detection needs no confirmation (MapCfg.confirm_min_span guards against wall
        # pieces seen before their wall is found, which known walls exclude by themselves)
        self.map_walls = (
            np.asarray(map_walls, float).reshape(-1, 4)
            if det.use_map_walls and map_walls is not None and len(map_walls)
            else None
        )
        self.tracks: list[Track] = []
        self.walls = WallMap(cfg.wall_merge_angle_deg, cfg.wall_merge_distance, cfg.wall_merge_gap)
        self._next_id = 0
        self.frame = -1
        self.stats = {"created": 0, "merged": 0, "forgotten": 0, "wall_dropped": 0}

    # -- helpers -----------------------------------------------------------------------
    def _refit(self, t: Track) -> None:
        fit = fit_circle(t.points, None, self.det.radius_prior, self.det.radius_prior_weight, init=(t.centre, t.radius))
        if fit.ok and self.det.min_radius <= fit.radius <= self.det.max_radius and fit.rms <= 2 * self.det.max_fit_rms:
            t.centre, t.radius, t.rms = fit.centre, fit.radius, fit.rms

    def _new(self, d: CircleDetection) -> None:
        c = self.cfg
        t = Track(
            self._next_id, d.centre.copy(), d.radius, c.hit_gain, d.points.copy(), 1, self.frame, self.frame, d.rms
        )
        t.confirmed = self.map_walls is not None or d.span >= c.confirm_min_span
        self.tracks.append(t)
        self._next_id += 1
        self.stats["created"] += 1

    def _see_through(self, t: Track, sensor_xy: NDArray[np.float64], band: NDArray[np.float64]) -> int:
        """Rays that cross the inner disc (0.7 r) of a track and return beyond it."""
        if len(band) == 0:
            return 0
        rel = t.centre - sensor_xy
        dc = float(np.linalg.norm(rel))
        if dc < 1e-6:
            return 0
        v = band - sensor_xy
        rng = np.linalg.norm(v, axis=1)
        u = v / np.maximum(rng, 1e-9)[:, None]
        along = u @ rel
        perp = np.abs(u[:, 0] * rel[1] - u[:, 1] * rel[0])
        return int(np.sum((along > 0) & (perp < 0.7 * t.radius) & (rng > dc + t.radius)))

    # -- the update --------------------------------------------------------------------
    def update(
        self,
        circles: list[CircleDetection],
        walls: NDArray[np.float64],
        sensor_xy: NDArray[np.float64],
        band_points: NDArray[np.float64],
    ) -> None:
        """Fold one frame's detections (odometry frame) into the map."""
        c = self.cfg
        self.frame += 1
        self.walls.add(walls)
        hit: set[int] = set()
        pairs: list[tuple[float, int, int]] = []
        for i, d in enumerate(circles):
            for j, t in enumerate(self.tracks):
                dist = float(np.linalg.norm(d.centre - t.centre))
                if dist <= c.gate:
                    pairs.append((dist, i, j))
        used_d: set[int] = set()
        for _dist, i, j in sorted(pairs):
            if i in used_d or j in hit or len(circles[i].points) == 0:
                continue
            used_d.add(i)
            hit.add(j)
            t = self.tracks[j]
            t.points = np.vstack([t.points, circles[i].points])[-c.max_track_points :]
            t.hits += 1
            t.confirmed = True
            t.last_frame = self.frame
            t.confidence += c.hit_gain * (1.0 - t.confidence)
            self._refit(t)
        for i, d in enumerate(circles):
            if i not in used_d and len(d.points):
                self._new(d)
        for j, t in enumerate(self.tracks):
            if j in hit or t.first_frame == self.frame:
                continue
            if (
                np.linalg.norm(t.centre - sensor_xy) <= c.detect_range
                and self._see_through(t, sensor_xy, band_points) >= c.see_through_min_rays
            ):
                t.confidence *= 1.0 - c.miss_decay
        self._merge()
        self._drop(sensor_xy)

    def _merge(self) -> None:
        merged = True
        while merged:
            merged = False
            for a in range(len(self.tracks)):
                for b in range(a + 1, len(self.tracks)):
                    ta, tb = self.tracks[a], self.tracks[b]
                    if np.linalg.norm(ta.centre - tb.centre) < self.cfg.merge_distance:
                        keep, gone = (ta, tb) if ta.hits >= tb.hits else (tb, ta)
                        keep.points = np.vstack([keep.points, gone.points])[-self.cfg.max_track_points :]
                        keep.hits += gone.hits
                        keep.confirmed = keep.confirmed or gone.confirmed
                        keep.confidence = max(keep.confidence, gone.confidence)
                        keep.first_frame = min(keep.first_frame, gone.first_frame)
                        keep.last_frame = max(keep.last_frame, gone.last_frame)
                        self._refit(keep)
                        self.tracks.remove(gone)
                        self.stats["merged"] += 1
                        merged = True
                        break
                if merged:
                    break

    def _behind_wall(
        self, t: Track, sensor_xy: NDArray[np.float64], segs: NDArray[np.float64], clearance: float | None = None
    ) -> bool:
        """The track's centre lies on the far side of a known wall (line extended 0.5 m) from
        the sensor, or within radius + clearance of its line."""
        clearance = self.det.wall_clearance if clearance is None else clearance
        a, b = segs[:, :2], segs[:, 2:]
        L = np.linalg.norm(b - a, axis=1)
        ok = L > 1e-6
        if not ok.any():
            return False
        a, b, L = a[ok], b[ok], L[ok]
        u = (b - a) / L[:, None]
        n = np.stack([-u[:, 1], u[:, 0]], axis=1)
        s_sensor = np.sum(n * (sensor_xy - a), axis=1)
        s_track = np.sum(n * (t.centre - a), axis=1)
        along = np.sum(u * (t.centre - a), axis=1)
        within = (along >= -0.5) & (along <= L + 0.5)
        hit = within & ((s_sensor * s_track < 0) | (np.abs(s_track) < t.radius + clearance))
        return bool(hit.any())

    def _drop(self, sensor_xy: NDArray[np.float64]) -> None:
        c = self.cfg
        segs = self.walls.segments()
        keep: list[Track] = []
        for t in self.tracks:
            if t.confidence < c.drop_confidence or self.frame - t.last_frame > c.forget_after_frames:
                self.stats["forgotten"] += 1
                continue
            if len(segs) and self._behind_wall(t, sensor_xy, segs):
                self.stats["wall_dropped"] += 1
                continue
            if self.map_walls is not None and self._behind_wall(t, sensor_xy, self.map_walls, 0.0):
                self.stats["wall_dropped"] += 1
                continue
            keep.append(t)
        self.tracks = keep

    # -- output ------------------------------------------------------------------------
    def published(self) -> list[Track]:
        """Tracks confident enough to give to the planner."""
        return [t for t in self.tracks if t.confidence >= self.cfg.publish_confidence and t.confirmed]
