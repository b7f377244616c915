"""Walls: 2D RANSAC line runs in the height band, and their persistent merge."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["extract_wall_runs", "run_coverage", "point_segment_distance", "beyond_walls", "room_walls", "WallMap"]


def point_segment_distance(p: NDArray[np.float64], segs: NDArray[np.float64]) -> NDArray[np.float64]:
    """Distances (N, K) of points (N, 2) to segments (K, 4) x0 y0 x1 y1 [m]."""
    if len(segs) == 0:
        return np.full((len(p), 0), np.inf)
    a = segs[:, :2][None]
    b = segs[:, 2:][None]
    ab = b - a
    L2 = np.maximum(np.sum(ab**2, axis=2), 1e-12)
    t = np.clip(np.sum((p[:, None] - a) * ab, axis=2) / L2, 0.0, 1.0)
    q = a + t[..., None] * ab
    dist: NDArray[np.float64] = np.linalg.norm(p[:, None] - q, axis=2)
    return dist


def beyond_walls(
    p: NDArray[np.float64], segs: NDArray[np.float64], viewpoint: NDArray[np.float64]
) -> NDArray[np.bool_]:
    """Points (N, 2) on the far side of a segment (K, 4) from ``viewpoint`` (2,), within its extent."""
    if len(segs) == 0 or len(p) == 0:
        return np.zeros(len(p), dtype=bool)
    a, b = segs[:, :2], segs[:, 2:]
    L = np.linalg.norm(b - a, axis=1)
    ok = L > 1e-9
    a, b, L = a[ok], b[ok], L[ok]
    u = (b - a) / L[:, None]
    n = np.stack([-u[:, 1], u[:, 0]], axis=1)
    s_view = np.sum(n * (viewpoint - a), axis=1)  # (K,)
    rel = p[:, None, :] - a[None]  # (N, K, 2)
    s_p = np.sum(rel * n[None], axis=2)
    along = np.sum(rel * u[None], axis=2)
    hit = (s_p * s_view[None] < 0) & (along >= 0) & (along <= L[None])
    out: NDArray[np.bool_] = hit.any(axis=1)
    return out


def room_walls(size: tuple[float, float]) -> NDArray[np.float64]:
    """The four walls (4, 4) x0 y0 x1 y1 of a scenario's room [0, sx] x [0, sy] [m]."""
    sx, sy = float(size[0]), float(size[1])
    return np.array([[0, 0, sx, 0], [sx, 0, sx, sy], [sx, sy, 0, sy], [0, sy, 0, 0]], dtype=float)


