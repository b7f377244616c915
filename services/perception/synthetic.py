"""Synthetic L1-like LiDAR frames of a lab with walls and cylinders (analytic ray casting).

Used by the tests and the bench, and by the eval when ``--lidar synthetic`` is chosen.
The pattern imitates the Unitree L1: 360 deg azimuth x 90 deg elevation, non-repetitive
(a fresh random draw of directions per frame), ~21,600 points/s, per-point
time offsets, and motion distortion (every ray is cast from the sensor pose at its time).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from services.common.geometry import matrix_from_planar, matrix_to_quat, wrap_angle

from .core.odometry import BasePrior

__all__ = [
    "LabScene",
    "L1Pattern",
    "Trajectory",
    "unicycle_trajectory",
    "waypoint_follower",
    "cast_rays",
    "simulate_frame",
    "SyntheticFrame",
    "DEFAULT_SENSOR_IN_BASE",
    "LAB_LOOP",
]

# x y z qw qx qy qz: 0.28 m ahead of and 0.08 m above the base origin, level.
DEFAULT_SENSOR_IN_BASE = np.array([0.28, 0.0, 0.08, 1.0, 0.0, 0.0, 0.0])

# A loop through the gaps of services/common/scenarios/lab_gA.toml, >= 0.55 m from every centre.
LAB_LOOP = [
    (2.5, 2.0),
    (3.6, 2.1),
    (4.9, 2.1),
    (6.6, 2.6),
    (7.1, 3.3),
    (6.6, 3.6),
    (5.0, 3.2),
    (3.8, 3.1),
    (3.0, 3.5),
    (1.5, 3.1),
    (1.0, 2.5),
]


@dataclass
class LabScene:
    """A rectangular room [0, sx] x [0, sy] with vertical walls, a floor at z=0 and cylinders."""

    size: tuple[float, float] = (8.1, 5.4)
    walls: bool = True
    wall_height: float = 2.0
    cylinders: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 3)))  # (n, 3) x y r [m]
    cylinder_height: float = 1.0

    @classmethod
    def from_scenario(cls, sc) -> LabScene:
        return cls(
            tuple(sc.world.size), sc.world.walls, sc.world.wall_height, sc.obstacles_array(), sc.world.obstacle_height
        )


@dataclass
class L1Pattern:
    """Non-repetitive 360 x 90 deg scan directions in the sensor frame."""

    points_per_frame: int = 2160
    period: float = 0.1  # [s]
    el_min_deg: float = -35.0
    el_max_deg: float = 55.0
    seed: int = 0

    def directions(self, frame: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Unit directions (N, 3) and time offsets (N,) [s] of frame number ``frame``.

        Directions are a fresh uniform draw (in solid angle) per frame: a low-discrepancy
        lattice shifted frame to frame gives point-to-point ICP a systematic yaw bias,
        which the sim bridge's L1 pattern shows too (docs/perception.md).
        """
        n = self.points_per_frame
        rng = np.random.default_rng([self.seed, frame])
        az = rng.uniform(0.0, 2 * math.pi, n)
        s_lo, s_hi = math.sin(math.radians(self.el_min_deg)), math.sin(math.radians(self.el_max_deg))
        sz = rng.uniform(s_lo, s_hi, n)
        cz = np.sqrt(1 - sz**2)
        d = np.stack([cz * np.cos(az), cz * np.sin(az), sz], axis=1)
        t = np.arange(n, dtype=np.float64) * (self.period / n)
        return d, t


