"""Typed configuration of the perception core (odometry, detection, obstacle map).

The paper (Sambhus et al., Sec. V) gives no perception parameters beyond "a deskewed
Unitree L1 point cloud is used for obstacle detection"; the defaults below are tuned for
the sparse L1 cloud (~2,160 points per 10 Hz frame, 360 x 90 deg) in the 8.1 x 5.4 m lab,
see docs/perception.md.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any

from shared_msgs.errors import TandemError

__all__ = ["OdometryCfg", "DetectionCfg", "MapCfg", "PerceptionConfig", "ConfigError"]


class ConfigError(TandemError, ValueError):
    """A perception config value is out of range; the message names the field."""


def _positive(obj: object, *names: str) -> None:
    for n in names:
        v = getattr(obj, n)
        if not v > 0:
            raise ConfigError(f"{type(obj).__name__}.{n}: must be positive, got {v!r}")


@dataclass
class OdometryCfg:
    """KISS-ICP settings and the fallback model of degraded frames."""

    voxel_size: float = 0.08  # KISS-ICP map voxel [m]; source = voxel*1.5, map points = voxel*0.5
    max_range: float = 15.0  # points farther than this from the sensor are dropped [m]
    min_range: float = 0.35  # closer points (the robot's own body) are dropped [m]
    max_points_per_voxel: int = 20
    initial_threshold: float = 0.2  # KISS adaptive threshold before it has statistics [m]
    min_motion_th: float = 0.01  # KISS: frames moving less than this do not update sigma [m]
    min_threshold: float = 0.05  # floor on KISS's sigma (our addition; perfect guesses shrink it) [m]
    max_num_iterations: int = 30
    convergence_criterion: float = 1e-3
    max_num_threads: int = 1
    ground_height: float = 0.08  # points this low (odom frame, at the guess) are floor [m]
    ground_voxel: float = 0.3  # floor points are thinned to one per this voxel before ICP [m]
    min_motion: float = 0.01  # base_state motion since the last registration below this (and
    min_rotation: float = 0.01  # rotation [rad] below this): standing, no ICP, pose = prediction [m]
    keyframe_distance: float = 0.0  # the map takes a frame only after this much motion [m] (0: every frame)
    keyframe_angle: float = 0.0  # ... or this much rotation since the last map frame [rad]
    bootstrap_frames: int = 5  # first frames go into the map at the base_state pose, unregistered
    deskew: bool = True  # per-point deskew with the base twist and time_offsets
    # the deskew's twist: "frame_motion" = the base_state motion since the last frame over the
    # period (the mean twist of the frame), "velocity" = the base_state velocities at the frame end
    deskew_twist: str = "frame_motion"
    min_points: int = 200  # fewer valid points: the frame is skipped (degraded)
    max_guess_deviation_m: float = 0.25  # ICP farther than this from the base_state guess: rejected [m]
    max_guess_deviation_rad: float = 0.15  # ... or rotated more than this [rad]
    # Planar Kalman fusion of the base_state motion (prediction) and the KISS-ICP pose
    # (measurement against the local map); see docs/perception.md.
    sigma_xy: float = 0.08  # ICP measurement 1-sigma, x and y [m]
    sigma_yaw: float = 0.04  # ... yaw [rad]
    q_xy: float = 0.003  # base_state motion 1-sigma per frame, x and y [m]
    q_yaw: float = 0.003  # ... yaw [rad]
    q_cv_xy: float = 0.03  # constant-velocity prediction (no base_state) 1-sigma per frame [m]
    q_cv_yaw: float = 0.02  # ... [rad]
    innovation_smoothing: float = 0.0  # EMA weight of the innovation mean (adaptive process noise)
    initial_sigma_xy: float = 0.01  # start pose 1-sigma [m]
    initial_sigma_yaw: float = 0.005  # [rad]
    base_height: float = 0.30  # initial base height above the floor if no base_state is known [m]
    start: tuple[float, float, float] = (0.0, 0.0, 0.0)  # odometry frame aligned here: x y [m], yaw [rad]

    def __post_init__(self) -> None:
        _positive(
            self,
            "voxel_size",
            "max_range",
            "initial_threshold",
            "min_threshold",
            "max_num_iterations",
            "convergence_criterion",
            "min_points",
            "max_guess_deviation_m",
            "max_guess_deviation_rad",
            "sigma_xy",
            "sigma_yaw",
            "q_xy",
            "q_yaw",
            "q_cv_xy",
            "q_cv_yaw",
            "initial_sigma_xy",
            "initial_sigma_yaw",
            "base_height",
            "max_points_per_voxel",
        )
        if not 0.0 <= self.min_range < self.max_range:
            raise ConfigError(f"OdometryCfg.min_range: must lie in [0, max_range), got {self.min_range!r}")
        if self.max_num_threads < 0:
            raise ConfigError(
                f"OdometryCfg.max_num_threads: must be >= 0 (0 = all cores), got {self.max_num_threads!r}"
            )
        if self.deskew_twist not in ("frame_motion", "velocity"):
            raise ConfigError(
                f"OdometryCfg.deskew_twist: expected 'frame_motion' or 'velocity', got {self.deskew_twist!r}"
            )
        if len(self.start) != 3:
            raise ConfigError(f"OdometryCfg.start: expected (x, y, yaw), got {self.start!r}")


@dataclass
class DetectionCfg:
    """Ground removal, height band, voxel grid, DBSCAN, circle and wall fits."""

    ground_candidate_height: float = 0.25  # |z| below this (odom frame) may be ground [m]
    ground_distance: float = 0.03  # RANSAC plane inlier distance [m]
    ground_iterations: int = 100
    ground_max_tilt_deg: float = 10.0  # plane normal within this of vertical, else no ground found
    accumulate_frames: int = 10  # detection runs on the band points of this many frames (odom frame)
    band_min: float = 0.06  # obstacle height band above the ground [m]
    # Returns from support_min up to band_min (the floor's own noise reaches ~4.5 cm) never make
    # a cluster and never shape a fit: they only count toward a cluster's min points, at most
    # support_max_points of them, beside at least min_points - support_max_points band returns.
    # (support_max_points = 0: off, the band alone.)
    support_min: float = 0.035  # [m]
    support_max_points: int = 1
    band_max: float = 1.6
    wall_band_max: float = 2.5  # walls are searched up to this height [m]
    voxel_size: float = 0.03  # open3d voxel grid before clustering [m]
    dbscan_eps: float = 0.20  # planar DBSCAN radius [m]
    dbscan_min_points: int = 4
    max_detect_range: float = 5.0  # clusters farther from the sensor are ignored (too sparse) [m]
    min_radius: float = 0.03  # accepted circle radii [m]
    max_radius: float = 0.40
    max_fit_rms: float = 0.03  # circle fit RMS residual limit [m]
    radius_prior: float = 0.15  # weak prior of the circle fit's radius [m] (not the truth, 0.125)
    radius_prior_weight: float = 1.0  # prior weight in "points" (residual^2 units)
    flat_ratio: float = 1.15  # line-fit RMS below this x the circle-fit RMS: a straight (wall) piece
    flat_min_span: float = 0.08  # ... when the cluster spans at least this [m]
    collinear_support: int = 4  # 10 cm bins with band points on a cluster's line 0.3-2 m away: a wall piece
    collinear_slope: float = 0.0  # ... the line's tolerance grows this much per metre along it (0.08 drops early
    # wall pieces on the sim but hides cylinders 0.6 m from a dense wall: see docs)
    min_span: float = 0.05  # clusters narrower than this are not fitted [m]
    max_cluster_extent: float = 0.9  # larger clusters are structure: wall segment or dropped [m]
    wall_inlier_distance: float = 0.05  # RANSAC line inlier distance [m]
    wall_min_inliers: int = 12
    wall_min_length: float = 0.6  # [m]
    wall_max_gap: float = 0.5  # a wall run breaks at a gap larger than this [m]
    wall_min_coverage: float = 0.5  # ... and its inliers fill this fraction of its 10 cm bins (0: off)
    wall_max_gap_fraction: float = 0.4  # ... and no gap in it is longer than this fraction of it (1: off)
    wall_max_lines: int = 8
    wall_iterations: int = 64
    wall_clearance: float = 0.08  # clusters whose points lie this close to a wall are wall [m]
    # The room's walls when the scenario gives them (``PerceptionCore(map_walls=...)``, docs
    # "Known walls"); ``use_map_walls = False`` is the map-free behaviour of the paper's stack.
    use_map_walls: bool = True
    map_wall_clearance: float = 0.10  # band points this close to a known wall, or beyond it, are wall [m]
    map_blob_min_points: int = 3  # with known walls: a cluster too narrow to fit (< min_span) but with
    # this many points, off every wall, is an obstacle of the prior radius behind its points (0: off)
    map_dbscan_min_points: int = 3  # with known walls: DBSCAN's min_points (stray wall points are gone)
    seed: int = 0  # RANSAC seed (runs are reproducible)

    def __post_init__(self) -> None:
        _positive(
            self,
            "ground_distance",
            "ground_iterations",
            "voxel_size",
            "dbscan_eps",
            "dbscan_min_points",
            "min_radius",
            "max_fit_rms",
            "radius_prior",
            "max_cluster_extent",
            "wall_inlier_distance",
            "wall_min_inliers",
            "wall_min_length",
            "wall_iterations",
            "map_wall_clearance",
        )
        if self.map_dbscan_min_points < 1:
            raise ConfigError(f"DetectionCfg.map_dbscan_min_points: must be >= 1, got {self.map_dbscan_min_points!r}")
        if self.map_blob_min_points < 0:
            raise ConfigError(f"DetectionCfg.map_blob_min_points: must be >= 0, got {self.map_blob_min_points!r}")
        if not 0.0 < self.support_min <= self.band_min:
            raise ConfigError(
                f"DetectionCfg.support_min: must be in (0, band_min = {self.band_min!r}], got {self.support_min!r}"
            )
        if self.support_max_points < 0:
            raise ConfigError(f"DetectionCfg.support_max_points: must be >= 0, got {self.support_max_points!r}")
        if not self.band_min < self.band_max <= self.wall_band_max:
            raise ConfigError(
                "DetectionCfg.band_min < band_max <= wall_band_max is required, got "
                f"{self.band_min!r}, {self.band_max!r}, {self.wall_band_max!r}"
            )
        if not 0.0 < self.wall_max_gap_fraction <= 1.0:
            raise ConfigError(
                f"DetectionCfg.wall_max_gap_fraction: must be in (0, 1], got {self.wall_max_gap_fraction!r}"
            )
        if not 0.0 <= self.wall_min_coverage <= 1.0:
            raise ConfigError(f"DetectionCfg.wall_min_coverage: must be in [0, 1], got {self.wall_min_coverage!r}")
        if not self.min_radius < self.max_radius:
            raise ConfigError(
                f"DetectionCfg.min_radius: must be < max_radius ({self.max_radius!r}), got {self.min_radius!r}"
            )


@dataclass
class MapCfg:
    """Persistent obstacle map: association, confidence, merging, forgetting."""

    gate: float = 0.35  # detection-to-track association distance [m]
    merge_distance: float = 0.25  # tracks whose centres come closer are merged [m]
    hit_gain: float = 0.5  # confidence c += hit_gain (1 - c) on a detection
    miss_decay: float = 0.3  # c *= (1 - miss_decay) when rays pass through the track
    see_through_min_rays: int = 3  # rays through a track's disc (beyond it) that count as a miss
    publish_confidence: float = 0.3  # published when c >= this
    confirm_min_span: float = 0.08  # a first detection narrower than this waits for a second one (0: off)
    drop_confidence: float = 0.1  # forgotten below this
    forget_after_frames: int = 600  # forgotten when not detected for this many frames
    max_track_points: int = 400  # accumulated points per track (circle refit) [-]
    detect_range: float = 6.0  # see-through test only within this range [m]
    wall_merge_angle_deg: float = 6.0
    wall_merge_distance: float = 0.12  # [m]
    wall_merge_gap: float = 0.6  # [m]

    def __post_init__(self) -> None:
        _positive(
            self,
            "gate",
            "merge_distance",
            "hit_gain",
            "publish_confidence",
            "drop_confidence",
            "forget_after_frames",
            "max_track_points",
            "detect_range",
        )
        if not 0.0 <= self.miss_decay < 1.0:
            raise ConfigError(f"MapCfg.miss_decay: must lie in [0, 1), got {self.miss_decay!r}")


@dataclass
class PerceptionConfig:
    """Everything the perception core runs with."""

    odometry: OdometryCfg = field(default_factory=OdometryCfg)
    detection: DetectionCfg = field(default_factory=DetectionCfg)
    map: MapCfg = field(default_factory=MapCfg)

    def as_dict(self) -> dict[str, dict[str, Any]]:
        return {
            f.name: {g.name: getattr(getattr(self, f.name), g.name) for g in fields(getattr(self, f.name))}
            for f in fields(self)
        }