def _fit_line(p: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(centroid, unit direction) by PCA."""
    m = p.mean(axis=0)
    _, _, vt = np.linalg.svd(p - m, full_matrices=False)
    return m, vt[0]


def extract_wall_runs(
    p2: NDArray[np.float64],
    inlier_distance: float,
    min_inliers: int,
    min_length: float,
    max_gap: float,
    max_lines: int,
    iterations: int,
    rng: np.random.Generator,
    min_coverage: float = 0.0,
    coverage_bin: float = 0.1,
    max_gap_fraction: float = 1.0,
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Find long straight runs of points (walls) by sequential RANSAC on 2D points.

    Returns segments (K, 4) and a boolean mask of the points that belong to them. A line's
    inliers are split into runs at gaps > ``max_gap``; only runs of at least ``min_inliers``
    points and ``min_length`` metres are walls (so a row of cylinders is never a wall).

    A wall is a continuous surface, so its inliers must also fill at least ``min_coverage``
    of the run's ``coverage_bin`` [m] bins along the line (:func:`run_coverage`). The band is
    projected to the floor, so a wall crossed at a right angle puts all its heights into
    one spot of the line: without this test, that spot and a cylinder 0.4 m in front of
    the wall made a "wall" through the cylinder (and the map then dropped the cylinder as
    lying on a wall). For the same reason no gap inside a run may be longer than
    ``max_gap_fraction`` of the run: a wall spot and a cylinder's side 0.4 m away are two
    blobs, not a surface. ``min_coverage = 0`` and ``max_gap_fraction = 1`` turn the tests off.
    """
    n = len(p2)
    used = np.zeros(n, dtype=bool)
    tried = np.zeros(n, dtype=bool)
    segs: list[NDArray[np.float64]] = []
    fails = 0
    for _ in range(max_lines):
        free = np.flatnonzero(~used & ~tried)
        if len(free) < min_inliers or fails >= 2:
            break
        q = p2[free]
        ij = rng.integers(0, len(q), size=(iterations, 2))
        d = q[ij[:, 1]] - q[ij[:, 0]]
        L = np.linalg.norm(d, axis=1)
        good = L > 0.2
        if not good.any():
            break
        nrm = np.stack([-d[good, 1], d[good, 0]], axis=1) / L[good, None]
        off = np.sum(nrm * q[ij[good, 0]], axis=1)
        dist = np.abs(q @ nrm.T - off)  # (M, iters)
        cnt = (dist < inlier_distance).sum(axis=0)
        best = int(np.argmax(cnt))
        if cnt[best] < min_inliers:
            break
        inl = dist[:, best] < inlier_distance
        m, u = _fit_line(q[inl])
        nv = np.array([-u[1], u[0]])
        inl = np.abs((q - m) @ nv) < inlier_distance
        t = (q[inl] - m) @ u
        idx = free[inl]
        order = np.argsort(t)
        t, idx = t[order], idx[order]
        breaks = np.flatnonzero(np.diff(t) > max_gap)
        starts = np.concatenate([[0], breaks + 1])
        ends = np.concatenate([breaks + 1, [len(t)]])
        accepted = False
        for s, e in zip(starts, ends, strict=True):
            if (
                e - s >= min_inliers
                and t[e - 1] - t[s] >= min_length
                and run_coverage(t[s:e], coverage_bin) >= min_coverage
                and (e - s < 2 or float(np.max(np.diff(t[s:e]))) <= max_gap_fraction * (t[e - 1] - t[s]))
            ):
                segs.append(np.concatenate([m + t[s] * u, m + t[e - 1] * u]))
                used[idx[s:e]] = True
                accepted = True
        tried[idx] = True
        fails = 0 if accepted else fails + 1
    return (np.array(segs).reshape(-1, 4), used)


def run_coverage(t: NDArray[np.float64], bin_size: float) -> float:
    """Fraction of the ``bin_size`` bins between min(t) and max(t) holding a position of ``t``."""
    if len(t) == 0:
        return 0.0
    lo = float(np.min(t))
    n_bins = max(1, math.ceil((float(np.max(t)) - lo) / bin_size))
    occupied = np.unique(np.minimum(np.floor((t - lo) / bin_size), n_bins - 1))
    return float(len(occupied)) / n_bins


@dataclass
class _Wall:
    normal: NDArray[np.float64]  # unit normal (2,)
    offset: float  # n . p = offset
    t0: float  # extent along the direction
    t1: float
    weight: float

    def direction(self) -> NDArray[np.float64]:
        return np.array([self.normal[1], -self.normal[0]])

    def segment(self) -> NDArray[np.float64]:
        u = self.direction()
        base = self.normal * self.offset
        return np.concatenate([base + self.t0 * u, base + self.t1 * u])


class WallMap:
    """Persistent wall segments in the odometry frame; new segments merge into collinear ones."""

    def __init__(self, merge_angle_deg: float, merge_distance: float, merge_gap: float):
        self.cos_tol = math.cos(math.radians(merge_angle_deg))
        self.merge_distance = merge_distance
        self.merge_gap = merge_gap
        self.walls: list[_Wall] = []

    def segments(self) -> NDArray[np.float64]:
        return np.array([w.segment() for w in self.walls]).reshape(-1, 4)

    def add(self, segs: NDArray[np.float64]) -> None:
        for s in segs:
            a, b = s[:2], s[2:]
            L = float(np.linalg.norm(b - a))
            if L < 1e-6:
                continue
            u = (b - a) / L
            nrm = np.array([-u[1], u[0]])
            merged = False
            for w in self.walls:
                if abs(float(w.normal @ nrm)) < self.cos_tol:
                    continue
                if max(abs(w.normal @ a - w.offset), abs(w.normal @ b - w.offset)) > self.merge_distance:
                    continue
                wu = w.direction()
                ta, tb = sorted((float(wu @ a), float(wu @ b)))
                if ta > w.t1 + self.merge_gap or tb < w.t0 - self.merge_gap:
                    continue
                n_new = nrm if w.normal @ nrm > 0 else -nrm
                wt = w.weight + L
                nn = (w.normal * w.weight + n_new * L) / wt
                nn /= np.linalg.norm(nn)
                mid = (a + b) / 2
                w.offset = (w.offset * w.weight + float(n_new @ mid) * L) / wt
                w.normal = nn
                wu = w.direction()
                ta, tb = sorted((float(wu @ a), float(wu @ b)))
                w.t0, w.t1 = min(w.t0, ta), max(w.t1, tb)
                w.weight = min(wt, 200.0)
                merged = True
                break
            if not merged:
                t0, t1 = float(u @ a), float(u @ b)
                self.walls.append(_Wall(nrm, float(nrm @ a), min(t0, t1), max(t0, t1), L))