def cast_rays(scene: LabScene, origins: NDArray[np.float64], dirs: NDArray[np.float64]) -> NDArray[np.float64]:
    """Ranges [m] of rays against floor, walls and cylinders; inf where nothing is hit."""
    n = len(dirs)
    best = np.full(n, np.inf)
    ox, oy, oz = origins[:, 0], origins[:, 1], origins[:, 2]
    dx, dy, dz = dirs[:, 0], dirs[:, 1], dirs[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = -oz / dz  # floor
        best = np.where((t > 1e-6) & (t < best), t, best)
        if scene.walls:
            for axis, val in ((0, 0.0), (0, scene.size[0]), (1, 0.0), (1, scene.size[1])):
                o, d = (ox, dx) if axis == 0 else (oy, dy)
                t = (val - o) / d
                z = oz + t * dz
                ok = (t > 1e-6) & (z >= 0) & (z <= scene.wall_height) & (t < best)
                best = np.where(ok, t, best)
        a = dx**2 + dy**2
        for cx, cy, r in scene.cylinders:
            fx, fy = ox - cx, oy - cy
            b = 2 * (fx * dx + fy * dy)
            c = fx**2 + fy**2 - r**2
            disc = b**2 - 4 * a * c
            t = (-b - np.sqrt(np.maximum(disc, 0))) / (2 * a)
            z = oz + t * dz
            ok = (disc >= 0) & (t > 1e-6) & (z >= 0) & (z <= scene.cylinder_height) & (t < best)
            best = np.where(ok, t, best)
    return best


@dataclass
class Trajectory:
    """A planar base trajectory sampled at dt; base height constant."""

    t: NDArray[np.float64]
    x: NDArray[np.float64]
    y: NDArray[np.float64]
    yaw: NDArray[np.float64]
    v: NDArray[np.float64]
    w: NDArray[np.float64]
    height: float = 0.30

    def state(self, tq):
        """(x, y, yaw, v, omega) interpolated at times tq [s]."""
        tq = np.asarray(tq, dtype=float)
        x = np.interp(tq, self.t, self.x)
        y = np.interp(tq, self.t, self.y)
        yaw = np.interp(tq, self.t, np.unwrap(self.yaw))
        return x, y, yaw, np.interp(tq, self.t, self.v), np.interp(tq, self.t, self.w)

    def prior(self, tq: float) -> BasePrior:
        """The exact BaseState at time tq (a perfect onboard estimate)."""
        x, y, yaw, v, w = (float(a) for a in self.state(tq))
        T = matrix_from_planar(x, y, yaw, self.height)
        return BasePrior(
            np.array([x, y, self.height]),
            matrix_to_quat(T[:3, :3]),
            np.array([v * math.cos(yaw), v * math.sin(yaw), 0.0]),
            np.array([0.0, 0.0, w]),
        )

    @property
    def duration(self) -> float:
        return float(self.t[-1])

    def distance(self) -> float:
        return float(np.sum(np.hypot(np.diff(self.x), np.diff(self.y))))


def unicycle_trajectory(
    command, duration: float, start=(0.0, 0.0, 0.0), dt: float = 0.002, height: float = 0.30
) -> Trajectory:
    """Integrate x' = v cos(yaw), y' = v sin(yaw), yaw' = omega with (v, omega) = command(t, state)."""
    n = int(round(duration / dt)) + 1
    out = np.zeros((n, 6))
    x, y, yaw = start
    for k in range(n):
        t = k * dt
        v, w = command(t, (x, y, yaw))
        out[k] = (t, x, y, yaw, v, w)
        if abs(w) > 1e-9:
            x += v / w * (math.sin(yaw + w * dt) - math.sin(yaw))
            y -= v / w * (math.cos(yaw + w * dt) - math.cos(yaw))
        else:
            x += v * dt * math.cos(yaw)
            y += v * dt * math.sin(yaw)
        yaw += w * dt
    return Trajectory(out[:, 0], out[:, 1], out[:, 2], out[:, 3], out[:, 4], out[:, 5], height)


def waypoint_follower(
    waypoints, speed: float = 0.35, max_omega: float = 0.8, gain: float = 2.0, reach: float = 0.25, loop: bool = True
):
    """A (v, omega) command function that drives through waypoints (slows down to turn)."""
    wps = list(waypoints)
    idx = [0]

    def command(t, state):
        x, y, yaw = state
        tx, ty = wps[idx[0] % len(wps)]
        if math.hypot(tx - x, ty - y) < reach:
            idx[0] += 1
            if not loop and idx[0] >= len(wps):
                return 0.0, 0.0
            tx, ty = wps[idx[0] % len(wps)]
        err = math.atan2(ty - y, tx - x) - yaw
        err = wrap_angle(err)
        w = max(-max_omega, min(max_omega, gain * err))
        v = speed * max(0.0, math.cos(err)) ** 2
        return max(v, 0.3 * speed) if abs(err) < 1.2 else 0.0, w

    return command


@dataclass
class SyntheticFrame:
    points: NDArray[np.float32]  # (N, 3) sensor frame at each point's time [m]
    time_offsets: NDArray[np.float32]  # (N,) [s]
    sensor_in_base: NDArray[np.float64]  # (7,)
    t_start: float  # [s]
    period: float  # [s]
    prior: BasePrior  # exact base state at the frame end
    truth: NDArray[np.float64]  # 4x4 true base pose at the frame end


def simulate_frame(
    scene: LabScene,
    traj: Trajectory,
    frame: int,
    pattern: L1Pattern | None = None,
    sensor_in_base=DEFAULT_SENSOR_IN_BASE,
    noise: float = 0.01,
    rng: np.random.Generator | None = None,
) -> SyntheticFrame:
    """One distorted L1 frame starting at frame * period, with Gaussian range noise [m]."""
    pattern = pattern or L1Pattern()
    rng = rng or np.random.default_rng(frame)
    from services.common.geometry import pose_to_matrix

    T_bs = pose_to_matrix(sensor_in_base)
    d_s, toff = pattern.directions(frame)
    t0 = frame * pattern.period
    x, y, yaw, _, _ = traj.state(t0 + toff)
    c, s = np.cos(yaw), np.sin(yaw)
    # sensor pose in world per point: T_wb(t) T_bs
    R_bs, p_bs = T_bs[:3, :3], T_bs[:3, 3]
    d_b = d_s @ R_bs.T
    org = np.stack(
        [x + c * p_bs[0] - s * p_bs[1], y + s * p_bs[0] + c * p_bs[1], np.full_like(x, traj.height + p_bs[2])], axis=1
    )
    d_w = np.stack([c * d_b[:, 0] - s * d_b[:, 1], s * d_b[:, 0] + c * d_b[:, 1], d_b[:, 2]], axis=1)
    rng_true = cast_rays(scene, org, d_w)
    hit = np.isfinite(rng_true)
    r = rng_true[hit] + noise * rng.standard_normal(int(hit.sum()))
    pts = (d_s[hit] * r[:, None]).astype(np.float32)
    t_end = t0 + pattern.period
    xe, ye, yawe, _, _ = (float(a) for a in traj.state(t_end))
    return SyntheticFrame(
        pts,
        toff[hit].astype(np.float32),
        np.asarray(sensor_in_base, float),
        t0,
        pattern.period,
        traj.prior(t_end),
        matrix_from_planar(xe, ye, yawe, traj.height),
    )
