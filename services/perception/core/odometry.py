"""LiDAR odometry: KISS-ICP's registration, voxel map and adaptive threshold, with our guess.

We use the pieces of ``kiss_icp.kiss_icp.KissICP`` (Vizzo et al., RA-L 2023) directly
instead of ``KissICP.register_frame`` for three reasons: the initial guess is the
base_state motion (not KISS's constant-velocity model) when it is known; the deskew uses
the per-point time offsets and the base twist (KISS normalises the times to the frame and
uses its last delta); and a frame may be skipped (bad input) without disturbing the map.
Points are registered in the *base* frame, so the estimated pose is the base in the
odometry frame, which is aligned at start with the scenario start pose.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from kiss_icp.config import KISSConfig
from kiss_icp.mapping import get_voxel_hash_map
from kiss_icp.registration import get_registration
from kiss_icp.threshold import get_threshold_estimator
from kiss_icp.voxelization import voxel_down_sample
from numpy.typing import NDArray

from services.common.geometry import (
    matrix_from_planar,
    matrix_from_xyz_quat,
    planar_from_matrix,
    twist_from_velocities,
    wrap_angle,
)

from .config import OdometryCfg
from .quality import Registration, registration_quality
from .scan import PreparedScan

__all__ = ["BasePrior", "OdometryEstimate", "LidarOdometry", "kiss_config"]


@dataclass
class BasePrior:
    """The robot's own base estimate (BaseState) at the frame's reference time."""

    position: NDArray[np.float64]  # (3,) world [m]
    quat: NDArray[np.float64]  # (4,) (w, x, y, z), world <- base
    lin_vel: NDArray[np.float64]  # (3,) world [m/s]
    ang_vel: NDArray[np.float64]  # (3,) base frame [rad/s]

    def matrix(self) -> NDArray[np.float64]:
        return matrix_from_xyz_quat(self.position, self.quat)

    def twist(self) -> NDArray[np.float64]:
        """Body twist (v_b, omega_b) [m/s, rad/s]."""
        return twist_from_velocities(self.matrix()[:3, :3], self.lin_vel, self.ang_vel)

    def valid(self) -> bool:
        arrs = (self.position, self.quat, self.lin_vel, self.ang_vel)
        return all(np.isfinite(a).all() for a in arrs) and 0.9 < float(np.linalg.norm(self.quat)) < 1.1


@dataclass
class OdometryEstimate:
    """One frame's odometry output."""

    pose: NDArray[np.float64]  # 4x4 base in the odometry frame
    x: float  # [m]
    y: float  # [m]
    yaw: float  # [rad]
    covariance: NDArray[np.float64]  # (3, 3) of (x, y, yaw) [m^2, rad^2]: the fusion's posterior
    degraded: bool  # True: not registered; the pose is the base_state (or constant-velocity) prediction
    reason: str  # "" | "bootstrap" | "standing" | "bad_scan:<reason>" | "icp_rejected" | "no_lidar"
    guess: str  # "base_state" | "constant_velocity" | "start"
    sigma: float  # KISS adaptive threshold used [m]
    n_source: int  # points registered


def kiss_config(cfg: OdometryCfg) -> KISSConfig:
    """KISS-ICP's own config object filled from ours (its factories take it)."""
    k = KISSConfig()
    k.data.max_range = cfg.max_range
    k.data.min_range = cfg.min_range
    k.data.deskew = cfg.deskew
    k.mapping.voxel_size = cfg.voxel_size
    k.mapping.max_points_per_voxel = cfg.max_points_per_voxel
    k.registration.max_num_iterations = cfg.max_num_iterations
    k.registration.convergence_criterion = cfg.convergence_criterion
    k.registration.max_num_threads = cfg.max_num_threads
    k.adaptive_threshold.initial_threshold = cfg.initial_threshold
    k.adaptive_threshold.min_motion_th = cfg.min_motion_th
    return k


def _relative_rotation_angle(T: NDArray[np.float64]) -> float:
    c = (np.trace(T[:3, :3]) - 1.0) / 2.0
    return math.acos(max(-1.0, min(1.0, c)))


