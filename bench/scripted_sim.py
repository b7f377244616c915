"""Scripted motions of the MuJoCo Go2 (the sim bridge's SimCore) to test the go2_bridge estimator.

Two scripted motions, independent of the locomotion stack, give the estimator real contact
dynamics, IMU and foot-force signals with known truth:

* ``sway``: all four feet planted, the base swayed (x, y, z sinusoids) by joint PD targets
  from inverse kinematics (kp 60, kd 5); the robot stands on its own.
* ``trot``: a diagonal trot (period 0.4 s, duty 0.5, 6 cm foot lift) walking forward at
  ``speed`` by joint PD targets from inverse kinematics about a scripted base path. An open
  loop trot does not balance, so a **support** (a spring-damper on the base towards the
  scripted pose, like a gantry, via MuJoCo ``xfrc_applied``) keeps it upright; the legs
  still carry the weight in stance, touch down, roll and slip under MuJoCo's contact model.
  The support carries no weight at the nominal pose (no gravity compensation).

``run_scripted`` steps SimCore, feeds each go2/low_state to the estimator and returns the
per-tick estimate and truth; ``calibrate_foot_compliance`` fits the simulated feet's sink per
newton on the sway. The locomotion stack's own trot is in bench/estimator_loop.py.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np
import numpy.typing as npt

from services.go2_bridge.core.estimator import EstimatorConfig, EstimatorInput, LinearKalmanEstimator
from services.go2_bridge.core.kinematics import LegKinematics
from services.go2_model import FOOT_SITES, HOME_JOINT_ANGLES
from services.sim_bridge.core import LidarCfg, SimCfg, SimCore, TickObserver, TickOutputs
from shared_msgs.codec import Header
from shared_msgs.errors import TandemError
from shared_msgs.go2 import LowCmd, LowState

__all__ = [
    "MotionCfg",
    "MotionError",
    "ScriptedRun",
    "run_scripted",
    "leg_ik",
    "calibrate_foot_compliance",
    "estimator_input",
    "metrics",
]

FloatArray = npt.NDArray[np.float64]
MOTIONS = ("trot", "sway")


class MotionError(TandemError, ValueError):
    """Bad scripted-motion setting; the message names the value and the valid choices or range."""


@dataclass(frozen=True)
class MotionCfg:
    motion: str = "trot"  # "trot" | "sway"
    duration_s: float = 10.0  # [s]
    speed: float = 0.3  # trot forward speed [m/s]
    period_s: float = 0.4  # gait period [s]
    lift: float = 0.06  # swing foot lift [m]
    height: float = 0.27  # scripted base height [m]
    kp: float = 60.0  # joint PD [N*m/rad]
    kd: float = 3.0  # [N*m*s/rad]
    support_kp: float = 3000.0  # base support spring in y and z, trot only [N/m]
    support_kd: float = 150.0  # [N*s/m]
    support_kp_x: float = 3000.0  # along the walking direction (0: the legs alone propel the base,
    support_kd_x: float = 150.0  # which then slip and reach ~0.12 m/s only) [N/m], [N*s/m]
    support_kr: float = 300.0  # [N*m/rad]
    support_kw: float = 15.0  # [N*m*s/rad]
    seed: int = 0
    warmup_s: float = 1.0  # excluded from the metrics [s]

    def __post_init__(self) -> None:
        if self.motion not in MOTIONS:
            raise MotionError.choice("motion", self.motion, MOTIONS)
        if self.duration_s <= self.warmup_s:
            raise MotionError(f"duration_s: {self.duration_s!r} s must exceed warmup_s ({self.warmup_s!r} s)")


@dataclass
class ScriptedRun:
    """Per-tick estimate and truth of one run."""

    cfg: MotionCfg
    t: FloatArray  # [s]
    est_pos: FloatArray  # (n, 3) [m]
    est_vel: FloatArray  # (n, 3) [m/s]
    true_pos: FloatArray
    true_vel: FloatArray
    trust: FloatArray  # (n, 4) contact trust
    foot_force: FloatArray  # (n, 4) [N]
    base_vel: FloatArray  # baseline: leg odometry alone (no filter, no IMU) [m/s]
    base_height: FloatArray  # [m]
    update_ms: FloatArray  # estimator update compute time per tick [ms]
    metrics: dict[str, Any] = field(default_factory=dict)


def estimator_input(ls: LowState) -> EstimatorInput:
    """What the estimator reads of one go2/low_state."""
    a = np.asarray
    return EstimatorInput(a(ls.q), a(ls.dq), a(ls.imu_quat), a(ls.gyro), a(ls.accel), a(ls.foot_force))


def leg_ik(kin: LegKinematics, targets: FloatArray, q0: FloatArray, iters: int = 20) -> FloatArray:
    """Joint angles (12,) putting each foot centre at ``targets`` (4, 3) in the base frame."""
    import pinocchio as pin

    q = np.array(q0, float)
    model, data = kin.model, kin.data
    qq = pin.neutral(model)
    for _ in range(iters):
        qq[7:] = q
        pin.forwardKinematics(model, data, qq)
        pin.updateFramePlacements(model, data)
        pin.computeJointJacobians(model, data, qq)
        err_max = 0.0
        for i, fid in enumerate(kin.frame_ids):
            e = targets[i] - data.oMf[fid].translation
            err_max = max(err_max, float(np.abs(e).max()))
            J = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)[:3, 6 + 3 * i : 9 + 3 * i]
            q[3 * i : 3 * i + 3] += np.linalg.solve(J.T @ J + 1e-6 * np.eye(3), J.T @ e)
        if err_max < 1e-9:
            break
    return q


def _nominal_feet(kin: LegKinematics, height: float) -> FloatArray:
    p = kin(HOME_JOINT_ANGLES, np.zeros(12)).p_foot.copy()
    p[:, 2] = -height + kin.foot_radius  # sphere centre one radius above the floor
    return p


def _trot_table(kin: LegKinematics, cfg: MotionCfg, tick_s: float) -> tuple[FloatArray, FloatArray]:
    """Joint targets over one gait period (periodic in the base frame)."""
    n = int(round(cfg.period_s / tick_s))
    nom = _nominal_feet(kin, cfg.height)
    step = cfg.speed * cfg.period_s / 2  # distance the base moves during one stance
    phase_off = np.array([0.0, 0.5, 0.5, 0.0])  # FR+RL, FL+RR
    qs = np.empty((n, 12))
    q = HOME_JOINT_ANGLES.copy()
    for k in range(n):
        s = k / n
        tg = nom.copy()
        for i in range(4):
            ph = (s + phase_off[i]) % 1.0
            if ph < 0.5:  # stance: foot moves back relative to the base
                u = ph / 0.5
                tg[i, 0] += step / 2 - step * u
            else:  # swing: forward, lifted
                u = (ph - 0.5) / 0.5
                tg[i, 0] += -step / 2 + step * (0.5 - 0.5 * math.cos(math.pi * u))
                tg[i, 2] += cfg.lift * math.sin(math.pi * u)
        q = leg_ik(kin, tg, q, iters=30 if k == 0 else 8)
        qs[k] = q
    dqs = (np.roll(qs, -1, axis=0) - np.roll(qs, 1, axis=0)) / (2 * tick_s)
    return qs, dqs


def _sway_targets(kin: LegKinematics, cfg: MotionCfg, t: float, q0: FloatArray) -> FloatArray:
    nom = _nominal_feet(kin, cfg.height)
    off = np.array(
        [
            0.02 * math.sin(2 * math.pi * 0.4 * t),
            0.03 * math.sin(2 * math.pi * 0.5 * t),
            0.025 * math.sin(2 * math.pi * 0.7 * t),
        ]
    )
    return leg_ik(kin, nom - off, q0, iters=4)


def calibrate_foot_compliance(duration_s: float = 4.0) -> dict[str, Any]:
    """Foot sink per newton of the simulated contact, from the scripted *sway* (not the trot).

    Fits (foot sphere bottom height) = -c F + z0 over the stance samples of MuJoCo's touch
    force (``low_state.foot_force``) and foot site height after each tick. On the robot the same
    figure comes from the rubber feet: measure the base height standing on four and on
    three legs. Returns {"foot_compliance": c [m/N], "offset_m": z0, "samples": n}.
    """
    captured: list[tuple[float, float]] = []

    def feet(core: SimCore, out: TickOutputs) -> None:
        force = np.asarray(out.low_state.foot_force)
        for i, site in enumerate(FOOT_SITES):
            sid = mujoco.mj_name2id(core.m, mujoco.mjtObj.mjOBJ_SITE, site)
            captured.append((float(force[i]), float(core.d.site_xpos[sid][2] - core.params.foot_radius)))

    run_scripted(MotionCfg(motion="sway", duration_s=duration_s), observer=feet)
    a = np.array(captured)
    a = a[a[:, 0] > 5.0]
    slope, z0 = np.polyfit(a[:, 0], a[:, 1], 1)
    return {"foot_compliance": float(max(0.0, -slope)), "offset_m": float(z0), "samples": int(len(a))}


def run_scripted(
    cfg: MotionCfg | None = None,
    est_cfg: EstimatorConfig | None = None,
    progress: Callable[[float], None] | None = None,
    observer: TickObserver | None = None,
) -> ScriptedRun:
    """Run one scripted motion in MuJoCo with the estimator on go2/low_state; metrics vs truth.

    ``progress(t)`` every 5 s of stack time; ``observer`` is handed to the SimCore (called every tick).
    """
    cfg = cfg or MotionCfg()
    est_cfg = est_cfg or EstimatorConfig()
    sim = SimCore(None, SimCfg(lidar=LidarCfg(enabled=False), seed=cfg.seed), observer=observer)
    tick_s = sim.cfg.tick_s
    kin = LegKinematics()
    est = LinearKalmanEstimator(est_cfg, kin)
    n = int(round(cfg.duration_s / tick_s))
    base_id = mujoco.mj_name2id(sim.m, mujoco.mjtObj.mjOBJ_BODY, "base")
    if cfg.motion == "trot":
        table_q, table_dq = _trot_table(kin, cfg, tick_s)
    q_prev = sim.d.qpos[7:].copy()
    out_t = np.empty(n)
    ep, ev, tp, tv = (np.empty((n, 3)) for _ in range(4))
    tr, ff = np.empty((n, 4)), np.empty((n, 4))
    bv, bh, um = np.empty((n, 3)), np.empty(n), np.empty(n)
    ramp = 0.5  # [s] blend from the start pose into the motion
    x0 = sim.d.qpos[0:3].copy()
    q_start = sim.d.qpos[7:].copy()
    for k in range(n):
        t = k * tick_s
        a = min(1.0, t / ramp)
        if cfg.motion == "trot":
            j = k % len(table_q)
            q_des = (1 - a) * q_start + a * table_q[j]
            dq_des = a * table_dq[j]
            # support: spring-damper towards the scripted base pose
            t_move = max(0.0, t - ramp)
            p_ref = np.array([x0[0] + cfg.speed * t_move, x0[1], cfg.height])
            v_ref = np.array([cfg.speed if t > ramp else 0.0, 0.0, 0.0])
            d = sim.d
            kp_s = np.array([cfg.support_kp_x, cfg.support_kp, cfg.support_kp])
            kd_s = np.array([cfg.support_kd_x, cfg.support_kd, cfg.support_kd])
            f = kp_s * (p_ref - d.qpos[0:3]) + kd_s * (v_ref - d.qvel[0:3])
            w, x, y, z = d.qpos[3:7]
            rot_err = -2.0 * np.array([x, y, z]) * math.copysign(1.0, w)  # small-angle, to identity
            R = np.array(d.xmat[base_id]).reshape(3, 3)
            tq = cfg.support_kr * rot_err - cfg.support_kw * (R @ d.qvel[3:6])
            d.xfrc_applied[base_id, 0:3] = f
            d.xfrc_applied[base_id, 3:6] = tq
        else:
            q_des = _sway_targets(kin, cfg, t, q_prev)
            q_des = (1 - a) * q_start + a * q_des
            dq_des = (q_des - q_prev) / tick_s if k else np.zeros(12)
            q_prev = q_des
        cmd = LowCmd(
            header=Header(stamp_ns=k * sim.tick_ns, seq=k, source="scripted"),
            q=q_des,
            dq=dq_des,
            kp=np.full(12, cfg.kp),
            kd=np.full(12, cfg.kd),
            tau=np.zeros(12),
        )
        o = sim.step(cmd)
        ls = o.low_state
        t_c = time.perf_counter()
        e = est.update(estimator_input(ls))
        um[k] = (time.perf_counter() - t_c) * 1e3
        bv[k], bh[k] = e.leg_odometry_vel, e.leg_odometry_height
        out_t[k] = o.t_ns * 1e-9
        ep[k], ev[k] = e.position, e.lin_vel
        tp[k], tv[k] = np.asarray(o.truth.position), np.asarray(o.truth.lin_vel)
        tr[k], ff[k] = e.contact_trust, np.asarray(ls.foot_force)
        if progress is not None and k % 2500 == 0:
            progress(k * tick_s)
    run = ScriptedRun(cfg, out_t, ep, ev, tp, tv, tr, ff, bv, bh, um)
    run.metrics = metrics(run)
    return run


def metrics(run: ScriptedRun) -> dict[str, Any]:
    """Velocity and height errors of the estimate against truth after the warm-up."""
    m = run.t >= run.cfg.warmup_s
    dv = run.est_vel[m] - run.true_vel[m]
    dz = run.est_pos[m, 2] - run.true_pos[m, 2]
    return {
        "motion": run.cfg.motion,
        "duration_s": run.cfg.duration_s,
        "samples": int(m.sum()),
        "vel_rms_mps": float(np.sqrt(np.mean(np.sum(dv**2, axis=1)))),
        "vel_rms_xyz_mps": [float(x) for x in np.sqrt(np.mean(dv**2, axis=0))],
        "height_err_rms_m": float(np.sqrt(np.mean(dz**2))),
        "height_err_max_m": float(np.abs(dz).max()),
        "true_speed_mean_mps": float(np.mean(np.linalg.norm(run.true_vel[m, :2], axis=1))),
        "true_height_mean_m": float(run.true_pos[m, 2].mean()),
        "xy_drift_m": float(
            np.linalg.norm(
                (run.est_pos[m][-1] - run.est_pos[m][0])[:2] - (run.true_pos[m][-1] - run.true_pos[m][0])[:2]
            )
        ),
        "stance_fraction": float((run.trust[m] > 0.5).mean()),
        "baseline": "leg odometry alone (trust-weighted stance-foot velocity and height, no filter, no IMU)",
        "baseline_vel_rms_mps": _nanrms(run.base_vel[m] - run.true_vel[m]),
        "baseline_height_err_max_m": float(np.nanmax(np.abs(run.base_height[m] - run.true_pos[m, 2]))),
        "update_ms_median": float(np.median(run.update_ms)),
        "update_ms_p99": float(np.percentile(run.update_ms, 99)),
    }


def _nanrms(d: FloatArray) -> float:
    ok = np.isfinite(d).all(axis=1)
    return float(np.sqrt(np.mean(np.sum(d[ok] ** 2, axis=1))))
