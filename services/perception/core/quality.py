"""Odometry quality: how well a frame registered, and how far the odometry drifted from the map.

Three measures per frame, reported on ``perception/odometry`` (the consumers slow and stop on
a degraded frame):

* **correspondences** and **fitness**: the registered source points (at the ICP pose) with a
  point of the local map (before this frame is added) near them, by a voxel hash of side
  KISS-ICP's adaptive threshold sigma: a point counts when one of the 27 voxels around it
  holds a map point (so within 2 sqrt(3) sigma, about the ICP's 3 sigma correspondence
  distance); fitness is their share of the source points;
* **wall drift**: the RMS distance of the ends of the wall segments perception found in this
  frame (the node passes the frame's own, not its accumulated wall map) from the map's
  walls they lie along (the same direction within ``match_angle``, within ``match_distance``):
  a walking odometry shifts the walls it sees away from where the map has them. When no seen
  wall is within ``match_distance`` of a parallel map wall, the distance to the nearest
  parallel one is reported (the odometry walked at least that far off). A yaw drift beyond
  ``match_angle`` leaves nothing parallel: -1 (not measured; a limitation).

A frame is degraded when fitness < ``min_fitness``, correspondences < ``min_correspondences``
or wall drift > ``max_wall_drift`` (each on its own switch at 0 / inf).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .config import ConfigError

__all__ = ["QualityCfg", "Registration", "registration_quality", "wall_drift", "judge"]

FloatArray = NDArray[np.float64]

_OFF = 1 << 20  # voxel index offset (keeps indices non-negative up to 2^20 voxels)
_NEIGH = np.array([(i, j, k) for i in (-1, 0, 1) for j in (-1, 0, 1) for k in (-1, 0, 1)], dtype=np.int64)


@dataclass
class QualityCfg:
    """When a frame counts as degraded (``min_*`` = 0 or ``max_wall_drift`` = inf: that test off)."""

    min_fitness: float = 0.5  # share of registered points with a map correspondence, [0, 1]
    min_correspondences: int = 60  # registered points with a map correspondence
    max_wall_drift: float = 0.15  # RMS distance of the seen walls from the map's walls [m]
    match_angle_deg: float = 10.0  # a seen wall lies along a map wall within this angle [deg]
    match_distance: float = 0.6  # ... and within this distance (farther: not that wall) [m]

    def __post_init__(self) -> None:
        if not 0.0 <= self.min_fitness <= 1.0:
            raise ConfigError(f"QualityCfg.min_fitness: must be in [0, 1], got {self.min_fitness!r}")
        if self.min_correspondences < 0:
            raise ConfigError(f"QualityCfg.min_correspondences: must be >= 0, got {self.min_correspondences!r}")
        for n in ("max_wall_drift", "match_angle_deg", "match_distance"):
            v = getattr(self, n)
            if not v > 0:
                raise ConfigError(f"QualityCfg.{n}: must be positive, got {v!r}")


@dataclass
class Registration:
    """One registration's correspondence count (``fitness`` -1: no ICP this frame)."""

    correspondences: int = 0
    fitness: float = -1.0


def _keys(v: NDArray[np.int64]) -> NDArray[np.int64]:
    v = v + _OFF
    return np.asarray((v[:, 0] << 42) | (v[:, 1] << 21) | v[:, 2], dtype=np.int64)


def registration_quality(
    map_points: FloatArray, source: FloatArray, pose: FloatArray, threshold: float
) -> Registration:
    """Correspondences of ``source`` (base frame, (n, 3)) at ``pose`` (4x4) in ``map_points`` (m, 3)."""
    src = np.asarray(source, float).reshape(-1, 3)
    mp = np.asarray(map_points, float).reshape(-1, 3)
    if len(src) == 0 or len(mp) == 0 or not threshold > 0:
        return Registration(0, 0.0 if len(src) else -1.0)
    world = src @ pose[:3, :3].T + pose[:3, 3]
    map_keys = np.sort(_keys(np.floor(mp / threshold).astype(np.int64)))  # duplicates are harmless
    vs = np.floor(world / threshold).astype(np.int64)
    cand = _keys((vs[:, None, :] + _NEIGH[None]).reshape(-1, 3)).reshape(len(vs), 27)
    idx = np.clip(np.searchsorted(map_keys, cand), 0, len(map_keys) - 1)
    hit = (map_keys[idx] == cand).any(axis=1)
    n = int(hit.sum())
    return Registration(n, n / len(src))


def wall_drift(seen: FloatArray, walls: FloatArray, cfg: QualityCfg) -> float:
    """RMS distance [m] of the ends of the ``seen`` segments (k, 4) from the map ``walls`` (m, 4)
    they lie along; -1 when no seen segment matches a map wall."""
    s = np.asarray(seen, float).reshape(-1, 4)
    w = np.asarray(walls, float).reshape(-1, 4)
    if len(s) == 0 or len(w) == 0:
        return -1.0
    cos_tol = math.cos(math.radians(cfg.match_angle_deg))
    wd = w[:, 2:4] - w[:, :2]
    wl = np.maximum(np.hypot(wd[:, 0], wd[:, 1]), 1e-12)
    wn = np.column_stack([-wd[:, 1], wd[:, 0]]) / wl[:, None]  # unit normals of the map walls
    sq: list[float] = []
    unmatched = math.inf  # the nearest parallel map wall of a segment that matched none [m]
    for seg in s:
        d = seg[2:4] - seg[:2]
        L = math.hypot(d[0], d[1])
        if L < 1e-9:
            continue
        along = np.abs((wd @ d) / (wl * L))
        ends = np.array([seg[:2], seg[2:4]])
        perp = np.abs(np.einsum("ekj,kj->ek", ends[:, None, :] - w[None, :, :2], wn))  # (2 ends, m walls)
        dist = perp.max(axis=0)
        par = along >= cos_tol
        ok = par & (dist <= cfg.match_distance)
        if ok.any():
            k = int(np.flatnonzero(ok)[np.argmin(dist[ok])])
            sq.extend(float(x) ** 2 for x in perp[:, k])
        elif par.any():
            unmatched = min(unmatched, float(dist[par].min()))
    if sq:
        return math.sqrt(sum(sq) / len(sq))
    # every seen wall is parallel to a map wall but farther than match_distance from it: the
    # odometry has walked off the map (a drift of at least that much), not a new structure
    return unmatched if math.isfinite(unmatched) else -1.0


def judge(reg: Registration, drift: float, cfg: QualityCfg) -> str:
    """'' or why the frame is degraded: low_fitness | few_correspondences | wall_drift."""
    if reg.fitness >= 0.0:
        if reg.fitness < cfg.min_fitness:
            return "low_fitness"
        if reg.correspondences < cfg.min_correspondences:
            return "few_correspondences"
    if drift > cfg.max_wall_drift:
        return "wall_drift"
    return ""