class LidarOdometry:
    """KISS-ICP odometry of the base, with base_state guesses and degraded fallback."""

    def __init__(self, cfg: OdometryCfg):
        self.cfg = cfg
        k = kiss_config(cfg)
        self.registration = get_registration(k)
        self.local_map = get_voxel_hash_map(k)
        self.threshold = get_threshold_estimator(k)
        self.pose: NDArray[np.float64] | None = None  # last estimate (odom <- base)
        self.last_delta = np.eye(4)  # last frame-to-frame motion (base frame)
        self._prior_prev: NDArray[np.float64] | None = None  # base_state matrix at the last frame
        self.n_degraded_run = 0
        self.frames = 0
        self._innov_mean = np.zeros(3)
        self._key_pose: NDArray[np.float64] | None = None  # pose of the last frame added to the map
        self._reg_prior: NDArray[np.float64] | None = None  # base_state at the last registration
        self.P = np.diag([cfg.initial_sigma_xy**2, cfg.initial_sigma_xy**2, cfg.initial_sigma_yaw**2])
        self._align: NDArray[np.float64] | None = None  # odom <- base_state world, planar
        self.last_registration = Registration()  # the last frame's correspondences (quality.py)

    def set_reference(self, prior: BasePrior) -> None:
        """Align the odometry frame: the base_state pose ``prior`` (the robot at the scenario
        start, before it moves) maps onto ``cfg.start``. Without a call, the first frame's
        base_state is taken as the start."""
        B = prior.matrix()
        x, y, yaw = planar_from_matrix(B)
        self._align = matrix_from_planar(*self.cfg.start) @ np.linalg.inv(matrix_from_planar(x, y, yaw))

    # -- guesses -----------------------------------------------------------------------
    def _start_pose(self, prior: BasePrior | None) -> NDArray[np.float64]:
        x, y, yaw = self.cfg.start
        if prior is None:
            return matrix_from_planar(x, y, yaw, self.cfg.base_height)
        if self._align is None:
            self.set_reference(prior)
        assert self._align is not None
        return self._align @ prior.matrix()

    def guess(self, prior: BasePrior | None) -> tuple[NDArray[np.float64], str]:
        """Predicted pose of this frame: last pose times the base_state motion (or the last delta)."""
        assert self.pose is not None
        if prior is not None and self._prior_prev is not None:
            delta = np.linalg.inv(self._prior_prev) @ prior.matrix()
            return self.pose @ delta, "base_state"
        return self.pose @ self.last_delta, "constant_velocity"

    def deskew_twist(self, prior: BasePrior | None, frame_period: float) -> NDArray[np.float64] | None:
        """Body twist for deskewing: base_state velocities, else the last delta over one period."""
        if not self.cfg.deskew:
            return None
        if prior is not None:
            if self.cfg.deskew_twist == "frame_motion" and self._prior_prev is not None:
                # the base_state motion over the frame (last frame end -> this one): exact on
                # average when the speed changes inside the frame, where the end velocities are
                # not (a turn command stepping 0.1 -> 0.8 rad/s swung 5 m-away points by 0.3 m)
                from scipy.spatial.transform import Rotation

                d = np.linalg.inv(self._prior_prev) @ prior.matrix()
                return np.concatenate([d[:3, 3], Rotation.from_matrix(d[:3, :3]).as_rotvec()]) / frame_period
            return prior.twist()
        if self.pose is None:
            return None
        from scipy.spatial.transform import Rotation

        d = self.last_delta
        return np.concatenate([d[:3, 3], Rotation.from_matrix(d[:3, :3]).as_rotvec()]) / frame_period

    # -- covariance and fusion ---------------------------------------------------------
    def _predict_cov(self, guess: str) -> None:
        c = self.cfg
        if guess == "base_state":
            q = np.diag([c.q_xy**2, c.q_xy**2, c.q_yaw**2])
        else:
            q = np.diag([c.q_cv_xy**2, c.q_cv_xy**2, c.q_cv_yaw**2])
        # adaptive part: a persistent innovation means the prediction drifts (a biased
        # base_state); its running mean inflates the process noise so ICP takes over
        self.P = self.P + q + np.diag(self._innov_mean**2)

    def _fuse(self, initial: NDArray[np.float64], icp: NDArray[np.float64]) -> NDArray[np.float64]:
        """Kalman update of the planar pose: prediction ``initial`` (covariance self.P), measurement
        ``icp`` (covariance diag(sigma_xy^2, sigma_xy^2, sigma_yaw^2)). Height, roll and pitch are
        ICP's (the floor fixes them)."""
        c = self.cfg
        R = np.diag([c.sigma_xy**2, c.sigma_xy**2, c.sigma_yaw**2])
        K = self.P @ np.linalg.inv(self.P + R)
        xp, yp, ap = planar_from_matrix(initial)
        xm, ym, am = planar_from_matrix(icp)
        innov = np.array([xm - xp, ym - yp, wrap_angle(am - ap)])
        a = self.cfg.innovation_smoothing
        self._innov_mean = (1 - a) * self._innov_mean + a * innov
        dx = K @ innov
        self.P = (np.eye(3) - K) @ self.P
        self.P = 0.5 * (self.P + self.P.T)
        yaw_f = ap + dx[2]
        R_tilt = matrix_from_planar(0, 0, -am)[:3, :3] @ icp[:3, :3]
        T = matrix_from_planar(xp + dx[0], yp + dx[1], yaw_f, float(icp[2, 3]))
        T[:3, :3] = T[:3, :3] @ R_tilt
        return T

    def _estimate(
        self,
        pose: NDArray[np.float64],
        degraded: bool,
        reason: str,
        guess: str,
        sigma: float = 0.0,
        n_source: int = 0,
    ) -> OdometryEstimate:
        x, y, yaw = planar_from_matrix(pose)
        return OdometryEstimate(pose.copy(), x, y, yaw, self.P.copy(), degraded, reason, guess, sigma, n_source)

    def _advance(self, new_pose: NDArray[np.float64], prior: BasePrior | None) -> None:
        if self.pose is not None:
            self.last_delta = np.linalg.inv(self.pose) @ new_pose
        self.pose = new_pose
        self._prior_prev = prior.matrix() if prior is not None else None
        self.frames += 1

    # -- frames ------------------------------------------------------------------------
    def skip(self, prior: BasePrior | None, reason: str) -> OdometryEstimate:
        """A frame that cannot be registered: follow the prediction, say so (degraded)."""
        self.last_registration = Registration()
        if self.pose is None:
            new, g = self._start_pose(prior), "start"
        else:
            new, g = self.guess(prior)
            self._predict_cov(g)
        self.n_degraded_run += 1
        self._advance(new, prior)
        return self._estimate(new, True, reason, g)

    def _thin_floor(self, points: NDArray[np.float64], guess: NDArray[np.float64]) -> NDArray[np.float64]:
        """Floor points thinned to one per ``ground_voxel``.

        The L1 looks down: ~90 % of its returns are floor within a metre of the robot.
        They fix only z, roll and pitch, and with point-to-point ICP a moving robot's new
        floor points find their nearest map neighbours behind it (a bias); a few suffice.
        """
        z = points @ guess[2, :3] + guess[2, 3]
        floor = z < self.cfg.ground_height
        if not floor.any():
            return points
        thin = voxel_down_sample(points[floor], self.cfg.ground_voxel)
        return np.vstack([points[~floor], thin])

    def _is_keyframe(self, pose: NDArray[np.float64]) -> bool:
        """Keyframes only: a standing robot adding every frame to the map would ratchet
        the L1 pattern's small registration bias into drift (we measured ~0.7 deg/3 s)."""
        if self._key_pose is None or (self.cfg.keyframe_distance <= 0 and self.cfg.keyframe_angle <= 0):
            return True
        d = np.linalg.inv(self._key_pose) @ pose
        return bool(
            np.linalg.norm(d[:3, 3]) >= self.cfg.keyframe_distance
            or _relative_rotation_angle(d) >= self.cfg.keyframe_angle
        )

    def register(self, scan: PreparedScan, prior: BasePrior | None) -> OdometryEstimate:
        """Register a prepared (base-frame, deskewed) frame, fuse, update the local map."""
        self.last_registration = Registration()
        if self.pose is None:
            initial, g = self._start_pose(prior), "start"
        else:
            initial, g = self.guess(prior)
            self._predict_cov(g)
        pts = self._thin_floor(scan.points, initial)
        frame_ds = voxel_down_sample(pts, self.cfg.voxel_size * 0.5)
        source = voxel_down_sample(frame_ds, self.cfg.voxel_size * 1.5)
        if g == "start" or self.local_map.empty() or (self.frames < self.cfg.bootstrap_frames and prior is not None):
            self.local_map.update(frame_ds, initial)
            self._key_pose = initial
            self.n_degraded_run = 0
            self._advance(initial, prior)
            return self._estimate(initial, False, "bootstrap", g, self.cfg.initial_threshold, len(source))
        sigma = max(float(self.threshold.get_threshold()), self.cfg.min_threshold)
        if prior is not None and self._reg_prior is not None:
            moved = np.linalg.inv(self._reg_prior) @ prior.matrix()
            if (
                np.linalg.norm(moved[:2, 3]) < self.cfg.min_motion
                and _relative_rotation_angle(moved) < self.cfg.min_rotation
            ):
                # standing: registering the L1's shifting pattern against the map would only
                # add its small bias; keep the prediction (not degraded)
                self._advance(initial, prior)
                self.n_degraded_run = 0
                return self._estimate(initial, False, "standing", g, sigma, len(source))
        if prior is not None:
            self._reg_prior = prior.matrix()
        icp = self.registration.align_points_to_map(
            points=source,
            voxel_map=self.local_map,
            initial_guess=initial,
            max_correspondance_distance=3.0 * sigma,
            kernel=sigma,
        )
        deviation = np.linalg.inv(initial) @ icp
        if (
            not np.isfinite(icp).all()
            or np.linalg.norm(deviation[:3, 3]) > self.cfg.max_guess_deviation_m
            or _relative_rotation_angle(deviation) > self.cfg.max_guess_deviation_rad
        ):
            self.n_degraded_run += 1
            self._advance(initial, prior)
            return self._estimate(initial, True, "icp_rejected", g, sigma, len(source))
        self.threshold.update_model_deviation(deviation)
        # quality of this registration, against the map before this frame joins it
        self.last_registration = registration_quality(self.local_map.point_cloud(), source, icp, sigma)
        new = self._fuse(initial, icp)
        if self._is_keyframe(new):
            self.local_map.update(frame_ds, new)
            self._key_pose = new
        self.n_degraded_run = 0
        self._advance(new, prior)
        return self._estimate(new, False, "", g, sigma, len(source))
