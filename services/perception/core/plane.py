"""A floor plane by RANSAC, deterministic: the same points and seed give the same plane, to the bit.

``fit_plane`` draws ``iterations`` triples of points with numpy's seeded generator, keeps the
plane with the most points within ``distance`` (ties: the first drawn), then refits it by
least squares to that consensus set (the normal is the covariance's smallest eigenvector),
as open3d's ``segment_plane`` does. Written here because open3d's RANSAC, seeded or not,
gave a different plane from one process to the next on the same frame (its sampling runs
in parallel threads), which made the obstacle list, and with it a lockstep run, change
between identical runs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["PlaneFit", "fit_plane"]


@dataclass(frozen=True)
class PlaneFit:
    """``normal . p + offset = 0``; unit normal with normal[2] >= 0."""

    normal: NDArray[np.float64]  # (3,)
    offset: float  # [m]
    inliers: NDArray[np.intp]  # indices of the points within the inlier distance of the refitted plane

    def signed_distance(self, points: NDArray[np.float64]) -> NDArray[np.float64]:
        """Distance of each point above (+) or below (-) the plane [m]."""
        return np.asarray(points @ self.normal + self.offset, dtype=np.float64)


def fit_plane(points: NDArray[np.float64], distance: float, iterations: int, seed: int) -> PlaneFit | None:
    """The plane through most of ``points`` (N, 3) within ``distance`` [m]; None if none is found."""
    p = np.asarray(points, dtype=np.float64)
    if len(p) < 3 or iterations < 1:
        return None
    rng = np.random.default_rng(seed)
    tri = rng.integers(0, len(p), size=(iterations, 3))
    a, b, c = p[tri[:, 0]], p[tri[:, 1]], p[tri[:, 2]]
    nrm = np.cross(b - a, c - a)
    length = np.linalg.norm(nrm, axis=1)
    ok = length > 1e-12
    if not np.any(ok):
        return None
    nrm = nrm[ok] / length[ok, None]
    off = -np.einsum("ij,ij->i", nrm, a[ok])
    counts = np.count_nonzero(np.abs(p @ nrm.T + off) < distance, axis=0)
    best = int(np.argmax(counts))
    consensus = np.flatnonzero(np.abs(p @ nrm[best] + off[best]) < distance)
    if len(consensus) < 3:
        return None
    centre = p[consensus].mean(axis=0)
    d = p[consensus] - centre
    _, vecs = np.linalg.eigh(d.T @ d)
    normal = vecs[:, 0]
    if normal[2] < 0:
        normal = -normal
    offset = -float(normal @ centre)
    inliers = np.flatnonzero(np.abs(p @ normal + offset) < distance)
    return PlaneFit(normal=normal, offset=offset, inliers=inliers)
