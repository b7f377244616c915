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
from numpy.typing import NDArray

from .circle_fit import fit_circle
from .config import DetectionCfg
from .plane import fit_plane
from .walls import beyond_walls, extract_wall_runs, point_segment_distance

__all__ = ["CircleDetection", "FrameDetections", "remove_ground", "band_points", "detect_obstacles", "detect_in_band"]


@dataclass
class CircleDetection:
    centre: NDArray[np.float64]  # (2,) odometry frame [m]
    radius: float  # [m]
    rms: float  # [m]
    points: NDArray[np.float64]  # (M, 2) the cluster [m]
    span: float = float("inf")  # the cluster's extent along its main axis [m]


@dataclass
class FrameDetections:
    circles: list[CircleDetection] = field(default_factory=list)
    walls: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 4)))  # segments found this frame
    band_points: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 2)))  # obstacle band, 2D
    ground_found: bool = False
    rejected: dict[str, int] = field(default_factory=dict)  # reason -> count (clusters not made cylinders)
    rejected_at: list[tuple[str, float, float]] = field(default_factory=list)  # (reason, x, y) per rejected cluster


def remove_ground(points: NDArray[np.float64], cfg: DetectionCfg) -> tuple[NDArray[np.float64], bool]:
    """Height of each point above the fitted floor plane [m], and whether a plane was found.

    The plane is fitted by RANSAC (:func:`~.plane.fit_plane`, seeded) to the points lower than
    ``ground_candidate_height`` in the odometry frame; it must be within
    ``ground_max_tilt_deg`` of level. Without one, the odometry-frame z is the height.
    """
    cand = np.flatnonzero(np.abs(points[:, 2]) < cfg.ground_candidate_height)
    if len(cand) < 30:
        return points[:, 2].copy(), False
    fit = fit_plane(points[cand], cfg.ground_distance, cfg.ground_iterations, cfg.seed)
    if fit is None or len(fit.inliers) < 30 or fit.normal[2] < np.cos(np.radians(cfg.ground_max_tilt_deg)):
        return points[:, 2].copy(), False
    return fit.signed_distance(points), True


def _voxel(points: NDArray[np.float64], size: float) -> NDArray[np.float64]:
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    return np.asarray(pc.voxel_down_sample(size).points)


def band_points(points: NDArray[np.float64], cfg: DetectionCfg) -> tuple[NDArray[np.float64], bool]:
    """Ground removed, height band kept: (M, 3) of (x, y, height above the floor), ground found.

    With ``support_max_points`` > 0 the returns from ``support_min`` up to ``band_min`` are kept
    too (their height says which they are): :func:`detect_in_band` lets them only count."""
    if len(points) == 0:
        return np.zeros((0, 3)), False
    h, found = remove_ground(points, cfg)
    lo = cfg.support_min if cfg.support_max_points > 0 else cfg.band_min
    band = (h >= lo) & (h <= cfg.wall_band_max)
    return np.column_stack([points[band, :2], h[band]]), found


def detect_obstacles(
    points: NDArray[np.float64],
    sensor_xy: NDArray[np.float64],
    cfg: DetectionCfg,
    known_walls: NDArray[np.float64] | None = None,
    rng: np.random.Generator | None = None,
    map_walls: NDArray[np.float64] | None = None,
) -> FrameDetections:
    """Cylinders and wall segments in one deskewed frame given in the odometry frame (N, 3)."""
    band, found = band_points(points, cfg)
    out = detect_in_band(band, np.ones(len(band), dtype=bool), sensor_xy, cfg, known_walls, rng, map_walls)
    out.ground_found = found
    return out


