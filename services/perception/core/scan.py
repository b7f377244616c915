"""Validation and preparation of one LiDAR frame: shape checks, range clip, base frame, deskew."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from services.common.geometry import pose_to_matrix, se3_exp_points
from shared_msgs.errors import TandemError

__all__ = ["BadScan", "PreparedScan", "prepare_scan", "deskew"]


class BadScan(TandemError, ValueError):
    """A frame that cannot be used; ``reason`` is a short key for counting (empty, nan, shape, ...)."""

    def __init__(self, reason: str, detail: str):
        super().__init__(f"{reason}: {detail}")
        self.reason = reason


@dataclass
class PreparedScan:
    """A validated frame in the base frame at the time of the frame's end."""

    points: NDArray[np.float64]  # (N, 3) float64, base frame at t_ref (deskewed if asked) [m]
    times: NDArray[np.float64]  # (N,) float64, measurement time minus t_ref (<= 0) [s]
    sensor_in_base: NDArray[np.float64]  # 4x4
    n_raw: int  # points received
    n_dropped_range: int  # points outside [min_range, max_range]


def deskew(
    points: NDArray[np.float64], times: NDArray[np.float64], twist: NDArray[np.float64] | None
) -> NDArray[np.float64]:
    """Move every point to the base frame at the reference time t_ref.

    With a constant body twist xi over the frame, the base pose at t_i is
    T(t_ref) exp((t_i - t_ref) xi); so p_ref = exp((t_i - t_ref) xi) p_i. ``times`` holds
    t_i - t_ref [s]. Without a twist the points are returned unchanged.
    """
    if twist is None:
        return points
    return se3_exp_points(np.asarray(twist, dtype=float), times, points)


def prepare_scan(
    points: ArrayLike,
    time_offsets: ArrayLike,
    sensor_in_base: ArrayLike,
    frame_period: float,
    min_range: float,
    max_range: float,
    min_points: int,
    twist: NDArray[np.float64] | None,
) -> PreparedScan:
    """Validate a LidarScan's arrays and return its points in the base frame at frame end.

    Raises :class:`BadScan` (never repairs): wrong shapes or dtypes, NaN/inf anywhere,
    mismatched time offsets, times outside [0, frame_period], fewer than ``min_points``
    points in range.
    """
    pts = np.asarray(points)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise BadScan("shape", f"points must be (N, 3), got {pts.shape}")
    n_raw = pts.shape[0]
    if n_raw == 0:
        raise BadScan("empty", "the frame has no points")
    if not np.issubdtype(pts.dtype, np.floating):
        raise BadScan("dtype", f"points must be floating point, got {pts.dtype}")
    t = np.asarray(time_offsets)
    if t.shape != (n_raw,):
        raise BadScan("shape", f"time_offsets must be ({n_raw},), got {t.shape}")
    sib = np.asarray(sensor_in_base, dtype=float)
    if sib.shape != (7,):
        raise BadScan("shape", f"sensor_in_base must be (7,), got {sib.shape}")
    if not (np.isfinite(pts).all() and np.isfinite(t).all() and np.isfinite(sib).all()):
        raise BadScan("nan", "points, time_offsets or sensor_in_base contain NaN or inf")
    qn = np.linalg.norm(sib[3:])
    if not 0.9 < qn < 1.1:
        raise BadScan("pose", f"sensor_in_base quaternion norm {qn:.3f} is not ~1")
    if not np.isfinite(frame_period) or frame_period <= 0:
        raise BadScan("period", f"frame_period must be positive, got {frame_period}")
    if t.min() < -1e-6 or t.max() > frame_period + 1e-3:
        raise BadScan("time", f"time_offsets span [{t.min():.4f}, {t.max():.4f}] s, outside [0, {frame_period}]")
    pts = pts.astype(np.float64)
    rng = np.linalg.norm(pts, axis=1)
    keep = (rng >= min_range) & (rng <= max_range)
    n_keep = int(keep.sum())
    if n_keep < min_points:
        raise BadScan("sparse", f"{n_keep} points in range [{min_range}, {max_range}] m, need {min_points}")
    T_bs = pose_to_matrix(sib)
    pb = pts[keep] @ T_bs[:3, :3].T + T_bs[:3, 3]
    times = t[keep].astype(np.float64) - float(frame_period)
    pb = deskew(pb, times, twist)
    return PreparedScan(pb, times, T_bs, n_raw, n_raw - n_keep)
