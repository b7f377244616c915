"""Simulated Unitree L1 LiDAR.

Scan pattern: the azimuth turns at ``horizontal_hz`` while the elevation sweeps the dome
(a triangle wave between ``elevation_min_deg`` and ``elevation_max_deg``) at
``vertical_hz``; the two rates have an irrational ratio, so the pattern never repeats and
successive frames fill the 360 x 90 deg field of view. Point n (a global index that runs
on across frames) is measured at ``n / points_per_second``.

Motion distortion is real: every ray leaves the sensor pose at its own time (interpolated
in a :class:`PoseTrack`), and its point is reported in the sensor frame at that time, as a
spinning LiDAR reports it. Rays are cast with ``mujoco.mj_multiRay`` in bins of
``ray_bin_s``; rays of one bin share the origin at the bin's middle (an origin error of at
most speed x ray_bin_s / 2, 0.4 mm at 0.4 m/s), while directions and the reported point use
each ray's own pose. Only the lab's geoms (group 0) are hit: the robot never sees itself.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np
import numpy.typing as npt

from services.common.geometry import quats_to_matrices
from services.go2_model import GEOM_GROUP_LAB, OBSTACLE_PREFIX, WALL_PREFIX

from .config import LidarCfg

__all__ = ["PoseTrack", "LidarFrame", "L1Lidar"]


@dataclass
class PoseTrack:
    """Sensor poses in the world over time: ``times`` (m,) [s], ``pos`` (m, 3) [m], ``quat`` (m, 4) (w, x, y, z)."""

    times: np.ndarray
    pos: np.ndarray
    quat: np.ndarray

    @staticmethod
    def static(pos: npt.ArrayLike, quat: npt.ArrayLike, t0: float = 0.0, t1: float = 1e9) -> PoseTrack:
        """A sensor that does not move."""
        p = np.asarray(pos, dtype=float)
        q = np.asarray(quat, dtype=float)
        return PoseTrack(np.array([t0, t1]), np.stack([p, p]), np.stack([q, q]))

    def positions_at(self, t: np.ndarray) -> np.ndarray:
        """Interpolated positions (n, 3) at times ``t`` (n,) [s]."""
        t = np.asarray(t, dtype=float)
        return np.stack([np.interp(t, self.times, self.pos[:, k]) for k in range(3)], axis=1)

    def at(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Interpolated positions (n, 3) and rotation matrices (n, 3, 3) at times ``t`` (n,) [s].

        Linear in position, normalised-linear (nlerp) in the quaternion; clamped at the ends.
        """
        t = np.asarray(t, dtype=float)
        ts = self.times
        i = np.clip(np.searchsorted(ts, t, side="right") - 1, 0, len(ts) - 2)
        span = ts[i + 1] - ts[i]
        a = np.clip(np.where(span > 0, (t - ts[i]) / np.where(span > 0, span, 1.0), 0.0), 0.0, 1.0)[:, None]
        p = self.pos[i] * (1 - a) + self.pos[i + 1] * a
        q0 = self.quat[i]
        q1 = self.quat[i + 1]
        q1 = np.where((np.sum(q0 * q1, axis=1) < 0)[:, None], -q1, q1)
        q = q0 * (1 - a) + q1 * a
        return p, quats_to_matrices(q)


@dataclass
class LidarFrame:
    """One frame: points in the sensor frame at each point's time, offsets from ``t0``."""

    t0: float  # frame start [s of stack time]
    period: float  # [s]
    points: np.ndarray  # (n, 3) float32 [m], sensor frame
    time_offsets: np.ndarray  # (n,) float32 [s], non-decreasing, in [0, period)
    intensity: np.ndarray  # (n,) float32 in [0, 1]
    geom_ids: np.ndarray  # (n,) int32: the geom each point lies on (evaluation only)
    points_world: np.ndarray  # (n, 3) float64 [m]: the true hit points without noise (evaluation only)
    rays_cast: int  # rays in the frame, including misses and out-of-range returns