def detect_in_band(
    pts: NDArray[np.float64],
    current: NDArray[np.bool_],
    sensor_xy: NDArray[np.float64],
    cfg: DetectionCfg,
    known_walls: NDArray[np.float64] | None = None,
    rng: np.random.Generator | None = None,
    map_walls: NDArray[np.float64] | None = None,
) -> FrameDetections:
    """Walls and cylinders in band points (M, 3) of (x, y, height), e.g. several frames'.

    ``current`` marks the points of the newest frame: the see-through test of the map and
    each detection's ``points`` (what a track accumulates) use only those.

    ``known_walls`` are the walls perception found itself (its WallMap); ``map_walls`` (K, 4)
    are the room's walls given by the scenario, used when ``cfg.use_map_walls``: band points
    within ``map_wall_clearance`` of one or beyond it (seen from the sensor) are wall, the
    collinear test counts only points off them, and a cluster off them is taken as an
    obstacle without the line-vs-circle ("flat") test, and even when it is too narrow to fit
    (``map_blob_min_points``): that test and that limit exist to keep pieces of walls
    not yet found out of the map, which known walls do by themselves. Without map walls
    (or with ``use_map_walls = False``) the detection is the map-free one.
    """
    rng = rng or np.random.default_rng(cfg.seed)
    out = FrameDetections()
    if len(pts) == 0:
        return out
    # voxel grid (planar xy, height as z); a point's "current" flag survives if any of its voxel's is
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    pc.colors = o3d.utility.Vector3dVector(np.repeat(current.astype(float)[:, None], 3, axis=1))
    ds = pc.voxel_down_sample(cfg.voxel_size)
    pts = np.asarray(ds.points)
    cur = np.asarray(ds.colors)[:, 0] > 0
    sup = pts[:, 2] < cfg.band_min  # support returns: they only count toward a cluster's size
    p2 = pts[:, :2]
    on_wall = np.zeros(len(p2), dtype=bool)
    with_map = cfg.use_map_walls and map_walls is not None and len(map_walls) > 0
    if with_map:
        assert map_walls is not None
        on_wall = (point_segment_distance(p2, map_walls).min(axis=1) < cfg.map_wall_clearance) | beyond_walls(
            p2, map_walls, sensor_xy
        )
    on_map = on_wall.copy()
    if known_walls is not None and len(known_walls):
        on_wall |= point_segment_distance(p2, known_walls).min(axis=1) < cfg.wall_clearance
    free = np.flatnonzero(~on_wall & ~sup)  # new walls are searched only among points off the known ones
    segs, new_wall = extract_wall_runs(
        p2[free],
        cfg.wall_inlier_distance,
        cfg.wall_min_inliers,
        cfg.wall_min_length,
        cfg.wall_max_gap,
        cfg.wall_max_lines,
        cfg.wall_iterations,
        rng,
        cfg.wall_min_coverage,
        max_gap_fraction=cfg.wall_max_gap_fraction,
    )
    on_wall[free[new_wall]] = True
    if len(segs):
        on_wall |= point_segment_distance(p2, segs).min(axis=1) < cfg.wall_clearance
    low = pts[:, 2] <= cfg.band_max
    obst = (~on_wall) & low
    low &= ~sup
    out.band_points = p2[low & cur]
    q = p2[obst]
    qcur = cur[obst]
    qsup = sup[obst]
    support_pts = p2[low & ~on_map]  # the collinear test's points: off the known room walls
    found_walls = [segs]
    rej: dict[str, int] = {}

    def reject(reason: str, at: NDArray[np.float64]) -> None:
        rej[reason] = rej.get(reason, 0) + 1
        out.rejected_at.append((reason, float(at[0]), float(at[1])))

    min_points = cfg.map_dbscan_min_points if with_map else cfg.dbscan_min_points
    if len(q) >= min_points:
        pcq = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.column_stack([q, np.zeros(len(q))])))
        labels = np.asarray(pcq.cluster_dbscan(cfg.dbscan_eps, min_points))
        for lab in range(labels.max() + 1 if len(labels) else 0):
            sel = labels == lab
            n_all = int(np.count_nonzero(sel))  # with the support returns: what min points counts
            if int(np.count_nonzero(sel & qsup)) > 0:
                n_band = int(np.count_nonzero(sel & ~qsup))
                if n_band < max(1, min_points - cfg.support_max_points):
                    reject("support", q[sel].mean(axis=0))  # mostly near-floor returns: not evidence enough
                    continue
                sel &= ~qsup  # the band returns alone give the shape
            c = q[sel]
            m = c.mean(axis=0)

            if np.linalg.norm(m - sensor_xy) > cfg.max_detect_range:
                reject("range", m)
                continue
            extent = 2.0 * float(np.max(np.linalg.norm(c - m, axis=1)))
            if extent > cfg.max_cluster_extent:
                _, s, vt = np.linalg.svd(c - m, full_matrices=False)
                if s[1] / np.sqrt(len(c)) < cfg.wall_inlier_distance:
                    t = (c - m) @ vt[0]
                    found_walls.append(np.concatenate([m + t.min() * vt[0], m + t.max() * vt[0]])[None])
                    reject("wall_cluster", m)
                else:
                    reject("large_structure", m)
                continue
            _, sv, vt = np.linalg.svd(c - m, full_matrices=False)
            span = float(np.ptp((c - m) @ vt[0]))
            if span < cfg.min_span:
                if with_map and 0 < cfg.map_blob_min_points <= n_all:
                    blob = _blob(c, m, sensor_xy, cfg.radius_prior)
                    if blob is not None:
                        out.circles.append(CircleDetection(blob, cfg.radius_prior, 0.0, c[qcur[sel]], span))
                        continue
                reject("small", m)
                continue
            rel = support_pts - m
            along = rel @ vt[0]
            off = np.abs(rel @ vt[1])
            # the line of a few-point cluster is uncertain by a few degrees: widen with distance
            tol = cfg.wall_inlier_distance + cfg.collinear_slope * np.abs(along)
            on_line = (off < tol) & (np.abs(along) > 0.3) & (np.abs(along) < 2.0)
            # distinct 10 cm bins along the line: a wall continues, a line crossing a wall
            # (a cylinder's tangent meeting the wall behind it) fills one or two bins
            support = len(np.unique(np.floor(along[on_line] / 0.1)))
            if support >= cfg.collinear_support:
                reject("collinear", m)  # lies on a longer line: a wall piece
                continue
            fit = fit_circle(c, sensor_xy, cfg.radius_prior, cfg.radius_prior_weight)
            if not with_map and span >= cfg.flat_min_span and sv[1] / np.sqrt(len(c)) < cfg.flat_ratio * fit.rms:
                reject("flat", m)  # a line explains it as well: a wall piece
                continue
            why = ""
            if not fit.ok or not cfg.min_radius <= fit.radius <= cfg.max_radius:
                why = "radius"
            elif fit.rms > cfg.max_fit_rms:
                why = "rms"
            elif np.linalg.norm(fit.centre - sensor_xy) <= np.linalg.norm(m - sensor_xy):
                why = "concave"  # centre in front of its own surface
            if why and with_map:
                # off the known walls and compact: an obstacle whose shape the fit cannot tell
                blob = _blob(c, m, sensor_xy, cfg.radius_prior)
                if blob is not None:
                    out.circles.append(CircleDetection(blob, cfg.radius_prior, fit.rms, c[qcur[sel]], span))
                    continue
            if why:
                reject(why, m)
                continue
            out.circles.append(CircleDetection(fit.centre, fit.radius, fit.rms, c[qcur[sel]], span))
    out.walls = np.vstack(found_walls)
    out.rejected = rej
    return out


def _blob(
    c: NDArray[np.float64], m: NDArray[np.float64], sensor_xy: NDArray[np.float64], radius: float
) -> NDArray[np.float64] | None:
    """Centre of a ``radius`` cylinder whose near surface is the compact cluster ``c`` (mean ``m``):
    the nearest point to the sensor pushed back by the radius along the line of sight."""
    d = m - sensor_xy
    n = float(np.linalg.norm(d))
    if n < 1e-6:
        return None
    u = d / n
    near = float(np.min((c - sensor_xy) @ u))
    centre: NDArray[np.float64] = sensor_xy + (near + radius) * u
    return centre
