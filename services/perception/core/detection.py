"""Obstacle detection in one frame: ground plane, height band, voxel grid, walls, DBSCAN, circles.

Walls are reported as segments (Obstacles.walls) and never become cylinders: long straight
runs of band points are found by RANSAC first and removed (with a clearance) before
clustering; a cluster larger than ``max_cluster_extent`` is structure (a wall segment if it
is straight, else dropped and counted), never a cylinder.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import open3d as o3d

from .circle_fit import fit_circle
from .config import DetectionCfg
from .walls import extract_wall_runs, point_segment_distance

__all__ = ["CircleDetection", "FrameDetections", "remove_ground", "detect_obstacles"]


@dataclass
class CircleDetection:
    centre: np.ndarray  # (2,) odometry frame [m]
    radius: float  # [m]
    rms: float  # [m]
    points: np.ndarray  # (M, 2) the cluster [m]


@dataclass
class FrameDetections:
    circles: list[CircleDetection] = field(default_factory=list)
    walls: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))  # segments found this frame
    band_points: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))  # obstacle band, 2D
    ground_found: bool = False
    rejected: dict = field(default_factory=dict)  # reason -> count (clusters not made cylinders)


def remove_ground(points: np.ndarray, cfg: DetectionCfg) -> tuple[np.ndarray, bool]:
    """Height of each point above the fitted floor plane [m], and whether a plane was found.

    The plane is fitted by open3d's RANSAC (``segment_plane``) to the points lower than
    ``ground_candidate_height`` in the odometry frame; it must be within
    ``ground_max_tilt_deg`` of level. Without one, the odometry-frame z is the height.
    """
    cand = np.flatnonzero(np.abs(points[:, 2]) < cfg.ground_candidate_height)
    if len(cand) < 30:
        return points[:, 2].copy(), False
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points[cand]))
    o3d.utility.random.seed(cfg.seed)
    model, inliers = pc.segment_plane(cfg.ground_distance, 3, cfg.ground_iterations)
    a, b, c, d = model
    nn = np.linalg.norm([a, b, c])
    if len(inliers) < 30 or nn == 0 or abs(c) / nn < np.cos(np.radians(cfg.ground_max_tilt_deg)):
        return points[:, 2].copy(), False
    s = np.sign(c) / nn
    return (points @ np.array([a, b, c]) + d) * s, True


def _voxel(points: np.ndarray, size: float) -> np.ndarray:
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    return np.asarray(pc.voxel_down_sample(size).points)


def detect_obstacles(points: np.ndarray, sensor_xy: np.ndarray, cfg: DetectionCfg,
                     known_walls: np.ndarray | None = None,
                     rng: np.random.Generator | None = None) -> FrameDetections:
    """Cylinders and wall segments in one deskewed frame given in the odometry frame (N, 3)."""
    rng = rng or np.random.default_rng(cfg.seed)
    out = FrameDetections()
    if len(points) == 0:
        return out
    h, out.ground_found = remove_ground(points, cfg)
    band = (h >= cfg.band_min) & (h <= cfg.wall_band_max)
    if not band.any():
        return out
    pts = np.column_stack([points[band, :2], h[band]])
    pts = _voxel(pts, cfg.voxel_size)  # planar xy, height as z
    p2 = pts[:, :2]
    segs, on_wall = extract_wall_runs(p2, cfg.wall_inlier_distance, cfg.wall_min_inliers, cfg.wall_min_length,
                                      cfg.wall_max_gap, cfg.wall_max_lines, cfg.wall_iterations, rng)
    walls = segs if known_walls is None or len(known_walls) == 0 else np.vstack([segs, known_walls])
    if len(walls):
        on_wall |= point_segment_distance(p2, walls).min(axis=1) < cfg.wall_clearance
    obst = (~on_wall) & (pts[:, 2] <= cfg.band_max)
    out.band_points = p2[pts[:, 2] <= cfg.band_max]
    q = p2[obst]
    found_walls = [segs]
    rej: dict[str, int] = {}
    if len(q) >= cfg.dbscan_min_points:
        pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.column_stack([q, np.zeros(len(q))])))
        labels = np.asarray(pc.cluster_dbscan(cfg.dbscan_eps, cfg.dbscan_min_points))
        for lab in range(labels.max() + 1 if len(labels) else 0):
            c = q[labels == lab]
            m = c.mean(axis=0)
            if np.linalg.norm(m - sensor_xy) > cfg.max_detect_range:
                rej["range"] = rej.get("range", 0) + 1
                continue
            extent = 2.0 * float(np.max(np.linalg.norm(c - m, axis=1)))
            if extent > cfg.max_cluster_extent:
                _, s, vt = np.linalg.svd(c - m, full_matrices=False)
                if s[1] / np.sqrt(len(c)) < cfg.wall_inlier_distance:
                    t = (c - m) @ vt[0]
                    found_walls.append(np.concatenate([m + t.min() * vt[0], m + t.max() * vt[0]])[None])
                    rej["wall_cluster"] = rej.get("wall_cluster", 0) + 1
                else:
                    rej["large_structure"] = rej.get("large_structure", 0) + 1
                continue
            fit = fit_circle(c, sensor_xy, cfg.radius_prior, cfg.radius_prior_weight)
            if not fit.ok or not cfg.min_radius <= fit.radius <= cfg.max_radius:
                rej["radius"] = rej.get("radius", 0) + 1
                continue
            if fit.rms > cfg.max_fit_rms:
                rej["rms"] = rej.get("rms", 0) + 1
                continue
            if np.linalg.norm(fit.centre - sensor_xy) <= np.linalg.norm(m - sensor_xy):
                rej["concave"] = rej.get("concave", 0) + 1  # centre in front of its own surface
                continue
            out.circles.append(CircleDetection(fit.centre, fit.radius, fit.rms, c))
    out.walls = np.vstack(found_walls)
    out.rejected = rej
    return out