class L1Lidar:
    """Casts L1 frames against a MuJoCo scene; deterministic given ``seed``."""

    def __init__(self, model: mujoco.MjModel, cfg: LidarCfg | None = None, seed: int = 0):
        cfg = cfg or LidarCfg()
        self.m = model
        self.cfg = cfg
        self.rng = np.random.default_rng(np.random.SeedSequence([seed, 0x11DA7]))
        self.next_index = 0
        self.geomgroup = np.zeros(6, dtype=np.uint8)
        self.geomgroup[GEOM_GROUP_LAB] = 1
        refl = np.full(model.ngeom, 0.3)  # floor and anything else
        for g in range(model.ngeom):
            name = model.geom(g).name
            if name.startswith(OBSTACLE_PREFIX):
                refl[g] = 0.8
            elif name.startswith(WALL_PREFIX):
                refl[g] = 0.6
        self.reflectivity = refl

    def pattern(self, n0: int, n: int) -> tuple[np.ndarray, np.ndarray]:
        """Times since point 0 (n,) [s] and unit directions (n, 3) in the sensor frame of points n0..n0+n-1."""
        c = self.cfg
        k = np.arange(n0, n0 + n, dtype=np.float64)
        t = k / c.points_per_second
        az = 2 * np.pi * np.mod(c.horizontal_hz * t, 1.0)
        tri = 1.0 - np.abs(2.0 * np.mod(c.vertical_hz * t, 1.0) - 1.0)
        el = np.deg2rad(c.elevation_min_deg + (c.elevation_max_deg - c.elevation_min_deg) * tri)
        ce = np.cos(el)
        return t, np.stack([ce * np.cos(az), ce * np.sin(az), np.sin(el)], axis=1)

    def scan(self, data: mujoco.MjData, track: PoseTrack, t0: float) -> LidarFrame:
        """Cast the next frame, starting at stack time ``t0`` [s], with the sensor moving along ``track``.

        ``data`` must hold the lab's geom poses (any ``mj_forward``/``mj_kinematics`` does;
        the lab is static, so casting after the frame is the same as casting during it).
        """
        self.begin_frame(t0)
        return self.end_frame(data, track)

    # -- chunked casting: begin_frame, cast_until (any number of times), end_frame ---------
    def begin_frame(self, t0: float) -> None:
        """Start the next frame at stack time ``t0`` [s]: its rays and their times are fixed now."""
        c = self.cfg
        n = c.points_per_frame
        _, self._dirs = self.pattern(self.next_index, n)
        self.next_index += n
        self._off = np.arange(n) / c.points_per_second  # point i at t0 + i / pps
        self._t0 = t0
        nb = max(1, int(round(c.frame_period / c.ray_bin_s)))
        self._edges = np.searchsorted(self._off, np.arange(nb + 1) * c.ray_bin_s - 1e-12)
        self._edges[-1] = n
        self._bin = 0  # next bin to cast
        self._parts: list[tuple[Any, ...]] = []

    def cast_until(self, data: mujoco.MjData, track: PoseTrack, t: float) -> None:
        """Cast every bin of the current frame that ends at or before stack time ``t`` [s]."""
        c = self.cfg
        nb = len(self._edges) - 1
        b1 = min(nb, int(np.floor((t - self._t0) / c.ray_bin_s + 1e-9)))
        if b1 > self._bin:
            self._cast_bins(data, track, self._bin, b1)
            self._bin = b1

    def end_frame(self, data: mujoco.MjData, track: PoseTrack) -> LidarFrame:
        """Cast what is left and return the frame."""
        nb = len(self._edges) - 1
        if self._bin < nb:
            self._cast_bins(data, track, self._bin, nb)
            self._bin = nb
        parts = self._parts
        cat = [np.concatenate([p[i] for p in parts]) for i in range(5)] if parts else None
        c = self.cfg
        if cat is None:
            z = np.zeros((0, 3))
            cat = [z, np.zeros(0), np.zeros(0), np.zeros(0, dtype=np.int32), z]
        pts, off, inten, gid, hit_w = cat
        return LidarFrame(
            t0=self._t0,
            period=c.frame_period,
            points=pts.astype(np.float32),
            time_offsets=off.astype(np.float32),
            intensity=inten.astype(np.float32),
            geom_ids=gid.astype(np.int32),
            points_world=hit_w,
            rays_cast=c.points_per_frame,
        )

    def _cast_bins(self, data: mujoco.MjData, track: PoseTrack, b0: int, b1: int) -> None:
        c = self.cfg
        e = self._edges
        lo0, hi1 = int(e[b0]), int(e[b1])
        n = hi1 - lo0
        if n <= 0:
            return
        t0 = self._t0
        off = self._off[lo0:hi1]
        dirs = self._dirs[lo0:hi1]
        p_s, r_s = track.at(t0 + off)
        dw = np.ascontiguousarray(np.einsum("nij,nj->ni", r_s, dirs))
        dw_flat = dw.reshape(-1)
        dist = np.empty(n)
        gid = np.empty(n, dtype=np.int32)
        normal_flat = np.empty(3 * n)
        origin = np.empty((n, 3))
        origins = track.positions_at(t0 + (np.arange(b0, b1) + 0.5) * c.ray_bin_s)
        gg, cutoff, m = self.geomgroup, c.range_max + 1.0, self.m
        for j, b in enumerate(range(b0, b1)):
            lo, hi = int(e[b]) - lo0, int(e[b + 1]) - lo0
            if hi <= lo:
                continue
            o = origins[j]
            origin[lo:hi] = o
            mujoco.mj_multiRay(
                m,
                data,
                o,
                dw_flat[3 * lo : 3 * hi],
                gg,
                1,
                -1,
                gid[lo:hi],
                dist[lo:hi],
                normal_flat[3 * lo : 3 * hi],
                hi - lo,
                cutoff,
            )
        normal = normal_flat.reshape(n, 3)
        hit_w = origin + dw * dist[:, None]
        # distance from each ray's own sensor position (the origin shift is within a bin)
        true_r = np.einsum("ni,ni->n", hit_w - p_s, dw)
        noisy = true_r + (self.rng.normal(0.0, c.range_noise_std, n) if c.range_noise_std > 0 else 0.0)
        ok = (gid >= 0) & (dist >= 0) & (noisy >= c.range_min) & (noisy <= c.range_max)
        pts = dirs[ok] * noisy[ok, None]
        cosi = np.abs(np.einsum("ni,ni->n", normal[ok], dw[ok]))
        inten = np.clip(self.reflectivity[gid[ok]] * cosi, 0.0, 1.0)
        self._parts.append((pts, off[ok], inten, gid[ok], hit_w[ok]))
